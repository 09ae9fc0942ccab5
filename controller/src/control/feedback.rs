//! The built-in control laws, each a type behind [`FeedbackLaw`]: what a law decides in a
//! cycle of [`PoseController`](super::PoseController) — which offset corrects the kinematics,
//! what an accepted frame teaches it, which pose it feeds back, and how it commands — while
//! the controller keeps what both share (the vision gates, the switching, the anchor, the
//! rate limits). The cycle asks the law; it never matches on which law it runs.

use super::config::{ControlLaw, ControllerConfig};
use super::mode::Mode;
use super::tracking::OffsetFilter;
use crate::kinematics::pose_error;
use ctwin_geometry::Pose;
use nalgebra::Vector6;

/// An accepted frame, as a law learns from it.
#[derive(Clone, Copy, Debug)]
pub(super) struct AcceptedFrame<'a> {
    /// The frame's stamp (s).
    pub(super) time: f64,
    /// Its vision pose of the tip, `tc_T_tip` (eq. 7).
    pub(super) vision: &'a Pose,
    /// The nominal kinematics at its stamp (the joints then).
    pub(super) kinematic_then: &'a Pose,
    /// The tracker's standard deviations (m, rad; NaN: none).
    pub(super) std: [f64; 2],
    /// An operation transition holds the arm in open loop.
    pub(super) forced_open_loop: bool,
}

/// How the cycle turns the fed-back pose into a command.
#[derive(Clone, Copy, Debug)]
pub(super) enum Command {
    /// The `tracking` law's rate from `current` to the target moved on by the latency.
    Track {
        /// The pose fed back.
        current: Pose,
    },
    /// The paper's PD (eqs. 8, 9) from the mode's pose: vision's in closed loop, the
    /// prediction's (eq. 10) in predicted mode.
    Pd,
    /// Open loop on the nominal model, sent to `aim` so that the corrected model puts the
    /// tip on the target; `current` is what is reported.
    OpenLoopTowards {
        /// The pose reported.
        current: Pose,
        /// Where the nominal model is sent.
        aim: Pose,
    },
    /// Open loop on the nominal model alone (what the paper's law does in open loop).
    Nominal,
}

/// One control law's decisions in a cycle.
pub(super) trait FeedbackLaw: Send {
    /// The vision − kinematics offset that corrects the kinematics, when one is known.
    fn offset(&self) -> Option<Vector6<f64>>;
    /// Learn from an accepted frame.
    fn learn(&mut self, config: &ControllerConfig, frame: &AcceptedFrame<'_>);
    /// The pose for now from an accepted frame's `vision` pose, with the kinematics of now
    /// corrected by the offset (`corrected`) when one is known; `frame_now` when the frame's
    /// joints are the ones just measured.
    fn vision_now(&self, vision: Pose, corrected: Option<Pose>, frame_now: bool) -> Pose;
    /// The pose for now without vision, while the anchor holds: the corrected kinematics, or
    /// `predict` (eq. 10 from the anchor).
    fn predicted_now(
        &self,
        anchor: Option<&Pose>,
        corrected: Option<Pose>,
        predict: &dyn Fn(&Pose) -> Pose,
    ) -> Option<Pose>;
    /// How to command in `mode` towards `target`.
    fn command(&self, mode: Mode, corrected: Option<Pose>, target: &Pose) -> Command;
}

/// The law `config` names.
pub(super) fn law_of(config: &ControllerConfig) -> Box<dyn FeedbackLaw> {
    match config.law {
        ControlLaw::PaperPd => Box::new(PaperPd {
            delay_compensation: config.delay_compensation,
            carried: None,
        }),
        ControlLaw::Tracking => Box::new(Tracking {
            filter: OffsetFilter::new(),
        }),
    }
}

/// The paper's law (§IV.B): the PD on the vision pose, eq. (10)'s prediction without it, the
/// nominal model in open loop. Under delay compensation, each frame is judged at its stamp
/// and its correction (its vision − kinematics offset) carried to now by the joints since.
struct PaperPd {
    delay_compensation: bool,
    /// The last accepted frame's offset (under delay compensation).
    carried: Option<Vector6<f64>>,
}

impl FeedbackLaw for PaperPd {
    fn offset(&self) -> Option<Vector6<f64>> {
        self.carried.filter(|_| self.delay_compensation)
    }

    fn learn(&mut self, _: &ControllerConfig, frame: &AcceptedFrame<'_>) {
        if self.delay_compensation {
            self.carried = Some(pose_error(frame.vision, frame.kinematic_then));
        }
    }

    fn vision_now(&self, vision: Pose, corrected: Option<Pose>, frame_now: bool) -> Pose {
        // The accepted frame, carried to now: itself when it shows now (carrying it over no
        // motion is the identity, so lock-step runs feed back exactly the paper's pose),
        // else its correction on the kinematics of now.
        match corrected {
            Some(c) if !frame_now => c,
            _ => vision,
        }
    }

    fn predicted_now(
        &self,
        anchor: Option<&Pose>,
        _: Option<Pose>,
        predict: &dyn Fn(&Pose) -> Pose,
    ) -> Option<Pose> {
        anchor.map(predict)
    }

    fn command(&self, mode: Mode, _: Option<Pose>, _: &Pose) -> Command {
        match mode {
            Mode::ClosedLoop | Mode::Predicted => Command::Pd,
            // The paper's open loop is the nominal model's, whatever vision knows.
            Mode::OpenLoop => Command::Nominal,
        }
    }
}

/// ctwin's `tracking` law: the nominal kinematics of now corrected by a filtered vision −
/// kinematics offset ([`OffsetFilter`]), the target's twist fed forward; the paper's PD and
/// prediction until vision has measured the offset.
struct Tracking {
    filter: OffsetFilter,
}

impl FeedbackLaw for Tracking {
    fn offset(&self) -> Option<Vector6<f64>> {
        self.filter.offset()
    }

    fn learn(&mut self, config: &ControllerConfig, frame: &AcceptedFrame<'_>) {
        // Under an operation transition the offset is frozen: the arm is pulled by what it
        // holds, and learning that pull would make open loop fight it again.
        if frame.forced_open_loop {
            return;
        }
        let fallback = config.tracking.vision_std;
        let std = [0, 1].map(|k| {
            if frame.std[k].is_finite() && frame.std[k] > 0.0 {
                frame.std[k]
            } else {
                fallback[k]
            }
        });
        self.filter.measure(
            &config.tracking,
            frame.time,
            frame.vision,
            frame.kinematic_then,
            std,
        );
    }

    fn vision_now(&self, vision: Pose, corrected: Option<Pose>, _: bool) -> Pose {
        corrected.unwrap_or(vision)
    }

    fn predicted_now(
        &self,
        anchor: Option<&Pose>,
        corrected: Option<Pose>,
        predict: &dyn Fn(&Pose) -> Pose,
    ) -> Option<Pose> {
        match corrected {
            Some(c) => anchor.map(|_| c),
            None => anchor.map(predict),
        }
    }

    fn command(&self, mode: Mode, corrected: Option<Pose>, target: &Pose) -> Command {
        match (mode, corrected) {
            (Mode::ClosedLoop | Mode::Predicted, Some(current)) => Command::Track { current },
            (Mode::ClosedLoop | Mode::Predicted, None) => Command::Pd,
            // The hand-over inherits the offset: the nominal model is sent where the
            // corrected model puts the tip on the target.
            (Mode::OpenLoop, Some(current)) => Command::OpenLoopTowards {
                current,
                aim: self.filter.remove(target),
            },
            (Mode::OpenLoop, None) => Command::Nominal,
        }
    }
}
