//! `summary.json`: the figures of one `ctwin run`, as one typed file format.
//!
//! The run writes a [`RunSummary`]; the suite's tables, the tests and the Python client read
//! the same struct (Python through `ctwin.summary`), so a renamed field fails to compile, not
//! at run time. Every field is in SI's edge units as its name says (`_mm`, `_deg`, `_s`,
//! `_ms`, `_hz`, `_g`). [`SUMMARY_VERSION`] changes whenever a field is renamed, removed or
//! changes meaning; a field added with a default does not change it.
//!
//! The file format, field by field, is this module's types: [`RunSummary`] at the top, one
//! [`ArmSummary`] per arm, and the parts a run may lack ([`FaultSummary`], [`RobotSummary`],
//! [`SutureSummary`], [`CameraTimingSummary`]).

mod arm;
mod parts;

pub use arm::{
    ArmSummary, ControllerSummary, FollowingError, FollowingErrorAfter, LossAt, ModeCounts,
    SettledStats, Stats, TrackerLosses, VisionError, Window,
};
pub use parts::{
    CameraTimingSummary, FaultSummary, OcclusionSummary, RenderSummary, RobotSummary, StageMs,
    SutureSummary, TrackerMs,
};

use crate::record::Convergence;
use ctwin_controller::control::ModeEvent;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A figure that does not exist (over no samples: NaN; a rate over no time: infinite) is
/// `null` in the file, as JSON has no NaN; it reads back as NaN.
pub(crate) fn figure<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// [`figure`] for a pair (the two lenses).
pub(crate) fn figures<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    Ok(<[Option<f64>; 2]>::deserialize(d)?.map(|v| v.unwrap_or(f64::NAN)))
}

/// The version of `summary.json` this build writes and reads.
pub const SUMMARY_VERSION: u32 = 1;

/// `summary.json`: one run's figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// The file format's version ([`SUMMARY_VERSION`]).
    pub version: u32,
    /// The scenario's name.
    pub scenario: String,
    /// `FAST (CI-sized) run` or `full run`.
    pub run: String,
    /// The control law every arm ran under, when they share one (`None` when they differ).
    pub law: Option<String>,
    /// Frames of the path (the in-process run's count; a robot's free-running camera may
    /// deliver fewer, see [`RobotSummary::frames`]).
    pub frames: usize,
    /// The path's frame rate (Hz).
    #[serde(deserialize_with = "figure")]
    pub frame_rate_hz: f64,
    /// The renderer's anti-aliasing.
    pub render: RenderSummary,
    /// The occluder's window, when the scenario has one.
    pub occlusion: Option<OcclusionSummary>,
    /// Frames of the settling hold, left out of the following errors.
    pub settling_frames_excluded: usize,
    /// Each arm's figures, in the scenario's order.
    pub arms: Vec<ArmSummary>,
    /// Cycles without a new frame.
    pub frames_missing: u64,
    /// Frames dropped for being no newer than the last.
    pub frames_stale: u64,
    /// The MCAP written, when the scenario records one.
    pub mcap: Option<String>,
    /// The plots written.
    pub plots: Vec<String>,
    /// Wall seconds per frame (the whole loop).
    #[serde(deserialize_with = "figure")]
    pub wall_s_per_frame: f64,
    /// Frames per wall second.
    #[serde(deserialize_with = "figure")]
    pub frames_per_wall_second: f64,
    /// Wall milliseconds per frame, by stage.
    pub wall_ms_per_frame_by_stage: StageMs,
    /// The tracker's stages inside `track` (ms per frame).
    pub tracker_ms_per_frame: TrackerMs,
    /// Pixels rendered per frame (both lenses, the tracker's regions), mean.
    #[serde(deserialize_with = "figure")]
    pub mean_pixels_rendered_per_frame: f64,
    /// The single-arm form: the arm's figures also at the top level (absent with several arms).
    #[serde(flatten)]
    pub single_arm: Option<SingleArm>,
    /// What the faults did, when the scenario injects any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub faults: Option<FaultSummary>,
    /// The transport's figures, on a robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<RobotSummary>,
    /// The suture's figures, for a suture.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub suture: Option<SutureSummary>,
    /// Every arm converged (neither of [`Convergence`]'s rules fired).
    pub converged: bool,
    /// The camera's clock as the controller measured it (`None` before two frames came).
    pub camera_timing: Option<CameraTimingSummary>,
    /// Frames older than every joint state kept.
    pub frames_too_old: u64,
    /// Frames passed over for a newer one within a cycle.
    pub frames_superseded: u64,
}

/// The single-arm form's top-level fields: its arm's, with the controller's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SingleArm {
    /// The tip load (g).
    #[serde(deserialize_with = "figure")]
    pub load_g: f64,
    /// Whether the arm ran closed-loop.
    pub closed_loop: bool,
    /// Whether the plant differs from the controller's model.
    pub mismatch: bool,
    /// The wrist marker's id.
    pub marker_id: u32,
    /// The controller.
    pub controller: ControllerSummary,
    /// Windows of the operation transitions (s).
    pub operation_transitions: Vec<Window>,
    /// As [`ArmSummary::following_error`].
    pub following_error: FollowingError,
    /// As [`ArmSummary::vision_error`].
    pub vision_error: VisionError,
    /// As [`ArmSummary::tracker_losses`].
    pub tracker_losses: TrackerLosses,
    /// As [`ArmSummary::modes`].
    pub modes: ModeCounts,
    /// The controller's log: switches and rejected measurements.
    pub events: Vec<ModeEvent>,
    /// As [`ArmSummary::convergence`].
    pub convergence: Convergence,
}

/// Why a `summary.json` cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum SummaryError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// Written by another version of ctwin.
    #[error("{path}: summary version {found}, this ctwin reads version {SUMMARY_VERSION}")]
    Version {
        /// The file.
        path: PathBuf,
        /// Its version (0 when it has none: written before the field existed).
        found: u32,
    },
    /// Not a run summary.
    #[error("{path}: not a ctwin run summary: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What serde said (with the line and column).
        source: serde_json::Error,
    },
}

impl RunSummary {
    /// Read `summary.json` at `path`, refusing another version before its fields.
    pub fn read(path: &Path) -> Result<Self, SummaryError> {
        let text = std::fs::read_to_string(path).map_err(|source| SummaryError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text).map_err(|e| e.at(path))
    }

    /// Parse a summary's text.
    pub fn from_json(text: &str) -> Result<Self, SummaryError> {
        #[derive(Deserialize)]
        struct Versioned {
            #[serde(default)]
            version: u32,
        }
        let parse = |source| SummaryError::Parse {
            path: PathBuf::new(),
            source,
        };
        let Versioned { version } = serde_json::from_str(text).map_err(parse)?;
        if version != SUMMARY_VERSION {
            return Err(SummaryError::Version {
                path: PathBuf::new(),
                found: version,
            });
        }
        serde_json::from_str(text).map_err(parse)
    }

    /// Write it as `summary.json`'s pretty JSON.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(std::io::Error::other)?;
        std::fs::write(path, text)
    }

    /// The first arm's figures (the only arm's, in the single-arm form).
    pub fn first_arm(&self) -> Option<&ArmSummary> {
        self.arms.first()
    }
}

impl SummaryError {
    fn at(self, path: &Path) -> Self {
        let path = path.to_path_buf();
        match self {
            Self::Io { source, .. } => Self::Io { path, source },
            Self::Version { found, .. } => Self::Version { path, found },
            Self::Parse { source, .. } => Self::Parse { path, source },
        }
    }
}

#[cfg(test)]
mod tests;
