//! Evaluation of the tracker on rendered frames: marker placements (depth, tilt of the marker
//! axis to the optical axis, roll), a renderer with chosen sensor effects, and the errors of
//! the tracker's `ll_T_wm` against the renderer's truth.

use ctwin_assets::catalog::Catalog;
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::kinematics::ManipulatorGeometry;
use ctwin_controller::tracker::grey::GreyImage;
use ctwin_controller::tracker::{MarkerEstimate, TrackStatus, Tracker, TrackerConfig};
use ctwin_render::scene::{Instrument, MARKER_OFFSET, MarkerInstance, Occluder, Tissue};
use ctwin_render::truth::FrameTruth;
use ctwin_render::{RenderSettings, Scene, SensorSettings, StereoRenderer};
use nalgebra::{Rotation3, Unit, Vector3};
use serde::Serialize;

/// Where a marker is put in front of the left lens.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Placement {
    /// Depth of the marker origin along the optical axis (m).
    pub depth: f64,
    /// Angle between the marker axis and the optical axis (rad): π/2 is side-on.
    pub tilt: f64,
    /// Roll of the marker about its axis (rad): 0 puts corner 0 ('A') towards the lens.
    pub roll: f64,
    /// Lateral offset of the marker origin in the image plane (m), x and y of `{ll}`.
    pub lateral: [f64; 2],
    /// Direction, in the image plane, that the marker axis leans towards (rad from x_ll).
    pub azimuth: f64,
}

/// `ll_T_wm` of a placement.
pub fn ll_t_wm(p: &Placement) -> Pose {
    // Axis: leaning from the optical axis (−z_ll, towards the lens, would hide the row) by the
    // tilt, in the plane that contains the azimuth direction.
    let lean = Vector3::new(p.azimuth.cos(), p.azimuth.sin(), 0.0);
    let z = (lean * p.tilt.sin() + Vector3::new(0.0, 0.0, 1.0) * p.tilt.cos()).normalize();
    // x_wm points towards the lens (−z_ll) as far as it is perpendicular to the axis.
    let toward = -Vector3::z();
    let mut x = toward - z * toward.dot(&z);
    if x.norm() < 1e-9 {
        x = Vector3::new(-lean.y, lean.x, 0.0);
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let base = Rotation3::from_basis_unchecked(&[x, y, z]);
    let roll = Rotation3::from_axis_angle(&Unit::new_normalize(z), p.roll);
    Pose::new(
        roll * base,
        Vector3::new(p.lateral[0], p.lateral[1], p.depth),
    )
}

/// A straight instrument carrying a marker at `world_t_wm` (world = `{ll}`), its stem leaving
/// the view along −z_wm.
pub fn instrument_for(world_t_wm: &Pose) -> Instrument {
    let geometry = ManipulatorGeometry::default();
    let world_t_2e = *world_t_wm * Pose::translation_z(-MARKER_OFFSET);
    let centerline: Vec<Pose> = (0..=12)
        .rev()
        .map(|k| world_t_2e * Pose::translation_z(-0.005 * k as f64))
        .collect();
    let world_t_tip = world_t_2e * Pose::translation_z(geometry.tip_offset);
    Instrument::with_marker(&geometry, centerline, world_t_2e, world_t_tip).0
}

/// A scene with the markers `(id, ll_T_wm)` on straight instruments and tissue behind.
pub fn marker_scene(markers: &[(u32, Pose)]) -> Scene {
    Scene {
        instruments: markers.iter().map(|(_, p)| instrument_for(p)).collect(),
        markers: markers
            .iter()
            .map(|(id, p)| MarkerInstance {
                id: *id,
                world_t_wm: *p,
            })
            .collect(),
        tissue: Some(Tissue {
            world_t_plane: Pose::from_rpy(
                std::f64::consts::PI,
                0.0,
                0.0,
                Vector3::new(0.0, 0.0, 0.16),
            ),
            size: 0.5,
        }),
        ..Scene::default()
    }
}

/// A hex key across the marker that hides about `fraction` of its visible corners: laid
/// along the marker axis' image direction would hide all, so it crosses the row at a slant
/// and is shifted sideways until the requested share is covered (the truth says how many).
pub fn occluder_over(ll_t_wm: &Pose, shift: f64) -> Occluder {
    let centre = ll_t_wm.transform_point(&nalgebra::Point3::new(0.0, 0.0, 0.0));
    // Between the marker and the lens, 8 mm in front, crossing vertically in the image.
    let at = Vector3::new(centre.x + shift, centre.y, centre.z - 0.008);
    Occluder::HexKey {
        world_t_key: Pose::from_rpy(std::f64::consts::FRAC_PI_2, 0.0, 0.0, at),
        across_flats: 3e-3,
        length: 0.08,
    }
}

/// Sensor presets of the sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Noise {
    /// No noise.
    Off,
    /// The renderer's default endoscope noise.
    Default,
    /// Three times the default read and shot noise.
    High,
}

