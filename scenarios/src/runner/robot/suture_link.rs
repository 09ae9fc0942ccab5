//! The suture's part of a run over the transport: the task on the controller's side from the
//! robot's state of each period, the jaws commanded ahead of the arms, the record from the
//! twin's task state.

use super::RobotLoop;
use crate::record::{SutureRecord, SutureTruth};
use crate::runner::suture;
use anyhow::Context;
use ctwin_controller::control::{ArmGoal, CycleReport};
use ctwin_controller::driver::ManipulatorDriver;
use std::time::Duration;

/// How long a suture run over the transport waits for the robot's next state (its jaws and
/// joints) and for the twin's task state of a frame.
const STATE_TIMEOUT: Duration = Duration::from_secs(5);

/// The twin's task state (`twin/task_state`) as the suture's truth.
fn decode_truth(json: &str) -> anyhow::Result<SutureTruth> {
    serde_json::from_str(json).context("the twin's task state (twin/task_state) does not decode")
}

impl RobotLoop<'_> {
    /// A suture's goals and jaw commands of frame `k`, from the robot's state of this period
    /// (its joints and jaws, waited for: the last period's would make every jaw decision a
    /// frame late), the jaws commanded at once (ahead of the cycle's arm commands, which end
    /// the robot's period, so that they take effect in this period as in process).
    pub(super) fn suture_goals(&mut self, k: usize) -> anyhow::Result<Option<Vec<ArmGoal>>> {
        let Some(session) = &mut self.suture else {
            return Ok(None);
        };
        let after = self.stamps.map(|(_, last)| last);
        for a in 0..2 {
            self.client.wait_jaw_after(a, after, STATE_TIMEOUT)?;
            if let Some(after) = after {
                self.client.wait_measured_after(a, after, STATE_TIMEOUT)?;
            }
        }
        let mut drivers: Vec<&mut dyn ManipulatorDriver> = self
            .arms
            .iter_mut()
            .map(|a| a as &mut dyn ManipulatorDriver)
            .collect();
        let (goals, jaws) = session.goals(self.spec, k, &mut drivers)?;
        if session.ended.is_some() && self.end_frame.is_none() {
            self.end_frame =
                Some(k + (crate::runner::SUTURE_TAIL_S / self.spec.dt).round() as usize);
        }
        suture::send_jaws(&mut drivers, jaws)?;
        Ok(Some(goals))
    }

    /// A suture's part of frame `k` after the cycle: what the controllers fed back, and the
    /// frame's record from the twin's task state at its stamp (the twin-only topic; a robot
    /// that is not a twin sends none, and the suture is then recorded without its truth).
    pub(super) fn note_suture(&mut self, report: &CycleReport) -> anyhow::Result<()> {
        let Some(session) = &mut self.suture else {
            return Ok(());
        };
        session.note_fed_back(self.spec, report);
        if let Some(json) = self.client.wait_task_state_at(report.stamp, STATE_TIMEOUT) {
            let truth = decode_truth(&json)?;
            session.note_frame(report, &truth);
            self.last_truth = Some(truth);
        }
        Ok(())
    }

    /// The suture's record, its truth at the end being the state of the robot's period after
    /// the last frame (as in process, after the last step), else the last frame's; none for a
    /// run that is no suture, or whose robot sent no task state.
    pub(super) fn suture_record(&mut self, lost: bool) -> Option<SutureRecord> {
        if let (Some((_, last)), Some(_), false) = (self.stamps, &self.suture, lost)
            && let Some(json) = self
                .client
                .wait_task_state_after(last, Duration::from_secs(1))
            && let Ok(truth) = decode_truth(&json)
        {
            self.last_truth = Some(truth);
        }
        match (&self.suture, &self.spec.suture, &self.last_truth) {
            (Some(session), Some(spec), Some(last)) => Some(session.record(spec, last)),
            _ => None,
        }
    }
}
