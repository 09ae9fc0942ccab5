//! The parts of `summary.json` beside the arms: the renderer's settings, the stages' times,
//! and what only some runs have (an occluder, faults, a robot, a suture, a camera clock).

use super::{figure, figures};
use crate::record::{FaultCounts, PhaseRecord};
use crate::runner::robot::{LinkFigures, TruthSource};
use ctwin_controller::task::SutureFailure;
use ctwin_twin::CouplingStats;
use serde::{Deserialize, Serialize};

/// The renderer's anti-aliasing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RenderSummary {
    /// Samples per pixel side rendered and averaged down.
    pub supersampling: u32,
    /// Multisample count.
    pub msaa_samples: u32,
}

/// The occluder's window.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OcclusionSummary {
    /// Whose marker it hides.
    pub arm: String,
    /// Start (s).
    #[serde(deserialize_with = "figure")]
    pub start_s: f64,
    /// End (s).
    #[serde(deserialize_with = "figure")]
    pub end_s: f64,
}

/// Wall milliseconds per frame, by stage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageMs {
    /// Reading the arms' shapes and building the scene.
    #[serde(deserialize_with = "figure")]
    pub scene: f64,
    /// Rendering the tracker's regions and reading them back.
    #[serde(deserialize_with = "figure")]
    pub render: f64,
    /// Tracking.
    #[serde(deserialize_with = "figure")]
    pub track: f64,
    /// The controllers and the commands.
    #[serde(deserialize_with = "figure")]
    pub control: f64,
    /// Recording (MCAP).
    #[serde(deserialize_with = "figure")]
    pub record: f64,
    /// Advancing the simulated arms by one period.
    #[serde(deserialize_with = "figure")]
    pub sim: f64,
}

/// The tracker's stages inside `track` (ms per frame): the follow, then per lens (at the
/// same time) the search's corner maps and detection, then the fusion.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackerMs {
    /// Following the markers from their predicted poses.
    #[serde(deserialize_with = "figure")]
    pub follow: f64,
    /// Share of markers the follow settled without a search (0–1, mean over frames).
    #[serde(deserialize_with = "figure")]
    pub followed_share: f64,
    /// Eq. (1)–(2) maps, left and right lens.
    #[serde(deserialize_with = "figures")]
    pub corner_maps: [f64; 2],
    /// §III.A.2–B detection, left and right lens.
    #[serde(deserialize_with = "figures")]
    pub detect: [f64; 2],
    /// Eq. (3) and the next frame's regions.
    #[serde(deserialize_with = "figure")]
    pub fuse: f64,
}

/// What the injected faults did, summed over arms, with the worst following error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultSummary {
    /// The counts, field by field as [`FaultCounts`].
    #[serde(flatten)]
    pub counts: FaultCounts,
    /// The largest ε_P of any arm after the settling hold (mm).
    #[serde(deserialize_with = "figure")]
    pub worst_position_mm: f64,
    /// The largest ε_R of any arm after the settling hold (°).
    #[serde(deserialize_with = "figure")]
    pub worst_rotation_deg: f64,
}

/// The transport's figures, on a robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotSummary {
    /// The endpoint.
    pub endpoint: String,
    /// The arm's namespace.
    pub namespace: String,
    /// Where the statistics' truth came from.
    pub truth_source: TruthSource,
    /// Frames that came.
    pub frames: usize,
    /// Payload bytes received (states, frames, truth).
    pub bytes_received: u64,
    /// Image and camera-info bytes per frame (both lenses).
    #[serde(deserialize_with = "figure")]
    pub frame_bytes_per_frame: f64,
    /// Payloads that did not decode.
    pub dropped: u64,
    /// Wall seconds from connecting to the first frame.
    #[serde(deserialize_with = "figure")]
    pub first_frame_s: f64,
    /// Complete stereo frames passed over for a newer one (free-running cameras).
    pub frames_dropped: u64,
    /// Frames refused for their pixels (an unknown encoding, sizes that disagree).
    pub frames_refused: u64,
    /// Where the tracker's rig came from: `scenario` or `camera_info`.
    pub calibration: String,
    /// Whether the robot ran free rather than in lock-step.
    pub free_running: bool,
    /// How the wire's `camera_info` rig differs from the scenario's.
    pub calibration_disagreements: Vec<String>,
    /// Why the robot was lost, when it was (the run ends there).
    pub lost: Option<String>,
}

impl RobotSummary {
    /// The summary of a link's figures, lost for `lost` when it was.
    pub fn new(link: &LinkFigures, lost: Option<&str>) -> Self {
        Self {
            endpoint: link.endpoint.clone(),
            namespace: link.namespace.clone(),
            truth_source: link.truth_source,
            frames: link.frames,
            bytes_received: link.bytes_received,
            frame_bytes_per_frame: link.frame_bytes_per_frame,
            dropped: link.dropped,
            first_frame_s: link.first_frame_s,
            frames_dropped: link.frames_dropped,
            frames_refused: link.frames_refused,
            calibration: link.calibration.to_string(),
            free_running: link.free_running,
            calibration_disagreements: link.calibration_disagreements.clone(),
            lost: lost.map(str::to_string),
        }
    }
}

/// A suture's figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SutureSummary {
    /// The needle is through.
    pub success: bool,
    /// Why not, in words.
    pub reason: Option<String>,
    /// Why not, as data (`reason` tags the kind).
    pub reason_detail: Option<SutureFailure>,
    /// Distance of the puncture from the planned entry (mm), when the skin was punctured.
    pub entry_error_mm: Option<f64>,
    /// Distance of the exit from the planned exit (mm), when the tip came out.
    pub exit_error_mm: Option<f64>,
    /// The tissue's damage (mm): the track's slip at entry and exit, and the jaws' bruise.
    #[serde(deserialize_with = "figure")]
    pub tissue_tear_mm: f64,
    /// Of it, the jaws' bruise (mm).
    #[serde(deserialize_with = "figure")]
    pub jaw_bruise_mm: f64,
    /// Largest force a jaw pressed the tissue with (N).
    #[serde(deserialize_with = "figure")]
    pub jaw_on_grape_peak_n: f64,
    /// Largest force between the two grips while both held the needle (N).
    pub handoff_peak_force_n: Option<f64>,
    /// Its root mean square over the frames both held it (N).
    pub handoff_rms_force_n: Option<f64>,
    /// How the rods and the task world were solved together.
    pub coupling: CouplingStats,
    /// From the start to the needle through (s).
    pub completion_s: Option<f64>,
    /// Times the needle was lost.
    pub drops: usize,
    /// Each phase: its start and each arm's mode in most of its frames.
    pub phases: Vec<PhaseRecord>,
    /// Every event of the task physics, timed.
    pub events: serde_json::Value,
    /// Whether the task's open/closed-loop switch was on.
    pub switch: bool,
    /// The hand-off's dwell (s).
    pub handoff_dwell_s: Option<f64>,
    /// Each frame's figures, as CSV.
    pub frames_csv: String,
}

/// The camera's clock as the controller measured it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraTimingSummary {
    /// Frames per second.
    #[serde(deserialize_with = "figure")]
    pub rate_hz: f64,
    /// From mid-exposure to arrival (ms).
    #[serde(deserialize_with = "figure")]
    pub latency_ms: f64,
    /// The latency's largest excess over `latency_ms` (ms).
    #[serde(deserialize_with = "figure")]
    pub latency_jitter_ms: f64,
}
