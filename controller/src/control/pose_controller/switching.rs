//! The paper's switching (§IV.B): a frame's pose accepted or rejected by the jump gate, the
//! mode it leaves the controller in, and the anchor that predictions start from.

use super::PoseController;
use crate::control::{Mode, ModeCause, ModeEvent};
use crate::kinematics::pose_error;
use ctwin_geometry::Pose;

impl PoseController {
    /// Eq. (7) on the tracker's pose, unless it is not finite or jumps impossibly far from
    /// the prediction (both logged as rejections).
    pub(super) fn accept_vision(
        &self,
        time: f64,
        ll_t_wm: Option<&Pose>,
        predicted: Option<&Pose>,
        events: &mut Vec<ModeEvent>,
    ) -> Option<Pose> {
        let p = ll_t_wm?;
        if !p.is_finite() {
            events.push(ModeEvent::rejected(
                time,
                self.mode,
                "vision pose not finite",
            ));
            return None;
        }
        let v = self.tip_from_vision(p);
        let Some(pred) = predicted else {
            return Some(v);
        };
        let e = pose_error(&v, pred);
        let (dp, dr) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        let (gate_p, gate_r) = self.vision_gates(time);
        if dp > gate_p || dr > gate_r {
            events.push(ModeEvent::rejected(
                time,
                self.mode,
                &format!(
                    "vision {:.1} mm / {:.1}° from the prediction (gate {:.1} mm / {:.1}°)",
                    dp * 1e3,
                    dr.to_degrees(),
                    gate_p * 1e3,
                    gate_r.to_degrees()
                ),
            ));
            None
        } else {
            Some(v)
        }
    }

    /// The switching of §IV.B: open loop under an operation transition, closed loop with
    /// vision, predicted (eq. 10) within the vision timeout, open loop after it. A change is
    /// logged with its cause and starts the PD history afresh (no derivative kick).
    pub(super) fn switch(
        &mut self,
        time: f64,
        vision: bool,
        predicted: bool,
        events: &mut Vec<ModeEvent>,
    ) -> Mode {
        let (mode, cause) = if self.forced_open_loop {
            (Mode::OpenLoop, ModeCause::OperationTransition)
        } else if vision {
            (Mode::ClosedLoop, ModeCause::VisionAvailable)
        } else {
            let since = self.last_vision_time.map(|t| time - t);
            match since {
                Some(s) if s <= self.config.vision_timeout && predicted => {
                    (Mode::Predicted, ModeCause::VisionLost)
                }
                _ => (Mode::OpenLoop, ModeCause::VisionTimeout),
            }
        };
        if mode != self.mode {
            events.push(ModeEvent {
                time,
                from: self.mode,
                to: mode,
                cause,
                detail: String::new(),
            });
            self.last_error = None;
        }
        self.mode = mode;
        mode
    }

    /// The anchor: vision when accepted (in every mode, so that a forced open loop that still
    /// sees the marker hands a good pose back), else the prediction while it is young enough.
    pub(super) fn update_anchor(
        &mut self,
        time: f64,
        vision: Option<Pose>,
        predicted: Option<Pose>,
    ) {
        let fresh = self
            .last_vision_time
            .is_some_and(|t| time - t <= self.config.vision_timeout);
        self.anchor = match (vision, predicted) {
            (Some(v), _) => Some(v),
            (None, Some(p)) if fresh => Some(p),
            _ => None,
        };
    }
}