/// Render settings for a noise level and blur on/off (distortion is always on: it is the rig's).
pub fn settings(noise: Noise, blur: bool) -> RenderSettings {
    let mut sensor = SensorSettings::default();
    match noise {
        Noise::Off => {
            sensor.read_noise = 0.0;
            sensor.shot_noise = 0.0;
        }
        Noise::Default => {}
        Noise::High => {
            sensor.read_noise *= 3.0;
            sensor.shot_noise *= 9.0;
        }
    }
    if blur {
        sensor.defocus_px = 1.0;
        sensor.motion_blur_px = [1.5, 0.5];
    }
    RenderSettings {
        sensor,
        ..RenderSettings::default()
    }
}

/// The error of one estimate against the truth.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PoseError {
    /// Position error (m).
    pub position: f64,
    /// Orientation error (rad).
    pub orientation: f64,
}

/// Position and orientation error of `estimate` against `truth` (both `ll_T_wm`).
pub fn pose_error(estimate: &Pose, truth: &Pose) -> PoseError {
    PoseError {
        position: (estimate.translation - truth.translation).norm(),
        orientation: ctwin_controller::pose::angle_error(&estimate.rotation, &truth.rotation)
            .norm(),
    }
}

/// Renders frames and tracks them: one renderer per setting, one tracker.
pub struct Bench {
    /// The rig.
    pub rig: StereoRig,
    /// The renderer.
    pub renderer: StereoRenderer,
    /// The catalog.
    pub catalog: Catalog,
}

/// One frame's result.
#[derive(Clone, Debug)]
pub struct FrameResult {
    /// The tracker's output.
    pub estimates: Vec<MarkerEstimate>,
    /// The renderer's truth.
    pub truth: FrameTruth,
}

impl Bench {
    /// A bench with the default rig.
    pub fn new(settings: RenderSettings) -> anyhow::Result<Self> {
        let rig = StereoRig::default_endoscope();
        Ok(Self {
            renderer: StereoRenderer::new(rig.clone(), settings)?,
            rig,
            catalog: Catalog::committed()?,
        })
    }

    /// Render `scene` (world = `{ll}`) and track `ids` in it with a fresh tracker (a first
    /// detection over the whole images).
    pub fn track(&mut self, scene: &Scene, ids: &[u32], seed: u64) -> anyhow::Result<FrameResult> {
        let frame = self
            .renderer
            .render(scene, &Pose::identity(), None, seed, true)?;
        let truth = self.renderer.truth(scene, &Pose::identity());
        let designs = ids
            .iter()
            .map(|&id| self.catalog.marker(id))
            .collect::<Result<Vec<_>, _>>()?;
        let mut tracker = Tracker::new(self.rig.clone(), &designs, TrackerConfig::default())?;
        let estimates = tracker.track(
            &GreyImage::from_rgb(&frame.left),
            &GreyImage::from_rgb(&frame.right),
            &[],
        )?;
        Ok(FrameResult { estimates, truth })
    }
}

/// The truth's `ll_T_wm` of marker `id`.
pub fn truth_pose(truth: &FrameTruth, id: u32) -> Option<Pose> {
    truth
        .left
        .markers
        .iter()
        .find(|m| m.id == id)
        .map(|m| m.lens_t_wm)
}

/// Visible corners of marker `id` in the left lens, by the truth.
pub fn visible_corners(truth: &FrameTruth, id: u32) -> usize {
    truth
        .left
        .markers
        .iter()
        .find(|m| m.id == id)
        .map_or(0, |m| m.corners.iter().filter(|c| c.visible()).count())
}

/// Whether an estimate is tracked.
pub fn is_tracked(e: &MarkerEstimate) -> bool {
    e.status == TrackStatus::Tracked
}
