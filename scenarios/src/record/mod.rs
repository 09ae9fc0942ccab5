//! What one run gives: each arm's samples and mode events, the stage times, the suture's
//! record and the faults' counts.

mod convergence;
mod fault_counts;
mod suture;

pub use convergence::{
    Convergence, MAX_REJECTED_FRACTION, MAX_SWITCHES_PER_S, MIN_REJECTED, MIN_SWITCHES, convergence,
};
pub use fault_counts::FaultCounts;
pub use suture::{PhaseRecord, SutureFrame, SutureOutcome, SutureRecord, SutureTruth, frames_csv};

use crate::spec::LoopSpec;
use ctwin_controller::control::{CycleCounters, Mode, ModeEvent};
use ctwin_controller::kinematics::Configuration;
use ctwin_geometry::Pose;
use ctwin_geometry::pose::pose_gap;
use ctwin_tracker::LossReason;
use serde::Serialize;

/// One arm in one frame of the record.
#[derive(Clone, Debug, Serialize)]
pub struct Sample {
    /// Time (s).
    pub time: f64,
    /// Target `tc_T_tip`.
    pub target: Pose,
    /// True `tc_T_tip` (in the believed trocar frame, where the target is given).
    pub truth: Pose,
    /// `tc_T_tip` from vision (eq. 7), when the tracker reported the marker.
    pub vision: Option<Pose>,
    /// Mode of the cycle.
    pub mode: Mode,
    /// Pixels rendered (both lenses) in the frame.
    pub pixels: u64,
    /// The measured configuration the cycle started from.
    pub configuration: Configuration,
    /// The configuration rate it commanded.
    pub rate: [f64; 6],
    /// Why the tracker did not report the marker, when it did not.
    pub loss: Option<LossReason>,
    /// True `tc_T_tip` at the frame's mid-exposure stamp, when the frame is older than the
    /// cycle (a camera with latency): what the vision pose is measured against.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth_at_frame: Option<Pose>,
}

impl Sample {
    /// The following error: target against the true tip (m, rad).
    pub fn following_gap(&self) -> (f64, f64) {
        pose_gap(&self.target, &self.truth)
    }

    /// The vision error: the tracker's tip against the true tip (m, rad), when it saw one.
    pub fn vision_gap(&self) -> Option<(f64, f64)> {
        self.vision
            .map(|v| pose_gap(&v, self.truth_at_frame.as_ref().unwrap_or(&self.truth)))
    }
}

/// Wall time of one frame's stages (s).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct StageTimes {
    /// Reading the arms' shapes and building the scene.
    pub scene: f64,
    /// Rendering the regions the tracker reads (and reading them back).
    pub render: f64,
    /// Tracking.
    pub track: f64,
    /// The tracker's stages inside `track`, per lens (the lenses run at the same time).
    pub tracker: TrackerStageTimes,
    /// The controllers and the commands.
    pub control: f64,
    /// Recording (MCAP).
    pub record: f64,
    /// Advancing the simulated arms by one period.
    pub sim: f64,
}

/// The tracker's stages of one frame (s), from [`ctwin_tracker::TrackTimings`].
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct TrackerStageTimes {
    /// Following the markers reported a moment ago from their predicted poses.
    pub follow: f64,
    /// Share of markers the follow settled without a search (mean over frames).
    pub followed_share: f64,
    /// Eq. (1)–(2) maps, left and right lens.
    pub corner_maps: [f64; 2],
    /// §III.A.2–B detection, left and right lens.
    pub detect: [f64; 2],
    /// Eq. (3) and the next frame's regions.
    pub fuse: f64,
}

impl TrackerStageTimes {
    pub(crate) fn from_timings(t: &ctwin_tracker::TrackTimings, markers: usize) -> Self {
        Self {
            follow: t.follow,
            followed_share: t.followed as f64 / markers.max(1) as f64,
            corner_maps: t.lens.map(|l| l.corner_maps),
            detect: t.lens.map(|l| l.detect),
            fuse: t.fuse,
        }
    }

    pub(crate) fn add(&mut self, o: &TrackerStageTimes) {
        self.follow += o.follow;
        self.followed_share += o.followed_share;
        for lens in 0..2 {
            self.corner_maps[lens] += o.corner_maps[lens];
            self.detect[lens] += o.detect[lens];
        }
        self.fuse += o.fuse;
    }

    pub(crate) fn scaled(&self, s: f64) -> TrackerStageTimes {
        TrackerStageTimes {
            follow: self.follow * s,
            followed_share: self.followed_share * s,
            corner_maps: self.corner_maps.map(|t| t * s),
            detect: self.detect.map(|t| t * s),
            fuse: self.fuse * s,
        }
    }
}

impl StageTimes {
    pub(crate) fn add(&mut self, o: &StageTimes) {
        self.scene += o.scene;
        self.render += o.render;
        self.track += o.track;
        self.tracker.add(&o.tracker);
        self.control += o.control;
        self.record += o.record;
        self.sim += o.sim;
    }

    pub(crate) fn scaled(&self, s: f64) -> StageTimes {
        StageTimes {
            scene: self.scene * s,
            render: self.render * s,
            track: self.track * s,
            tracker: self.tracker.scaled(s),
            control: self.control * s,
            record: self.record * s,
            sim: self.sim * s,
        }
    }
}

/// One arm's record.
#[derive(Clone, Debug, Serialize)]
pub struct ArmRecord {
    /// The arm's name.
    pub name: String,
    /// Every frame.
    pub samples: Vec<Sample>,
    /// Mode changes and rejected measurements.
    pub events: Vec<ModeEvent>,
}

/// A finished run.
#[derive(Clone, Debug, Serialize)]
pub struct LoopRecord {
    /// One per arm, in the spec's order.
    pub arms: Vec<ArmRecord>,
    /// Wall time per frame (s), mean.
    pub wall_per_frame: f64,
    /// Wall time per frame and stage (s), mean.
    pub stages: StageTimes,
    /// The cycle's counts (stepped, missing and stale frames).
    #[serde(skip)]
    pub counters: CycleCounters,
    /// The suture's record, for a suture run.
    pub suture: Option<SutureRecord>,
    /// What the injected faults did and what the limit checks found (with faults).
    pub faults: Option<FaultCounts>,
    /// The camera's timing as the cycle measured it.
    #[serde(skip)]
    pub camera_timing: Option<ctwin_controller::control::CameraTiming>,
    /// Frames that arrived but were passed over for a newer one before a cycle read them (a
    /// camera faster than the loop; the transport counts its own in its link figures).
    pub frames_superseded: u64,
}

impl LoopRecord {
    /// The first arm's frames (the whole record of a single-arm run).
    pub fn samples(&self) -> &[Sample] {
        self.arms.first().map_or(&[], |a| a.samples.as_slice())
    }

    /// The first arm's events.
    pub fn events(&self) -> &[ModeEvent] {
        self.arms.first().map_or(&[], |a| a.events.as_slice())
    }
}

impl ArmRecord {
    /// An empty record per arm of `spec`, with room for the run's frames.
    pub fn empty_for(spec: &LoopSpec) -> Vec<ArmRecord> {
        spec.arms
            .iter()
            .map(|a| ArmRecord {
                name: a.name.clone(),
                samples: Vec::with_capacity(spec.frames()),
                events: Vec::new(),
            })
            .collect()
    }
}
