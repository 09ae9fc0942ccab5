//! What a recording holds beyond Foxglove's schemas so that `ctwin replay` can re-run the
//! identical cycle: JSON messages on three topics, f64 values written so that they read back
//! bit for bit.
//!
//! - [`SETUP_TOPIC`] (once, at the start): [`SetupRecord`] — the tracker's calibration and
//!   settings and, per arm, what its controller was built with;
//! - [`FRAME_TOPIC`] (every frame): [`FrameInfo`] — the frame's stamp, sequence and which
//!   region of the frame each recorded image covers;
//! - `/<arm>/control/cycle` (every frame, per arm, [`cycle_topic`]): [`CycleRecord`] — what
//!   the cycle measured, was asked, saw and commanded.

use crate::spec::KnownLoad;
use ctwin_assets::catalog::{Catalog, CatalogError};
use ctwin_controller::control::{ArmSetup, ControllerConfig, Mode};
use ctwin_controller::kinematics::ManipulatorGeometry;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::{CameraModel, Distortion, Intrinsics, StereoRig};
use ctwin_tracker::TrackerConfig;
use serde::{Deserialize, Serialize};

/// Version of these records.
pub const RECORD_FORMAT: u32 = 1;
/// Topic of the [`SetupRecord`].
pub const SETUP_TOPIC: &str = "/ctwin/setup";
/// Topic of the [`FrameInfo`] records.
pub const FRAME_TOPIC: &str = "/camera/frame";

/// Topic of arm `name`'s [`CycleRecord`]s.
pub fn cycle_topic(name: &str) -> String {
    format!("/{name}/control/cycle")
}

/// One lens of a calibration, exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LensRecord {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Distortion.
    pub distortion: Distortion,
}

/// A stereo calibration, exactly (a rig file's mm and degrees would round it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RigRecord {
    /// Left lens.
    pub left: LensRecord,
    /// Right lens.
    pub right: LensRecord,
    /// `ll_T_rl`.
    pub ll_t_rl: Pose,
}

impl RigRecord {
    /// The record of `rig`.
    pub fn of(rig: &StereoRig) -> Self {
        let lens = |c: &CameraModel| LensRecord {
            width: c.width,
            height: c.height,
            intrinsics: c.intrinsics,
            distortion: c.distortion,
        };
        Self {
            left: lens(&rig.left),
            right: lens(&rig.right),
            ll_t_rl: rig.ll_t_rl,
        }
    }

    /// The rig again, validated as any calibration is.
    pub fn rig(&self) -> Result<StereoRig, ctwin_geometry::CameraError> {
        let lens = |l: &LensRecord| CameraModel::new(l.width, l.height, l.intrinsics, l.distortion);
        StereoRig::new(lens(&self.left)?, lens(&self.right)?, self.ll_t_rl)
    }
}

/// What one arm's controller was built with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmSetupRecord {
    /// Name.
    pub name: String,
    /// Marker id in the committed catalog.
    pub marker_id: u32,
    /// The controller's kinematic model.
    pub geometry: ManipulatorGeometry,
    /// Registration `tc_T_ll`.
    pub tc_t_ll: Pose,
    /// `wm_T_tip`.
    pub wm_t_tip: Pose,
    /// The controller's settings.
    pub control: ControllerConfig,
    /// The registered controller that ran in place of the built-in law, by name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<String>,
    /// The load the arm carried, when it is known (the twin's runs; `ctwin identify` needs
    /// it). Recordings from before it was written read as `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load: Option<KnownLoad>,
}

/// The setup of a recorded run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetupRecord {
    /// [`RECORD_FORMAT`].
    pub format: u32,
    /// The scenario's name.
    pub scenario: String,
    /// Nominal period (s).
    pub dt: f64,
    /// The calibration the tracker read the images with.
    pub tracker_rig: RigRecord,
    /// The tracker's settings.
    pub tracker: TrackerConfig,
    /// The registered marker source that ran in place of ctwin's tracker, by name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_source: Option<String>,
    /// The arms, in the cycle's order.
    pub arms: Vec<ArmSetupRecord>,
}

impl SetupRecord {
    /// The arms as the cycle takes them (markers from the committed catalog).
    pub fn arm_setups(&self) -> Result<Vec<ArmSetup>, CatalogError> {
        let catalog = Catalog::committed()?;
        self.arms
            .iter()
            .map(|a| {
                Ok(ArmSetup {
                    name: a.name.clone(),
                    marker: catalog.marker(a.marker_id)?,
                    geometry: a.geometry,
                    tc_t_ll: a.tc_t_ll,
                    wm_t_tip: a.wm_t_tip,
                    config: a.control,
                    controller: a.controller.clone(),
                })
            })
            .collect()
    }
}

/// A rectangle of full-frame pixels `[x0, y0, x1, y1]`.
pub type RectRecord = [i32; 4];

/// One frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameInfo {
    /// The frame's stamp (ns).
    pub stamp_ns: u64,
    /// The source's sequence number.
    pub sequence: u64,
    /// The frame's size (px).
    pub frame_size: [u32; 2],
    /// The region the left and right images cover.
    pub regions: [RectRecord; 2],
    /// Whether this frame's tracker regions (`/ll/region`, `/rl/region`) are recorded.
    pub regions_recorded: bool,
    /// The mid-exposure stamp of the frame the cycle tracked (ns), `None` in a cycle that
    /// had none (a camera on its own clock has a frame only in some cycles). A recording
    /// from before the camera clock lacks the field: each cycle then had its frame, stamped
    /// `stamp_ns` (see [`Self::frame_stamp_recorded`]).
    #[serde(default)]
    pub frame_stamp_ns: Option<u64>,
    /// Whether [`Self::frame_stamp_ns`] is recorded (false: a recording from before it).
    #[serde(default)]
    pub frame_stamp_recorded: bool,
}

impl FrameInfo {
    /// The stamp of the frame this cycle read, or `None` when it read none.
    pub fn frame_stamp(&self) -> Option<u64> {
        if self.frame_stamp_recorded {
            self.frame_stamp_ns
        } else {
            Some(self.stamp_ns)
        }
    }
}

/// One arm in one cycle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CycleRecord {
    /// The frame's stamp (ns).
    pub stamp_ns: u64,
    /// Measured configuration `ψ` (rad, m) and its stamp (ns).
    pub measured: [f64; 6],
    /// When the configuration was measured (ns).
    pub measured_stamp_ns: u64,
    /// Measured configuration rate, if the driver gave one.
    pub measured_rate: Option<[f64; 6]>,
    /// The target `tc_T_tip`.
    pub target: Pose,
    /// Whether an operation transition forced open loop.
    pub operation_transition: bool,
    /// The tracker's `ll_T_wm`, when it reported one.
    pub ll_t_wm: Option<Pose>,
    /// `tc_T_tip` from vision the controller accepted.
    pub vision: Option<Pose>,
    /// The mode.
    pub mode: Mode,
    /// The commanded configuration rate.
    pub rate: [f64; 6],
    /// Whether the cycle commanded the arm. A cycle that did not (before the first frame,
    /// or while the joint states stalled) is recorded with its measured state and target
    /// only (`mode` open loop, `rate` zero), for a replay's history; a recording from before
    /// lacks the field and such cycles.
    #[serde(default = "commanded_by_default")]
    pub commanded: bool,
}

fn commanded_by_default() -> bool {
    true
}
