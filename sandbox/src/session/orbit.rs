//! The free camera of the 3-D view and where it starts.

use ctwin_scenarios::spec::LoopSpec;
use nalgebra::Vector3;

/// The free camera of the 3-D view: on a sphere about the workspace, looking at its centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    /// Azimuth about the world's vertical (rad).
    pub yaw: f64,
    /// Elevation (rad).
    pub pitch: f64,
    /// Distance from the centre (m).
    pub distance: f64,
}

impl Default for Orbit {
    /// From the side and a little above, 180 mm away.
    fn default() -> Self {
        Self {
            yaw: -2.2,
            pitch: 0.45,
            distance: 0.18,
        }
    }
}

/// The free camera's centre (the middle of the trocars, the arms' first targets and the
/// lens) and its first orbit: from beside the endoscope, turned 35° and raised 20°, a little
/// further out than the lens, so that the tissue is behind what it shows.
pub(super) fn default_orbit(spec: &LoopSpec) -> (Vector3<f64>, Orbit) {
    let lens = spec.world_t_ll.translation;
    let mut points = vec![lens];
    for a in &spec.arms {
        points.push(a.params.world_t_tc.translation);
        if let Some(t) = a.targets.first() {
            points.push((a.params.world_t_tc * *t).translation);
        }
    }
    let centre = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let back = lens - centre;
    let distance = (1.8 * back.norm()).clamp(0.12, 0.5);
    let yaw = back.y.atan2(back.x) + 35f64.to_radians();
    let pitch = (back.z / back.norm().max(1e-9)).asin() + 20f64.to_radians();
    (
        centre,
        Orbit {
            yaw,
            pitch: pitch.clamp(-1.4, 1.4),
            distance,
        },
    )
}
