//! Closed-loop scenario files (TOML; mm, degrees, grams and seconds at this edge). Every key
//! but `name`, `manipulator.load_g`, `control.mode` and `path.kind` (with what its kind needs)
//! is optional; the comments give the defaults.
//!
//! ```toml
//! name = "cube-120g-closed"
//! seed = 1                       # sensor noise (0)
//! frame_rate_hz = 60             # control and camera rate (60)
//! duration_s = 30.0              # cut the path, or hold its last target, to this length
//! [manipulator]
//! load_g = 120.0                 # tip load
//! mismatch = true                # the simulator's documented plant mismatch (true)
//! marker_id = 3                  # catalog marker on the wrist (3)
//! mounting_position_mm = [0.0, 0.0, 0.0]   # world_T_tc (stem along world −x, gravity
//! mounting_rpy_deg = [-90.0, 0.0, 90.0]    #   along +y_tc: the simulator's default)
//! [manipulator.geometry]         # the nominal geometry (DESIGN.md §3), shared by plant and model
//! outer_diameter_mm = 8.0
//! segment1_length_mm = 40.0
//! rigid_link_mm = 10.0
//! segment2_length_mm = 25.0
//! tip_offset_mm = 15.0
//! [camera]
//! rig = "../../controller/rigs/default.toml"   # stereo rig file, relative to this file
//! tracker_rig = "wrong.toml"     # the calibration the tracker believes (the rig)
//! position_mm = [-35.0, 0.0, 100.0]  # left lens in {tc}
//! look_at_mm = [25.0, 0.0, 100.0]    # where its optical axis points, in {tc}
//! down = [0.0, 1.0, 0.0]             # image-down direction in {tc}
//! [control]
//! mode = "closed"                # "closed" (vision feedback) or "open"
//! vision_timeout_s = 2.0         # predicted (eq. 10) this long without vision, then open (2)
//! feed_forward = 0.0             # target-velocity feed-forward, 0 (eq. 9) to 1 (0)
//! [path]
//! kind = "cube"                  # "cube" (the paper's box), "hold" or "waypoints"
//! size_mm = [20.0, 40.0, 40.0]   # cube: x (between the two orientation faces), y, z
//! centre_mm = [25.0, 0.0, 95.0]  # cube: centre in {tc}
//! speed_mm_s = 10.0              # cube, waypoints: tip speed along the path
//! tilt_deg = 45.0                # cube: R_t = rot_x(tilt) on the far x face, I on the near (45)
//! position_mm = [0.0, 0.0, 110.0]  # hold: target position in {tc}
//! rpy_deg = [0.0, 0.0, 0.0]        # hold: target orientation
//! duration_s = 3.0                 # hold: how long
//! angular_speed_deg_s = 30.0       # waypoints: turning speed (30)
//! [[path.waypoints]]               # waypoints: the first is the start
//! position_mm = [25.0, 0.0, 95.0]
//! rpy_deg = [0.0, 0.0, 0.0]        # (0, 0, 0)
//! speed_mm_s = 5.0                 # to reach this one (the path's speed)
//! hold_s = 0.5                     # stay this long once there (0)
//! [occlusion]                    # optional: a hex key slides in over the marker, hides it
//! start_s = 2.0                  #   from start_s to end_s, and slides out again
//! end_s = 2.5
//! [render]                       # as in scene files
//! supersampling = 2              # 1 (no anti-aliasing) to 4 (2)
//! msaa_samples = 1               # 1 (off) or 4 (1)
//! sensor = "endoscope"           # "endoscope" (noise, blur) or "ideal"
//! [[operation_transition]]      # optional, any number: the arm forced into open loop (the
//! start_s = 10.0                 #   paper's dual-arm hand-over), closed loop again after
//! end_s = 12.0
//! [output]
//! mcap = true                    # write run.mcap (true)
//! images_every = 30              # frames between recorded stereo images; 0: none (30)
//! plots = true                   # write path.png and errors.png (true)
//! ```
//!
//! Bad files are reported as `file:line: field: what was expected`.

