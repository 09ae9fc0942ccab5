//! Scenes of the evaluations: markers placed before the left lens, instruments, occluders,
//! and the sensor presets they are rendered with.

use ctwin_controller::kinematics::ManipulatorGeometry;
use ctwin_geometry::Pose;
use ctwin_render::scene::{Instrument, MARKER_OFFSET, MarkerInstance, Occluder, Tissue};
use ctwin_render::{RenderSettings, Scene, SensorSettings};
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
        ..markers_only_scene(markers)
    }
}

/// The markers alone (no instruments) before the tissue: many markers close together, whose
/// stems would hide each other.
pub fn markers_only_scene(markers: &[(u32, Pose)]) -> Scene {
    Scene {
        markers: markers
            .iter()
            .map(|(id, p)| MarkerInstance {
                id: *id,
                world_t_wm: *p,
            })
            .collect(),
        tissue: Some(Tissue::facing_lens(0.16, 0.5)),
        ..Scene::default()
    }
}

/// A hex key between the lens and the marker, laid along the marker axis' image direction so
/// that it crosses the corner row and hides about `fraction` of the corners that `visible`
/// (their `{ll}` positions) holds, from one end of the row. `None` when nothing is to be hidden.
pub fn occluder_over(
    ll_t_wm: &Pose,
    visible: &[nalgebra::Point3<f64>],
    fraction: f64,
) -> Option<Occluder> {
    let hide = (fraction * visible.len() as f64).round() as usize;
    if hide == 0 || visible.is_empty() {
        return None;
    }
    let centre = ll_t_wm.translation;
    let axis = ll_t_wm.rotation * Vector3::z();
    // The axis' direction in the image plane, and the row's (perpendicular to it).
    let mut along = Vector3::new(axis.x, axis.y, 0.0);
    if along.norm() < 1e-6 {
        along = Vector3::x();
    }
    let along = along.normalize();
    let across = Vector3::z().cross(&along);
    let mut s: Vec<f64> = visible
        .iter()
        .map(|p| (p.coords - centre).dot(&across))
        .collect();
    s.sort_by(f64::total_cmp);
    let group = &s[..hide.min(s.len())];
    let spacing = if s.len() > 1 {
        (s[s.len() - 1] - s[0]) / (s.len() - 1) as f64
    } else {
        1e-3
    };
    // Cover the group from half a spacing before its first to half a spacing after its last.
    let (lo, hi) = (
        group[0] - 0.5 * spacing,
        group[group.len() - 1] + 0.5 * spacing,
    );
    let depth_ratio = (centre.z - 0.008) / centre.z;
    let at = centre + across * (0.5 * (lo + hi)) * depth_ratio - Vector3::new(0.0, 0.0, 0.008);
    let width = (hi - lo) * depth_ratio;
    let z = along;
    let x = across;
    let y = z.cross(&x);
    Some(Occluder::HexKey {
        world_t_key: Pose::new(Rotation3::from_basis_unchecked(&[x, y, z]), at),
        across_flats: width.max(0.5e-3),
        length: 0.08,
    })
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
