//! One arm's stamped history of measured joint states and of the commands sent: what the arm
//! was doing at a frame's mid-exposure stamp, however late the frame arrives.
//!
//! A frame stamped between two joint states is judged against their interpolation; one
//! stamped after the newest state against that state moved on by the rate commanded since
//! (the robot's states may come more rarely than its frames); one stamped before the oldest
//! state cannot be judged and is dropped by the cycle, never waited on.

use crate::control::timing::HISTORY_S;
use crate::driver::{JointState, Timestamp};
use crate::kinematics::Configuration;
use nalgebra::Vector6;
use std::collections::VecDeque;

/// The most the configuration is carried past the newest joint state by the commanded rate
/// (s): beyond it the joints are not known well enough to judge a frame by.
pub(crate) const EXTRAPOLATE_S: f64 = 0.1;

/// Stamped joint states and commands, oldest first, at most [`HISTORY_S`] deep.
#[derive(Clone, Debug, Default)]
pub(crate) struct ArmHistory {
    states: VecDeque<(Timestamp, Configuration)>,
    commands: VecDeque<(Timestamp, Vector6<f64>)>,
}

/// Why a stamp cannot be judged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum NotInHistory {
    /// No state has been heard yet.
    Empty,
    /// Older than the oldest state kept.
    TooOld,
    /// Newer than the newest state by more than the rate may carry it.
    TooNew,
}

impl ArmHistory {
    /// A joint state heard; one not newer than the last is dropped (the history stays
    /// ordered), and states older than the history's reach are forgotten.
    pub(crate) fn push_state(&mut self, js: &JointState) {
        if self.states.back().is_some_and(|(t, _)| *t >= js.stamp) {
            return;
        }
        self.states.push_back((js.stamp, js.position));
        let horizon = js.stamp.0.saturating_sub((HISTORY_S * 1e9) as u64);
        while self.states.len() > 2 && self.states.front().is_some_and(|(t, _)| t.0 < horizon) {
            self.states.pop_front();
        }
        while self.commands.len() > 1 && self.commands.front().is_some_and(|(t, _)| t.0 < horizon) {
            self.commands.pop_front();
        }
    }

    /// The rate commanded at `stamp` (the joint state it answered).
    pub(crate) fn push_command(&mut self, stamp: Timestamp, rate: Vector6<f64>) {
        if self.commands.back().is_some_and(|(t, _)| *t > stamp) {
            return;
        }
        self.commands.push_back((stamp, rate));
    }

    /// The oldest stamp it can judge.
    pub(crate) fn oldest(&self) -> Option<Timestamp> {
        self.states.front().map(|(t, _)| *t)
    }

    /// The configuration at `stamp`.
    pub(crate) fn at(&self, stamp: Timestamp) -> Result<Configuration, NotInHistory> {
        let (first, last) = match (self.states.front(), self.states.back()) {
            (Some(f), Some(l)) => (f, l),
            _ => return Err(NotInHistory::Empty),
        };
        if stamp < first.0 {
            return Err(NotInHistory::TooOld);
        }
        if stamp >= last.0 {
            let ahead = (stamp.0 - last.0.0) as f64 * 1e-9;
            if ahead > EXTRAPOLATE_S {
                return Err(NotInHistory::TooNew);
            }
            let rate = self.command_at(last.0).unwrap_or_else(Vector6::zeros);
            return Ok(Configuration::from_vector(
                last.1.as_vector() + rate * ahead,
            ));
        }
        let after = self
            .states
            .iter()
            .position(|(t, _)| *t > stamp)
            .expect("stamp is before the last state");
        let (t0, q0) = self.states[after - 1];
        let (t1, q1) = self.states[after];
        let s = (stamp.0 - t0.0) as f64 / (t1.0 - t0.0) as f64;
        Ok(Configuration::from_vector(
            q0.as_vector() + (q1.as_vector() - q0.as_vector()) * s,
        ))
    }

    /// The last rate commanded at or before `stamp`.
    fn command_at(&self, stamp: Timestamp) -> Option<Vector6<f64>> {
        self.commands
            .iter()
            .rev()
            .find(|(t, _)| *t <= stamp)
            .map(|(_, r)| *r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn js(t_s: f64, phi: f64) -> JointState {
        JointState {
            stamp: Timestamp::from_secs_f64(t_s).unwrap(),
            position: Configuration::new(phi, 0.01, 0.0, 0.0, 0.0, 0.0),
            velocity: Default::default(),
        }
    }

    fn at(h: &ArmHistory, t_s: f64) -> Result<f64, NotInHistory> {
        h.at(Timestamp::from_secs_f64(t_s).unwrap())
            .map(|q| q.as_vector()[0])
    }

    #[test]
    fn a_stamp_between_states_is_interpolated_and_one_after_carried_by_the_command() {
        let mut h = ArmHistory::default();
        assert_eq!(at(&h, 1.0), Err(NotInHistory::Empty));
        h.push_state(&js(1.0, 0.0));
        h.push_state(&js(1.1, 1.0));
        h.push_state(&js(1.05, 9.0)); // out of order: dropped
        assert!((at(&h, 1.025).unwrap() - 0.25).abs() < 1e-9);
        assert_eq!(at(&h, 0.99), Err(NotInHistory::TooOld));
        h.push_command(Timestamp::from_secs_f64(1.1).unwrap(), Vector6::x() * 2.0);
        assert!((at(&h, 1.15).unwrap() - 1.1).abs() < 1e-9);
        assert_eq!(at(&h, 1.3), Err(NotInHistory::TooNew));
    }

    #[test]
    fn the_history_forgets_what_is_older_than_its_reach() {
        let mut h = ArmHistory::default();
        for k in 0..=300 {
            h.push_state(&js(k as f64 / 60.0, k as f64));
        }
        let oldest = h.oldest().unwrap().as_secs_f64();
        assert!((5.0 - oldest - HISTORY_S).abs() < 0.02, "{oldest}");
    }
}
