//! What the controller waits for of the robot's state (its next period's joints and jaws), and
//! the twin-only topics (each tip's truth, the task world's state), read by stamp.

use super::{RobotClient, Shared};
use crate::HilError;
use ctwin_controller::driver::{JawState, JointState as MeasuredJoints, Timestamp};
use ctwin_geometry::Pose;
use std::time::{Duration, Instant};

impl RobotClient {
    /// Arm `k`'s true `tc_T_tip` at `stamp` from the twin-only topic (a robot that is not a
    /// twin never sends one; the last few are kept).
    pub fn truth_at(&self, k: usize, stamp: Timestamp) -> Option<Pose> {
        self.newest_truth(k, |t| t == stamp)
    }

    /// Arm `k`'s newest twin truth stamped at or before `stamp` (a free-running robot's
    /// truth of the cycle's now, when the cycle's clock ran on past the last state heard).
    pub fn truth_at_or_before(&self, k: usize, stamp: Timestamp) -> Option<Pose> {
        self.newest_truth(k, |t| t <= stamp)
    }

    fn newest_truth(&self, k: usize, at: impl Fn(Timestamp) -> bool) -> Option<Pose> {
        let s = self.link.lock();
        s.arms
            .get(k)?
            .truth
            .iter()
            .rev()
            .find(|(t, _)| at(*t))
            .map(|(_, p)| *p)
    }

    /// The twin's task state at `stamp` (JSON, from the twin-only task topic; the last two
    /// seconds are kept).
    pub fn task_state_at(&self, stamp: Timestamp) -> Option<String> {
        let s = self.link.lock();
        find_task_state(&s, stamp)
    }

    /// [`task_state_at`](Self::task_state_at), waiting for it at most `timeout`; `None` at
    /// once from a robot that has sent no task state (not a twin, or no task).
    pub fn wait_task_state_at(&self, stamp: Timestamp, timeout: Duration) -> Option<String> {
        if self.link.lock().task_states.is_empty() {
            return None;
        }
        self.link
            .wait_for(Instant::now() + timeout, |s| find_task_state(s, stamp))
            .ok()
    }

    /// The first task state stamped after `after`, waiting for it at most `timeout` (`None`
    /// from a robot that has sent none).
    pub fn wait_task_state_after(&self, after: Timestamp, timeout: Duration) -> Option<String> {
        if self.link.lock().task_states.is_empty() {
            return None;
        }
        self.link
            .wait_for(Instant::now() + timeout, |s| {
                s.task_states
                    .iter()
                    .find(|(t, _)| *t > after)
                    .map(|(_, j)| j.clone())
            })
            .ok()
    }

    /// Wait until the jaw of arm `k` reports a state stamped after `after` (`None`: any),
    /// at most `timeout`: the jaw state of the robot's next period.
    pub fn wait_jaw_after(
        &self,
        k: usize,
        after: Option<Timestamp>,
        timeout: Duration,
    ) -> Result<JawState, HilError> {
        self.link
            .wait_for(Instant::now() + timeout, |s| {
                s.arms
                    .get(k)?
                    .jaw
                    .filter(|j| after.is_none_or(|a| j.stamp > a))
            })
            .map_err(|why| {
                HilError::RobotLost(if why.is_empty() {
                    format!("no jaw state of arm {k} within {timeout:?}")
                } else {
                    why
                })
            })
    }

    /// Whether the robot has sent any ground truth (it is a twin).
    pub fn has_truth(&self) -> bool {
        self.link.lock().arms.iter().any(|a| !a.truth.is_empty())
    }

    /// Wait until arm `k` reports a state stamped after `after` (the robot moved on), at most
    /// `timeout`.
    pub fn wait_measured_after(
        &self,
        k: usize,
        after: Timestamp,
        timeout: Duration,
    ) -> Result<MeasuredJoints, HilError> {
        self.link
            .wait_for(Instant::now() + timeout, |s| {
                s.arms.get(k)?.js.filter(|js| js.stamp > after)
            })
            .map_err(|why| {
                HilError::RobotLost(if why.is_empty() {
                    format!("no state after {} ns within {timeout:?}", after.0)
                } else {
                    why
                })
            })
    }
}

fn find_task_state(s: &Shared, stamp: Timestamp) -> Option<String> {
    s.task_states
        .iter()
        .rev()
        .find(|(t, _)| *t == stamp)
        .map(|(_, j)| j.clone())
}
