//! What each lens reads out round a marker, and which of its corners it can see (in the frame,
//! facing the lens, not behind the hex key).

use ctwin_assets::geometry::corner_positions;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::{CameraModel, StereoRig};
use ctwin_render::scene::Occluder;
use ctwin_render::{Roi, Scene};
use nalgebra::Vector3;

/// Margin (px) round a marker's projection in its read-out region, at least.
pub const REGION_MARGIN_PX: f64 = 48.0;

/// The read-out region of a lens that sees a marker at `lens_t_wm`: the box of its textured
/// band's projection (24 angles × the band's bottom, row, distinctive row and top), grown by a
/// quarter of its size and at least [`REGION_MARGIN_PX`], within the frame. The twin's closed
/// loop reads regions out the same way; the tracker's whole-image search then covers the
/// region, which holds the marker, its stem, tissue and the key. A marker that does not
/// project gets a small region at the image centre (it is not in view).
pub fn marker_region(camera: &CameraModel, lens_t_wm: &Pose) -> Roi {
    use ctwin_assets::geometry::{CORNERS, DISTINCTIVE_Z, RADIUS, Z_MAX, Z_MIN};
    let (w, h) = (camera.width as f64, camera.height as f64);
    let mut lo = nalgebra::Vector2::new(f64::INFINITY, f64::INFINITY);
    let mut hi = -lo;
    for k in 0..CORNERS {
        let a = std::f64::consts::TAU * k as f64 / CORNERS as f64;
        for z in [Z_MIN, 0.0, DISTINCTIVE_Z, Z_MAX] {
            let p = nalgebra::Point3::new(RADIUS * a.cos(), RADIUS * a.sin(), z);
            if let Ok(px) = camera.project(&lens_t_wm.transform_point(&p)) {
                lo = lo.inf(&px.coords);
                hi = hi.sup(&px.coords);
            }
        }
    }
    let margin = (0.25 * (hi - lo).max()).max(REGION_MARGIN_PX);
    let (x0, y0) = ((lo.x - margin).max(0.0), (lo.y - margin).max(0.0));
    let (x1, y1) = ((hi.x + margin).min(w), (hi.y + margin).min(h));
    if !(x1 - x0 >= 16.0 && y1 - y0 >= 16.0) {
        return Roi {
            x: camera.width / 2 - 32,
            y: camera.height / 2 - 32,
            width: 64,
            height: 64,
        };
    }
    let (x0, y0) = (x0.floor() as u32, y0.floor() as u32);
    Roi {
        x: x0,
        y: y0,
        width: (x1.ceil() as u32).min(camera.width) - x0,
        height: (y1.ceil() as u32).min(camera.height) - y0,
    }
}

/// Corners of the marker at `ll_t_wm` that lens `lens` sees: inside the frame, on the face
/// towards the lens, and not behind a hex key of `scene` (the region read-out gives the
/// renderer no depth buffer for its truth, so this is the geometry's own); and of those, the
/// ones no instrument of `scene` hides either (its stem and spacer disks, the wrist, the
/// blades: [`Instrument::solids`](ctwin_render::Instrument::solids), what the mesh draws).
/// A coaxial stem no wider than the marker cannot hide a facing corner (a line of sight that
/// leaves a cylinder outwards stays outside it); its disks, 6 % wider, and a bent instrument
/// can.
pub fn visible_corner_counts(
    rig: &StereoRig,
    lens: usize,
    ll_t_wm: &Pose,
    scene: &Scene,
) -> VisibleCorners {
    let (camera, ll_t_lens) = if lens == 0 {
        (&rig.left, Pose::identity())
    } else {
        (&rig.right, rig.ll_t_rl)
    };
    let eye = nalgebra::Point3::from(ll_t_lens.translation);
    let lens_t_ll = ll_t_lens.inverse();
    let solids: Vec<ctwin_render::scene::Solid> =
        scene.instruments.iter().flat_map(|i| i.solids()).collect();
    let mut out = VisibleCorners::default();
    for c in corner_positions() {
        let p = ll_t_wm.transform_point(&c);
        let normal = ll_t_wm.rotation * Vector3::new(c.x, c.y, 0.0);
        if normal.dot(&(p - eye)) >= 0.0 {
            continue;
        }
        let in_frame = camera
            .project(&lens_t_ll.transform_point(&p))
            .is_ok_and(|px| {
                px.x >= 0.0
                    && px.y >= 0.0
                    && px.x < camera.width as f64
                    && px.y < camera.height as f64
            });
        let keyed = scene.occluders.iter().any(|o| match o {
            Occluder::HexKey {
                world_t_key,
                across_flats,
                length,
            } => segment_meets_hex_prism(world_t_key, *across_flats, *length, &eye, &p),
            _ => false,
        });
        if !in_frame || keyed {
            continue;
        }
        out.geometry += 1;
        if !solids.iter().any(|s| s.blocks(&p, &eye)) {
            out.unhidden += 1;
        }
    }
    out
}

/// How many corners a lens sees of a marker: by the geometry (in the frame, facing, not behind
/// a key), and of those, not hidden by an instrument.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VisibleCorners {
    /// In the frame, facing the lens, not behind a key.
    pub geometry: usize,
    /// Of those, not behind an instrument either.
    pub unhidden: usize,
}