use crate::units::pose_from_mm_rpy_deg;
use ctwin_assets::catalog::Catalog;
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::camera::load_rig;
use ctwin_controller::control::ControllerConfig;
use ctwin_controller::toml_location::{FileError, read_file};
use ctwin_render::RenderSettings;
use ctwin_sim::manipulator::{ArmParameters, Mismatch};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::path::Path;
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: Spanned<String>,
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    frame_rate_hz: Option<Spanned<f64>>,
    #[serde(default)]
    duration_s: Option<Spanned<f64>>,
    manipulator: ManipulatorSpec,
    #[serde(default)]
    camera: Option<CameraSpec>,
    control: ControlSpec,
    path: PathSpec,
    #[serde(default)]
    occlusion: Option<WindowSpec>,
    #[serde(default)]
    operation_transition: Vec<WindowSpec>,
    #[serde(default)]
    render: Option<crate::scene_file::RenderSpec>,
    #[serde(default)]
    output: Option<OutputSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ManipulatorSpec {
    load_g: Spanned<f64>,
    #[serde(default = "yes")]
    mismatch: bool,
    #[serde(default)]
    marker_id: Option<Spanned<u32>>,
    #[serde(default)]
    mounting_position_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    mounting_rpy_deg: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    geometry: Option<GeometrySpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GeometrySpec {
    #[serde(default)]
    outer_diameter_mm: Option<Spanned<f64>>,
    #[serde(default)]
    segment1_length_mm: Option<Spanned<f64>>,
    #[serde(default)]
    rigid_link_mm: Option<Spanned<f64>>,
    #[serde(default)]
    segment2_length_mm: Option<Spanned<f64>>,
    #[serde(default)]
    tip_offset_mm: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraSpec {
    #[serde(default)]
    rig: Option<Spanned<String>>,
    #[serde(default)]
    tracker_rig: Option<Spanned<String>>,
    #[serde(default)]
    position_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    look_at_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    down: Option<Spanned<[f64; 3]>>,
}

fn yes() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ControlSpec {
    mode: Spanned<String>,
    #[serde(default)]
    vision_timeout_s: Option<Spanned<f64>>,
    #[serde(default)]
    feed_forward: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PathSpec {
    kind: Spanned<String>,
    #[serde(default)]
    size_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    centre_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    speed_mm_s: Option<Spanned<f64>>,
    #[serde(default)]
    tilt_deg: Option<Spanned<f64>>,
    #[serde(default)]
    position_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    rpy_deg: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    duration_s: Option<Spanned<f64>>,
    #[serde(default)]
    angular_speed_deg_s: Option<Spanned<f64>>,
    #[serde(default)]
    waypoints: Option<Spanned<Vec<WaypointSpec>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WaypointSpec {
    position_mm: Spanned<[f64; 3]>,
    #[serde(default)]
    rpy_deg: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    speed_mm_s: Option<Spanned<f64>>,
    #[serde(default)]
    hold_s: Option<Spanned<f64>>,
}

/// A time window (s): `[occlusion]`, `[[operation_transition]]`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WindowSpec {
    start_s: Spanned<f64>,
    end_s: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct OutputSpec {
    #[serde(default = "yes")]
    mcap: bool,
    #[serde(default)]
    images_every: Option<Spanned<i64>>,
    #[serde(default = "yes")]
    plots: bool,
}

/// Seconds a cube or waypoint run holds its first target before the path starts; the
/// following error is taken after it (the paper's runs start from a settled tip).
pub const SETTLE_S: f64 = 2.0;

/// Default turning speed of a waypoint path (rad/s).
pub const DEFAULT_ANGULAR_SPEED: f64 = 30.0 * std::f64::consts::PI / 180.0;

/// Default number of frames between recorded stereo images.
pub const DEFAULT_IMAGES_EVERY: usize = 30;

/// One leg of a waypoint path.
#[derive(Clone, Debug, PartialEq)]
pub struct Leg {
    /// `tc_T_tip` at its end.
    pub target: Pose,
    /// Tip speed on the way (m/s).
    pub speed: f64,
    /// Hold at the end (s).
    pub hold: f64,
}

/// The target path.
#[derive(Clone, Debug, PartialEq)]
pub enum PathKind {
    /// The paper's cube: the edges of a box, orientation `rot_x(tilt)` on the far x face and
    /// `I` on the near one (slerped along the edges between them).
    Cube {
        /// Extent along x, y, z of `{tc}` (m).
        size: [f64; 3],
        /// Centre in `{tc}` (m).
        centre: [f64; 3],
        /// Tip speed along the edges (m/s).
        speed: f64,
        /// Orientation on the far face (rad).
        tilt: f64,
    },
    /// One pose held.
    Hold {
        /// `tc_T_tip` target.
        target: Pose,
        /// Duration (s).
        duration: f64,
    },
    /// Straight legs between poses, the orientation slerped along each leg.
    Waypoints {
        /// `tc_T_tip` at the start.
        start: Pose,
        /// The legs.
        legs: Vec<Leg>,
        /// Turning speed (rad/s): a leg lasts as long as its longer of moving and turning.
        angular_speed: f64,
    },
}

/// What a run writes besides `summary.json`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputOptions {
    /// Write `run.mcap`.
    pub mcap: bool,
    /// Frames between recorded stereo images (0: none).
    pub images_every: usize,
    /// Write the PNG plots.
    pub plots: bool,
}

impl Default for OutputOptions {
    fn default() -> Self {
        Self {
            mcap: true,
            images_every: DEFAULT_IMAGES_EVERY,
            plots: true,
        }
    }
}

/// A parsed scenario (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Seed.
    pub seed: u64,
    /// Control and camera period (s).
    pub dt: f64,
    /// Tip load (kg).
    pub load_kg: f64,
    /// The simulated arm: mounting, geometry, mismatch.
    pub arm: ArmParameters,
    /// Catalog marker on the wrist.
    pub marker_id: u32,
    /// The rig that renders.
    pub rig: StereoRig,
    /// The calibration the tracker uses (the rig unless the scenario gives another).
    pub tracker_rig: StereoRig,
    /// `tc_T_ll`: the endoscope's registration in the trocar frame.
    pub tc_t_ll: Pose,
    /// Closed loop?
    pub closed_loop: bool,
    /// The controller's settings (`dt` from the frame rate).
    pub control: ControllerConfig,
    /// Path.
    pub path: PathKind,
    /// Length of the run (s), when it is not the path's own.
    pub duration: Option<f64>,
    /// Occlusion window (s).
    pub occlusion: Option<(f64, f64)>,
    /// Windows (s) in which an operation transition forces open loop.
    pub operation_transitions: Vec<(f64, f64)>,
    /// How the endoscope images are rendered.
    pub render: RenderSettings,
    /// Outputs.
    pub output: OutputOptions,
}

/// `tc_T_ll` of a lens at `position` looking at `look_at` with image-down towards `down`
/// (all in `{tc}`); `None` when the directions are degenerate.
pub fn look_at(position: Vector3<f64>, look_at: Vector3<f64>, down: Vector3<f64>) -> Option<Pose> {
    Pose::looking_at(position, look_at, down)
}

/// Default `camera.position_mm`, `look_at_mm` and `down`: 60 mm to the −x side of
/// (25, 0, 100) mm, looking along +x_tc with image-down along +y_tc (gravity in the default
/// mounting). The cube scenarios put the camera the same way beside their cube: every tip
/// orientation of the cube path is a rotation about x_tc, so the marker axis stays across the
/// line of sight (60–90° from the optical axis) on the whole path; a camera above would see the
/// far face's rot_x(45°) nearly end-on, where the tracker fails.
pub const DEFAULT_CAMERA_MM: [[f64; 3]; 3] =
    [[-35.0, 0.0, 100.0], [25.0, 0.0, 100.0], [0.0, 1.0, 0.0]];

/// The default `tc_T_ll` ([`DEFAULT_CAMERA_MM`]).
pub fn default_tc_t_ll() -> Pose {
    let [p, a, d] = DEFAULT_CAMERA_MM.map(Vector3::from);
    look_at(p * 1e-3, a * 1e-3, d).expect("the default camera is not degenerate")
}

/// Load a scenario file.
pub fn load_scenario(path: &Path) -> Result<Scenario, FileError> {
    let source = read_file(path)?;
    parse_scenario(&source, path)
}

/// Parse a scenario's text (`path` names it in errors; rig files are found relative to it).
pub fn parse_scenario(source: &str, path: &Path) -> Result<Scenario, FileError> {
    let file: ScenarioFile =
        toml::from_str(source).map_err(|e| FileError::toml(path, source, &e))?;
    let fail = |span: std::ops::Range<usize>, field: &str, message: String| {
        FileError::at(path, source, span, field, message)
    };
    let positive = |v: &Spanned<f64>, field: &str| -> Result<f64, FileError> {
        let x = *v.get_ref();
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(fail(
                v.span(),
                field,
                format!("expected a positive number, got {x}"),
            ))
        }
    };
    let non_negative = |v: &Spanned<f64>, field: &str| -> Result<f64, FileError> {
        let x = *v.get_ref();
        if x.is_finite() && x >= 0.0 {
            Ok(x)
        } else {
            Err(fail(
                v.span(),
                field,
                format!("expected a number ≥ 0, got {x}"),
            ))
        }
    };
    let finite3 = |v: &Spanned<[f64; 3]>, field: &str| -> Result<[f64; 3], FileError> {
        let a = *v.get_ref();
        if a.iter().all(|x| x.is_finite()) {
            Ok(a)
        } else {
            Err(fail(
                v.span(),
                field,
                format!("expected three finite numbers, got {a:?}"),
            ))
        }
    };
    let or3 = |v: &Option<Spanned<[f64; 3]>>, field: &str, default: [f64; 3]| match v {
        Some(v) => finite3(v, field),
        None => Ok(default),
    };
    let rate = match &file.frame_rate_hz {
        Some(r) => positive(r, "frame_rate_hz")?,
        None => 60.0,
    };
    let duration = match &file.duration_s {
        Some(d) => Some(positive(d, "duration_s")?),
        None => None,
    };

    // The arm.
    let m = &file.manipulator;
    let load_g = *m.load_g.get_ref();
    if !(load_g.is_finite() && (0.0..=500.0).contains(&load_g)) {
        return Err(fail(
            m.load_g.span(),
            "manipulator.load_g",
            format!("expected 0 to 500 g, got {load_g}"),
        ));
    }
    let mut arm = ArmParameters::default();
    if !m.mismatch {
        arm.mismatch = Mismatch::none();
    }
    if m.mounting_position_mm.is_some() || m.mounting_rpy_deg.is_some() {
        let (roll, pitch, yaw) = arm.world_t_tc.rpy();
        let default_rpy = [roll, pitch, yaw].map(f64::to_degrees);
        arm.world_t_tc = pose_from_mm_rpy_deg(
            or3(
                &m.mounting_position_mm,
                "manipulator.mounting_position_mm",
                [0.0; 3],
            )?,
            or3(
                &m.mounting_rpy_deg,
                "manipulator.mounting_rpy_deg",
                default_rpy,
            )?,
        );
    }
    if let Some(g) = &m.geometry {
        let geometry = &mut arm.geometry;
        for (value, field, target) in [
            (
                &g.outer_diameter_mm,
                "manipulator.geometry.outer_diameter_mm",
                &mut geometry.outer_diameter,
            ),
            (
                &g.segment1_length_mm,
                "manipulator.geometry.segment1_length_mm",
                &mut geometry.segment1_length,
            ),
            (
                &g.rigid_link_mm,
                "manipulator.geometry.rigid_link_mm",
                &mut geometry.rigid_link_length,
            ),
            (
                &g.segment2_length_mm,
                "manipulator.geometry.segment2_length_mm",
                &mut geometry.segment2_length,
            ),
            (
                &g.tip_offset_mm,
                "manipulator.geometry.tip_offset_mm",
                &mut geometry.tip_offset,
            ),
        ] {
            if let Some(v) = value {
                *target = positive(v, field)? * 1e-3;
            }
        }
    }
    let manipulator_span = m.load_g.span();
    arm.validate()
        .map_err(|e| fail(manipulator_span.clone(), "manipulator", e.to_string()))?;
    let marker_id = match &m.marker_id {
        Some(id) => {
            let catalog = Catalog::committed()
                .map_err(|e| fail(id.span(), "manipulator.marker_id", e.to_string()))?;
            catalog.marker(*id.get_ref()).map_err(|e| {
                fail(
                    id.span(),
                    "manipulator.marker_id",
                    format!("expected a marker of the committed catalog: {e}"),
                )
            })?;
            *id.get_ref()
        }
        None => 3,
    };

    // The camera.
    let base = path.parent().unwrap_or(Path::new("."));
    let rig_at = |v: &Spanned<String>, field: &str| {
        load_rig(&base.join(v.get_ref())).map_err(|e| fail(v.span(), field, e.to_string()))
    };
    let (rig, tracker_rig, tc_t_ll) = match &file.camera {
        None => (
            StereoRig::default_endoscope(),
            StereoRig::default_endoscope(),
            default_tc_t_ll(),
        ),
        Some(c) => {
            let rig = match &c.rig {
                Some(v) => rig_at(v, "camera.rig")?,
                None => StereoRig::default_endoscope(),
            };
            let tracker_rig = match &c.tracker_rig {
                Some(v) => rig_at(v, "camera.tracker_rig")?,
                None => rig.clone(),
            };
            let [dp, da, dd] = DEFAULT_CAMERA_MM;
            let position = Vector3::from(or3(&c.position_mm, "camera.position_mm", dp)?);
            let target = Vector3::from(or3(&c.look_at_mm, "camera.look_at_mm", da)?);
            let down = Vector3::from(or3(&c.down, "camera.down", dd)?);
            let span = c
                .look_at_mm
                .as_ref()
                .or(c.position_mm.as_ref())
                .or(c.down.as_ref())
                .map_or(0..0, |s| s.span());
            let pose = look_at(position * 1e-3, target * 1e-3, down).ok_or_else(|| {
                fail(
                    span,
                    "camera.look_at_mm",
                    "expected a look-at point away from the lens and a `down` across the line of sight"
                        .into(),
                )
            })?;
            (rig, tracker_rig, pose)
        }
    };

    let closed_loop = match file.control.mode.get_ref().as_str() {
        "closed" => true,
        "open" => false,
        other => {
            return Err(fail(
                file.control.mode.span(),
                "control.mode",
                format!("expected \"closed\" or \"open\", got \"{other}\""),
            ));
        }
    };

    let mut control = ControllerConfig {
        dt: 1.0 / rate,
        ..ControllerConfig::default()
    };
    if let Some(v) = &file.control.vision_timeout_s {
        control.vision_timeout = non_negative(v, "control.vision_timeout_s")?;
    }
    if let Some(v) = &file.control.feed_forward {
        let f = *v.get_ref();
        if !(0.0..=1.0).contains(&f) {
            return Err(fail(
                v.span(),
                "control.feed_forward",
                format!("expected 0 to 1, got {f}"),
            ));
        }
        control.feed_forward = f;
    }

    // The path.
    let p = &file.path;
    let need = |o: &Option<Spanned<f64>>, field: &str| -> Result<f64, FileError> {
        match o {
            Some(v) => positive(v, field),
            None => Err(fail(p.kind.span(), field, "missing".into())),
        }
    };
    let need3 = |o: &Option<Spanned<[f64; 3]>>, field: &str| -> Result<[f64; 3], FileError> {
        match o {
            Some(v) => finite3(v, field),
            None => Err(fail(p.kind.span(), field, "missing".into())),
        }
    };
    let path_kind = match p.kind.get_ref().as_str() {
        "cube" => {
            let size = need3(&p.size_mm, "path.size_mm")?;
            if size.iter().any(|s| *s <= 0.0) {
                return Err(fail(
                    p.size_mm.as_ref().expect("read").span(),
                    "path.size_mm",
                    "expected three positive lengths".into(),
                ));
            }
            let tilt = match &p.tilt_deg {
                Some(t) if t.get_ref().is_finite() => t.get_ref().to_radians(),
                Some(t) => {
                    return Err(fail(
                        t.span(),
                        "path.tilt_deg",
                        "expected a finite angle".into(),
                    ));
                }
                None => std::f64::consts::FRAC_PI_4,
            };
            PathKind::Cube {
                size: size.map(|v| v * 1e-3),
                centre: need3(&p.centre_mm, "path.centre_mm")?.map(|v| v * 1e-3),
                speed: need(&p.speed_mm_s, "path.speed_mm_s")? * 1e-3,
                tilt,
            }
        }
        "hold" => PathKind::Hold {
            target: pose_from_mm_rpy_deg(
                need3(&p.position_mm, "path.position_mm")?,
                or3(&p.rpy_deg, "path.rpy_deg", [0.0; 3])?,
            ),
            duration: need(&p.duration_s, "path.duration_s")?,
        },
        "waypoints" => {
            let Some(list) = &p.waypoints else {
                return Err(fail(p.kind.span(), "path.waypoints", "missing".into()));
            };
            if list.get_ref().len() < 2 {
                return Err(fail(
                    list.span(),
                    "path.waypoints",
                    format!(
                        "expected at least two waypoints, got {}",
                        list.get_ref().len()
                    ),
                ));
            }
            let default_speed = match &p.speed_mm_s {
                Some(v) => Some(positive(v, "path.speed_mm_s")? * 1e-3),
                None => None,
            };
            let angular_speed = match &p.angular_speed_deg_s {
                Some(v) => positive(v, "path.angular_speed_deg_s")?.to_radians(),
                None => DEFAULT_ANGULAR_SPEED,
            };
            let mut poses = Vec::new();
            let mut legs = Vec::new();
            for (i, w) in list.get_ref().iter().enumerate() {
                let field = |f: &str| format!("path.waypoints[{i}].{f}");
                let pose = pose_from_mm_rpy_deg(
                    finite3(&w.position_mm, &field("position_mm"))?,
                    or3(&w.rpy_deg, &field("rpy_deg"), [0.0; 3])?,
                );
                let hold = match &w.hold_s {
                    Some(h) => non_negative(h, &field("hold_s"))?,
                    None => 0.0,
                };
                let speed = match (&w.speed_mm_s, default_speed) {
                    (Some(v), _) => positive(v, &field("speed_mm_s"))? * 1e-3,
                    (None, Some(v)) => v,
                    (None, None) if i == 0 => 0.0,
                    (None, None) => {
                        return Err(fail(
                            w.position_mm.span(),
                            &field("speed_mm_s"),
                            "missing (and no path.speed_mm_s)".into(),
                        ));
                    }
                };
                poses.push(pose);
                if i > 0 {
                    legs.push(Leg {
                        target: pose,
                        speed,
                        hold,
                    });
                }
            }
            PathKind::Waypoints {
                start: poses[0],
                legs,
                angular_speed,
            }
        }
        other => {
            return Err(fail(
                p.kind.span(),
                "path.kind",
                format!("expected \"cube\", \"hold\" or \"waypoints\", got \"{other}\""),
            ));
        }
    };
    let window = |o: &WindowSpec, field: &str| -> Result<(f64, f64), FileError> {
        let (a, b) = (*o.start_s.get_ref(), *o.end_s.get_ref());
        if a.is_finite() && b.is_finite() && 0.0 <= a && a < b {
            Ok((a, b))
        } else {
            Err(fail(
                o.end_s.span(),
                field,
                format!("expected 0 ≤ start_s < end_s, got {a} and {b}"),
            ))
        }
    };
    let occlusion = match &file.occlusion {
        None => None,
        Some(o) => Some(window(o, "occlusion.end_s")?),
    };
    let operation_transitions = file
        .operation_transition
        .iter()
        .map(|o| window(o, "operation_transition.end_s"))
        .collect::<Result<Vec<_>, _>>()?;
    let output = match &file.output {
        None => OutputOptions::default(),
        Some(o) => OutputOptions {
            mcap: o.mcap,
            plots: o.plots,
            images_every: match &o.images_every {
                None => DEFAULT_IMAGES_EVERY,
                Some(n) => usize::try_from(*n.get_ref()).map_err(|_| {
                    fail(
                        n.span(),
                        "output.images_every",
                        format!("expected a whole number ≥ 0, got {}", n.get_ref()),
                    )
                })?,
            },
        },
    };
    let render = match &file.render {
        Some(r) => r.settings(path, source)?,
        None => RenderSettings::default(),
    };
    Ok(Scenario {
        name: file.name.get_ref().clone(),
        seed: file.seed,
        dt: 1.0 / rate,
        load_kg: load_g * 1e-3,
        arm,
        marker_id,
        rig,
        tracker_rig,
        tc_t_ll,
        closed_loop,
        control,
        path: path_kind,
        duration,
        occlusion,
        operation_transitions,
        render,
        output,
    })
}

impl Scenario {
    /// Whether the plant differs from the model (`manipulator.mismatch`).
    pub fn has_mismatch(&self) -> bool {
        self.arm.mismatch != Mismatch::none()
    }

    /// Frames at the start that are settling, not following (a path's initial hold).
    pub fn settle_frames(&self) -> usize {
        match self.path {
            PathKind::Cube { .. } | PathKind::Waypoints { .. } => {
                (SETTLE_S / self.dt).round() as usize
            }
            PathKind::Hold { .. } => 0,
        }
    }

    /// The target of every frame. `fast` shrinks a cube to a quarter of its size (same speed)
    /// and halves a hold, a waypoint path's holds and a set duration: the CI-sized run,
    /// labelled as such by the caller.
    pub fn targets(&self, fast: bool) -> Vec<Pose> {
        let mut targets = match &self.path {
            PathKind::Hold { target, duration } => {
                let n = (duration / self.dt).round().max(1.0) as usize;
                let n = if fast { n.div_ceil(2) } else { n };
                vec![*target; n]
            }
            PathKind::Cube {
                size,
                centre,
                speed,
                tilt,
            } => {
                let scale = if fast { 0.25 } else { 1.0 };
                cube_path(size.map(|s| s * scale), *centre, *speed, *tilt, self.dt)
            }
            PathKind::Waypoints {
                start,
                legs,
                angular_speed,
            } => {
                let hold_scale = if fast { 0.5 } else { 1.0 };
                waypoint_path(start, legs, *angular_speed, hold_scale, self.dt)
            }
        };
        if let Some(d) = self.duration {
            let d = if fast { d / 2.0 } else { d };
            let n = (d / self.dt).round().max(1.0) as usize;
            let last = *targets.last().expect("every path has a target");
            targets.resize(n, last);
        }
        targets
    }

    /// Frames (half-open) of a window given in seconds.
    fn frames_of(&self, (a, b): (f64, f64)) -> std::ops::Range<usize> {
        let f = |t: f64| (t / self.dt).round() as usize;
        f(a)..f(b)
    }

    /// Frames (half-open) during which the occluder hides the marker.
    pub fn occlusion_frames(&self) -> Option<std::ops::Range<usize>> {
        self.occlusion.map(|w| self.frames_of(w))
    }

    /// Frames (half-open) of each operation transition.
    pub fn operation_transition_frames(&self) -> Vec<std::ops::Range<usize>> {
        self.operation_transitions
            .iter()
            .map(|w| self.frames_of(*w))
            .collect()
    }
}

/// Targets from `start` along straight `legs` (position linear, orientation slerped), each
/// leg as long as the longer of moving at its speed and turning at `angular_speed`, then its
/// hold (scaled by `hold_scale`); a [`SETTLE_S`] hold at `start` first.
pub fn waypoint_path(
    start: &Pose,
    legs: &[Leg],
    angular_speed: f64,
    hold_scale: f64,
    dt: f64,
) -> Vec<Pose> {
    let mut out = vec![*start; (SETTLE_S / dt).round() as usize];
    let mut from = *start;
    for leg in legs {
        let distance = (leg.target.translation - from.translation).norm();
        let angle = from.rotation.angle_to(&leg.target.rotation);
        let time = (distance / leg.speed).max(angle / angular_speed);
        let n = (time / dt).ceil().max(1.0) as usize;
        let (qa, qb) = (
            UnitQuaternion::from_rotation_matrix(&from.rotation),
            UnitQuaternion::from_rotation_matrix(&leg.target.rotation),
        );
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let q = qa.try_slerp(&qb, s, 1e-9).unwrap_or(qb);
            out.push(Pose::new(
                q.to_rotation_matrix(),
                from.translation.lerp(&leg.target.translation, s),
            ));
        }
        let hold = (leg.hold * hold_scale / dt).round() as usize;
        out.extend(std::iter::repeat_n(leg.target, hold));
        from = leg.target;
    }
    out
}

