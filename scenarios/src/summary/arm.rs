//! One arm's figures in `summary.json`.

use super::figure;
use crate::record::Convergence;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One arm's figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmSummary {
    /// The arm's name.
    pub name: String,
    /// The tip pose's following error after the settling hold (Table I's ε_P, ε_R).
    pub following_error: FollowingError,
    /// The tracker's error against the truth, over every frame with vision.
    pub vision_error: VisionError,
    /// Every frame the tracker did not report the marker.
    pub tracker_losses: TrackerLosses,
    /// Frames by the controller's mode.
    pub modes: ModeCounts,
    /// The wrist marker's id.
    pub marker_id: u32,
    /// The tip load (g).
    #[serde(deserialize_with = "figure")]
    pub load_g: f64,
    /// Whether the arm ran closed-loop.
    pub closed_loop: bool,
    /// The law it ran under (a registered controller's name, or the built-in law's).
    pub law: String,
    /// The mean following error over everything 5 s or more after the start (a hold's
    /// convergence), when the run lasted that long.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub following_error_after_5s: Option<FollowingErrorAfter>,
    /// Whether the loop converged, and what fired if not.
    pub convergence: Convergence,
}

/// The tip pose's following error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FollowingError {
    /// ε_P (mm).
    pub position_mm: SettledStats,
    /// ε_R (°).
    pub orientation_deg: SettledStats,
}

/// A following error's mean, spread, 99th percentile and largest value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SettledStats {
    /// Mean.
    #[serde(deserialize_with = "figure")]
    pub mean: f64,
    /// Standard deviation.
    #[serde(deserialize_with = "figure")]
    pub std: f64,
    /// 99th percentile.
    #[serde(deserialize_with = "figure")]
    pub p99: f64,
    /// Largest.
    #[serde(deserialize_with = "figure")]
    pub max: f64,
}

/// The tracker's error against the truth.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct VisionError {
    /// Position (mm).
    pub position_mm: Stats,
    /// Orientation (°).
    pub orientation_deg: Stats,
    /// Frames whose marker the tracker reported.
    pub frames_with_vision: usize,
}

/// A mean, spread and largest value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Mean.
    #[serde(deserialize_with = "figure")]
    pub mean: f64,
    /// Standard deviation.
    #[serde(deserialize_with = "figure")]
    pub std: f64,
    /// Largest.
    #[serde(deserialize_with = "figure")]
    pub max: f64,
}

/// The frames the tracker did not report the marker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackerLosses {
    /// How many.
    pub frames: usize,
    /// How many by the stage that gave up (only stages that did).
    pub by_reason: BTreeMap<String, usize>,
    /// Each, timed.
    pub per_frame: Vec<LossAt>,
}

/// One frame without the marker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossAt {
    /// The frame's time (s).
    #[serde(deserialize_with = "figure")]
    pub time_s: f64,
    /// The stage that gave up.
    pub reason: String,
}

/// Frames by the controller's mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModeCounts {
    /// Fed back the tracked pose.
    pub closed_loop_frames: usize,
    /// Fed back the pose predicted from the last one seen.
    pub predicted_frames: usize,
    /// Commanded from the model alone.
    pub open_loop_frames: usize,
    /// Switches between modes.
    pub switches: usize,
    /// Measurements the controller's gate refused.
    pub rejected_measurements: usize,
}

/// A mean position and orientation error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FollowingErrorAfter {
    /// Mean ε_P (mm).
    #[serde(deserialize_with = "figure")]
    pub position_mm: f64,
    /// Mean ε_R (°).
    #[serde(deserialize_with = "figure")]
    pub orientation_deg: f64,
}

/// The single-arm form's controller settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerSummary {
    /// The law's name.
    pub law: String,
    /// How long without a measurement before the open-loop switch (s).
    #[serde(deserialize_with = "figure")]
    pub vision_timeout_s: f64,
    /// The path's velocity fed forward (0 = the paper's pure PD).
    #[serde(deserialize_with = "figure")]
    pub feed_forward: f64,
}

/// A time window (s).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Window {
    /// Start (s).
    #[serde(deserialize_with = "figure")]
    pub start_s: f64,
    /// End (s).
    #[serde(deserialize_with = "figure")]
    pub end_s: f64,
}