/// Whether the segment `from`–`to` (world) passes through the hexagonal prism the renderer
/// draws for a hex key: flats at 0°, 60° and 120° about the key's z, `across_flats` apart,
/// `length` long, centred on `world_t_key`. Slabs, the segment's ends left out.
fn segment_meets_hex_prism(
    world_t_key: &Pose,
    across_flats: f64,
    length: f64,
    from: &nalgebra::Point3<f64>,
    to: &nalgebra::Point3<f64>,
) -> bool {
    let key_t_world = world_t_key.inverse();
    let (a, b) = (
        key_t_world.transform_point(from),
        key_t_world.transform_point(to),
    );
    let d = b - a;
    let (mut t0, mut t1) = (1e-9, 1.0 - 1e-9);
    let slabs = (0..3)
        .map(|k| {
            let phi = std::f64::consts::FRAC_PI_3 * k as f64;
            (Vector3::new(phi.cos(), phi.sin(), 0.0), 0.5 * across_flats)
        })
        .chain(std::iter::once((Vector3::z(), 0.5 * length)));
    for (n, half) in slabs {
        let (p, v) = (n.dot(&a.coords), n.dot(&d));
        if v.abs() < 1e-15 {
            if p.abs() > half {
                return false;
            }
            continue;
        }
        let (mut lo, mut hi) = ((-half - p) / v, (half - p) / v);
        if lo > hi {
            std::mem::swap(&mut lo, &mut hi);
        }
        t0 = f64::max(t0, lo);
        t1 = f64::min(t1, hi);
        if t0 > t1 {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_instrument_in_front_hides_corners_and_the_markers_own_coaxial_stem_does_not() {
        use crate::scene::{Placement, instrument_for, ll_t_wm};
        let rig = StereoRig::default_endoscope();
        for tilt_deg in [35.0, 60.0, 85.0] {
            let pose = ll_t_wm(&Placement {
                depth: 0.07,
                tilt: f64::to_radians(tilt_deg),
                roll: 0.4,
                lateral: [0.0, 0.0],
                azimuth: 1.0,
            });
            let own = Scene {
                instruments: vec![instrument_for(&pose)],
                ..Scene::default()
            };
            let seen = visible_corner_counts(&rig, 0, &pose, &own);
            assert!(seen.geometry >= 5, "{tilt_deg}°: {seen:?}");
            assert_eq!(seen.unhidden, seen.geometry, "{tilt_deg}°: {seen:?}");
            // A second instrument's shaft 20 mm in front, across the marker: it hides some.
            let across = Pose::new(
                nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), 1.2),
                pose.translation - Vector3::new(0.0, 0.0, 0.02),
            );
            let mut crossed = own.clone();
            crossed.instruments.push(instrument_for(&across));
            let hidden = visible_corner_counts(&rig, 0, &pose, &crossed);
            assert_eq!(hidden.geometry, seen.geometry);
            assert!(hidden.unhidden < seen.unhidden, "{tilt_deg}°: {hidden:?}");
        }
    }

    #[test]
    fn a_segment_through_a_hex_key_is_blocked_and_one_beside_it_is_not() {
        let key = Pose::from_translation(Vector3::new(0.0, 0.0, 0.05));
        let (af, len) = (0.008, 0.08);
        let p = |x: f64, y: f64, z: f64| nalgebra::Point3::new(x, y, z);
        // Along the optical axis through the key's middle (its axis is z: the segment runs
        // along it, inside).
        assert!(segment_meets_hex_prism(
            &key,
            af,
            len,
            &p(0.0, 0.0, 0.0),
            &p(0.0, 0.0, 0.2)
        ));
        // Across it by the flat facing x (apothem 4 mm): at 3.9 mm through it, at 4.2 mm past.
        assert!(segment_meets_hex_prism(
            &key,
            af,
            len,
            &p(0.0039, -0.01, 0.05),
            &p(0.0039, 0.01, 0.05)
        ));
        assert!(!segment_meets_hex_prism(
            &key,
            af,
            len,
            &p(0.0042, -0.01, 0.05),
            &p(0.0042, 0.01, 0.05)
        ));
        // Towards a vertex at 30° (circumradius 4.62 mm): 4.4 mm out along it is inside.
        let v = Vector3::new(30f64.to_radians().cos(), 30f64.to_radians().sin(), 0.0);
        let inside = p(0.0, 0.0, 0.05) + v * 0.0044;
        let outside = p(0.0, 0.0, 0.05) + v * 0.0048;
        let up = Vector3::new(0.0, 0.0, 0.001);
        assert!(segment_meets_hex_prism(
            &key,
            af,
            len,
            &(inside - up),
            &(inside + up)
        ));
        assert!(!segment_meets_hex_prism(
            &key,
            af,
            len,
            &(outside - up),
            &(outside + up)
        ));
        // Beyond its end (z 0.09 m and more): clear.
        assert!(!segment_meets_hex_prism(
            &key,
            af,
            len,
            &p(-0.01, 0.0, 0.095),
            &p(0.01, 0.0, 0.095)
        ));
        // A segment that ends before the key: clear.
        assert!(!segment_meets_hex_prism(
            &key,
            af,
            len,
            &p(0.0, 0.0, -0.2),
            &p(0.0, 0.0, -0.1)
        ));
    }
}