/// The tip targets along the twelve edges of a box (an Eulerian-ish tour: each edge once,
/// with the three repeated connections a box needs), at `speed`, sampled every `dt`; the
/// orientation is `rot_x(tilt)` on the face `x = +size_x/2` and `I` on `x = −size_x/2`, linear
/// in x between them. A hold of [`SETTLE_S`] at the start lets the loop settle before the
/// path (and the error statistics) begin.
pub fn cube_path(size: [f64; 3], centre: [f64; 3], speed: f64, tilt: f64, dt: f64) -> Vec<Pose> {
    let c = Vector3::from(centre);
    let h = Vector3::from(size) * 0.5;
    let corner = |sx: f64, sy: f64, sz: f64| c + Vector3::new(sx * h.x, sy * h.y, sz * h.z);
    // Near face square, over to the far face, far face square, back edges.
    let tour = [
        corner(-1.0, -1.0, -1.0),
        corner(-1.0, 1.0, -1.0),
        corner(-1.0, 1.0, 1.0),
        corner(-1.0, -1.0, 1.0),
        corner(-1.0, -1.0, -1.0),
        corner(1.0, -1.0, -1.0),
        corner(1.0, 1.0, -1.0),
        corner(1.0, 1.0, 1.0),
        corner(1.0, -1.0, 1.0),
        corner(1.0, -1.0, -1.0),
        corner(1.0, 1.0, -1.0),
        corner(-1.0, 1.0, -1.0),
        corner(-1.0, 1.0, 1.0),
        corner(1.0, 1.0, 1.0),
        corner(1.0, -1.0, 1.0),
        corner(-1.0, -1.0, 1.0),
    ];
    let pose_at = |p: Vector3<f64>| {
        let s = if h.x > 0.0 {
            (p.x - c.x + h.x) / (2.0 * h.x)
        } else {
            0.0
        };
        Pose::new(Rotation3::from_axis_angle(&Vector3::x_axis(), tilt * s), p)
    };
    let mut out = vec![pose_at(tour[0]); (SETTLE_S / dt).round() as usize];
    let step = speed * dt;
    for w in tour.windows(2) {
        let d = w[1] - w[0];
        let n = (d.norm() / step).ceil().max(1.0) as usize;
        for k in 1..=n {
            out.push(pose_at(w[0] + d * (k as f64 / n as f64)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
name = "t"
[manipulator]
load_g = 120.0
[control]
mode = "closed"
[path]
kind = "cube"
size_mm = [20.0, 40.0, 40.0]
centre_mm = [25.0, 0.0, 95.0]
speed_mm_s = 10.0
"#;

    #[test]
    fn a_cube_scenario_parses_and_walks_the_edges_at_its_speed() {
        let s = parse_scenario(GOOD, Path::new("good.toml")).unwrap();
        assert_eq!(s.dt, 1.0 / 60.0);
        assert!(s.closed_loop && s.has_mismatch());
        let t = s.targets(false);
        // The settling hold, then the tour's length at 10 mm/s.
        let length: f64 = t
            .windows(2)
            .map(|w| (w[1].translation - w[0].translation).norm())
            .sum();
        assert!((length - 0.52).abs() < 1e-3, "{length}");
        let max_step = t
            .windows(2)
            .map(|w| (w[1].translation - w[0].translation).norm())
            .fold(0.0, f64::max);
        assert!(max_step <= 0.01 / 60.0 + 1e-12);
        // Orientation: identity on the near face, 45° on the far one.
        let near = t
            .iter()
            .find(|p| (p.translation.x - 0.015).abs() < 1e-9)
            .unwrap();
        let far = t
            .iter()
            .find(|p| (p.translation.x - 0.035).abs() < 1e-9)
            .unwrap();
        assert!(near.rotation.angle() < 1e-9);
        assert!((far.rotation.angle() - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
        assert!(s.targets(true).len() < t.len() / 2);
    }

    #[test]
    fn bad_fields_name_file_line_and_field() {
        for (from, to, field, line) in [
            ("mode = \"closed\"", "mode = \"half\"", "control.mode", 6),
            ("load_g = 120.0", "load_g = -3.0", "manipulator.load_g", 4),
            (
                "speed_mm_s = 10.0",
                "speed_mm_s = 0.0",
                "path.speed_mm_s",
                11,
            ),
            ("kind = \"cube\"", "kind = \"circle\"", "path.kind", 8),
            (
                "mode = \"closed\"",
                "mode = \"closed\"\nfeed_forward = 2.0",
                "control.feed_forward",
                7,
            ),
        ] {
            let text = GOOD.replacen(from, to, 1);
            let e = parse_scenario(&text, Path::new("bad.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("bad.toml:") && e.contains(field), "{e}");
            assert!(e.contains(&format!(":{line}:")), "{e}");
        }
        let e = parse_scenario(
            &GOOD.replace("[control]", "[control]\ngain = 3"),
            Path::new("x.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("x.toml:"), "{e}");
    }

    #[test]
    fn waypoints_move_at_their_speed_turn_at_the_angular_speed_and_hold() {
        let text = r#"
name = "w"
[manipulator]
load_g = 20.0
[control]
mode = "open"
[path]
kind = "waypoints"
speed_mm_s = 10.0
angular_speed_deg_s = 45.0
[[path.waypoints]]
position_mm = [20.0, 0.0, 100.0]
[[path.waypoints]]
position_mm = [30.0, 0.0, 100.0]
hold_s = 0.5
[[path.waypoints]]
position_mm = [30.0, 0.0, 100.0]
rpy_deg = [90.0, 0.0, 0.0]
speed_mm_s = 2.0
"#;
        let s = parse_scenario(text, Path::new("w.toml")).unwrap();
        assert!(!s.closed_loop);
        let t = s.targets(false);
        let settle = s.settle_frames();
        assert_eq!(settle, 120);
        // 10 mm at 10 mm/s (60 frames), a 0.5 s hold (30), a 90° turn at 45°/s (120).
        assert_eq!(t.len(), settle + 60 + 30 + 120);
        assert!((t[settle + 29].translation.x - 0.025).abs() < 1e-9);
        assert!(t[settle + 60 + 29].rotation.angle() < 1e-12);
        let mid = &t[settle + 90 + 59];
        assert!((mid.rotation.angle() - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
        assert!((t.last().unwrap().rotation.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        // A duration cuts the path, or holds its end.
        let cut = parse_scenario(
            &text.replace("name = \"w\"", "name = \"w\"\nduration_s = 1.0"),
            Path::new("w.toml"),
        )
        .unwrap();
        assert_eq!(cut.targets(false).len(), 60);
        let long = parse_scenario(
            &text.replace("name = \"w\"", "name = \"w\"\nduration_s = 10.0"),
            Path::new("w.toml"),
        )
        .unwrap();
        let lt = long.targets(false);
        assert_eq!(lt.len(), 600);
        assert_eq!(lt[599], *t.last().unwrap());
        // A leg without a speed where the path has none is refused.
        let e = parse_scenario(
            &text.replace("speed_mm_s = 10.0\n", ""),
            Path::new("w.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("path.waypoints[1].speed_mm_s"), "{e}");
    }

    #[test]
    fn the_camera_marker_mounting_and_outputs_come_from_the_file() {
        // No [camera]: the documented default registration.
        let s = parse_scenario(GOOD, Path::new("good.toml")).unwrap();
        assert_eq!(s.tc_t_ll, default_tc_t_ll());
        assert_eq!(s.marker_id, 3);
        assert_eq!(s.output, OutputOptions::default());
        assert_eq!(s.arm, ArmParameters::default());
        let ll = default_tc_t_ll();
        // The lens looks along +x_tc, image-down along +y_tc, 60 mm from the cube's centre.
        assert!((ll.rotation * Vector3::z() - Vector3::x()).norm() < 1e-12);
        assert!((ll.rotation * Vector3::y() - Vector3::y()).norm() < 1e-12);
        assert!((ll.translation - Vector3::new(-0.035, 0.0, 0.1)).norm() < 1e-12);

        let rig = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../controller/rigs/default.toml"
        );
        let text = GOOD.replace(
            "[control]",
            &format!(
                "[camera]\nrig = \"{rig}\"\nposition_mm = [25.0, -60.0, 100.0]\nlook_at_mm = [25.0, 0.0, 100.0]\ndown = [0.0, 0.0, 1.0]\n[control]"
            ),
        ) + "[output]\nimages_every = 0\nplots = false\n\
               [[operation_transition]]\nstart_s = 1.0\nend_s = 2.0\n\
               [[operation_transition]]\nstart_s = 3.0\nend_s = 3.5\n";
        let text = text.replace("load_g = 120.0", "load_g = 120.0\nmarker_id = 7\nmismatch = false\nmounting_rpy_deg = [0.0, 0.0, 0.0]\n[manipulator.geometry]\nsegment1_length_mm = 45.0");
        let s = parse_scenario(&text, Path::new("c.toml")).unwrap();
        assert_eq!(s.marker_id, 7);
        assert_eq!(s.operation_transition_frames(), vec![60..120, 180..210]);
        assert_eq!(s.arm.mismatch, Mismatch::none());
        assert!((s.arm.geometry.segment1_length - 0.045).abs() < 1e-15);
        assert!(s.arm.world_t_tc.rotation.angle() < 1e-12);
        assert_eq!(s.rig, load_rig(Path::new(rig)).unwrap());
        assert_eq!(s.tracker_rig, s.rig);
        assert!((s.tc_t_ll.rotation * Vector3::z() - Vector3::y()).norm() < 1e-12);
        assert_eq!(
            s.output,
            OutputOptions {
                mcap: true,
                images_every: 0,
                plots: false
            }
        );

        for (from, to, field) in [
            ("marker_id = 7", "marker_id = 9999", "manipulator.marker_id"),
            (
                "images_every = 0",
                "images_every = -1",
                "output.images_every",
            ),
            (rig, "no-such-rig.toml", "camera.rig"),
            (
                "look_at_mm = [25.0, 0.0, 100.0]",
                "look_at_mm = [25.0, -60.0, 100.0]",
                "camera.look_at_mm",
            ),
            (
                "segment1_length_mm = 45.0",
                "segment1_length_mm = -1.0",
                "manipulator.geometry.segment1_length_mm",
            ),
        ] {
            let bad = text.replacen(from, to, 1);
            let e = parse_scenario(&bad, Path::new("c.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("c.toml:") && e.contains(field), "{e}");
        }
    }

    #[test]
    fn every_shipped_cube_lies_inside_the_workspace_with_room_to_correct() {
        use ctwin_controller::kinematics::{Configuration, IkOptions, IkStatus, solve_ik};
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
        let mut checked = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let Ok(s) = load_scenario(&path) else {
                continue; // the suite file
            };
            if !matches!(s.path, PathKind::Cube { .. }) {
                continue;
            }
            let g = s.arm.geometry;
            let mut q = Configuration::default_start();
            let (mut theta, mut feed) = (0.0f64, [f64::INFINITY, f64::NEG_INFINITY]);
            for t in s.targets(false).iter().step_by(6) {
                let r = solve_ik(&g, t, &q, &IkOptions::default()).unwrap();
                assert_eq!(r.status, IkStatus::Converged, "{}", path.display());
                let v = r.configuration.as_vector();
                theta = theta.max(v[2].abs()).max(v[4].abs());
                feed = [feed[0].min(v[1]), feed[1].max(v[1])];
                q = r.configuration;
            }
            // Margins for the loop to bend and feed against the load: 20° of bending, 10 mm
            // of feed on both sides.
            assert!(
                theta < g.limits.theta_max - 20f64.to_radians(),
                "{}: θ {theta}",
                path.display()
            );
            assert!(
                feed[0] > g.limits.feed[0] + 0.01 && feed[1] < g.limits.feed[1] - 0.01,
                "{}: feed {feed:?}",
                path.display()
            );
            checked += 1;
        }
        assert!(checked >= 6, "{checked} cube scenarios");
    }
}
