//! Control modes and the events that record every change and every rejected measurement.

use serde::{Deserialize, Serialize};

/// Which pose the controller feeds back.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The tracker's pose (eq. 7).
    ClosedLoop,
    /// Vision is missing: the kinematic prediction of eq. (10) from the last fed-back pose.
    Predicted,
    /// No feedback: the nominal inverse kinematics of the target is commanded.
    OpenLoop,
}

/// Why a mode was entered, or why a measurement was not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeCause {
    /// The tracker reported the marker.
    VisionAvailable,
    /// The tracker lost the marker; the prediction bridges the gap.
    VisionLost,
    /// Vision has been missing longer than the timeout (or never came).
    VisionTimeout,
    /// The scenario (or the operator) forced open loop.
    OperationTransition,
    /// A vision pose was rejected (not finite, or impossibly far from the prediction).
    VisionRejected,
}

/// One event of the controller's log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModeEvent {
    /// Time (s).
    pub time: f64,
    /// Mode before.
    pub from: Mode,
    /// Mode after (the same for a rejected measurement).
    pub to: Mode,
    /// Why.
    pub cause: ModeCause,
    /// Free text (what was rejected and by how much).
    pub detail: String,
}

impl ModeEvent {
    /// A rejected measurement in `mode`.
    pub fn rejected(time: f64, mode: Mode, detail: &str) -> Self {
        Self {
            time,
            from: mode,
            to: mode,
            cause: ModeCause::VisionRejected,
            detail: detail.into(),
        }
    }
}
