//! The rendered wrist marker against its ground truth: a marker 60 mm in front of the left
//! lens with corner 0 facing it; every X-corner near the view axis is located by a saddle fit
//! (a quadratic surface over the 5×5 px inside the four cells that meet there, saddle where its
//! gradient vanishes) and compared with
//! the projected truth. Also the truth's visibility flags.

use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::{
    MarkerInstance, Occluder, RenderSettings, Scene, SensorSettings, StereoRenderer,
};
use image::RgbImage;
use nalgebra::{Matrix3, Matrix6, Rotation3, Vector3, Vector6};

fn marker_facing_the_lens() -> Pose {
    // x_wm towards the lens, z_wm up the image, corner 0 at 60 mm.
    let r = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, -1.0, -1.0, 0.0, 0.0);
    Pose::new(
        Rotation3::from_matrix_unchecked(r),
        Vector3::new(0.0, 0.0, 0.064),
    )
}

fn saddle(img: &RgbImage, guess: [f64; 2]) -> [f64; 2] {
    let (cx, cy) = (guess[0].round() as i64, guess[1].round() as i64);
    let mut ata = Matrix6::<f64>::zeros();
    let mut atb = Vector6::<f64>::zeros();
    for dy in -2..=2i64 {
        for dx in -2..=2i64 {
            let p = img.get_pixel((cx + dx) as u32, (cy + dy) as u32).0;
            let g = (p[0] as f64 + p[1] as f64 + p[2] as f64) / 765.0;
            let (x, y) = (dx as f64, dy as f64);
            let row = Vector6::new(1.0, x, y, x * x, x * y, y * y);
            ata += row * row.transpose();
            atb += row * g;
        }
    }
    let c = ata.try_inverse().unwrap() * atb;
    // ∇ = 0: [2d e; e 2f] [x y]ᵀ = −[b c]ᵀ.
    let h = nalgebra::Matrix2::new(2.0 * c[3], c[4], c[4], 2.0 * c[5]);
    let s = h.try_inverse().unwrap() * nalgebra::Vector2::new(-c[1], -c[2]);
    [cx as f64 + s.x, cy as f64 + s.y]
}

#[test]
fn rendered_corners_sit_within_a_third_of_a_pixel_of_the_truth() {
    let rig = StereoRig::default_endoscope();
    let scene = Scene {
        markers: vec![MarkerInstance {
            id: 5,
            world_t_wm: marker_facing_the_lens(),
        }],
        ..Scene::default()
    };
    let settings = RenderSettings {
        sensor: SensorSettings::ideal(),
        ..RenderSettings::default()
    };
    let mut renderer = StereoRenderer::new(rig, settings).unwrap();
    let frame = renderer
        .render(&scene, &Pose::identity(), None, 1, true)
        .unwrap();
    let truth = renderer.truth(&scene, &Pose::identity());
    let marker = &truth.left.markers[0];
    assert!((marker.lens_t_wm.translation - Vector3::new(0.0, 0.0, 0.064)).norm() < 1e-12);
    let mut worst: f64 = 0.0;
    let mut n = 0;
    // Corners within ±30° of the view axis: 0, 1, 2, 22, 23.
    for i in [22usize, 23, 0, 1, 2] {
        let c = &marker.corners[i];
        assert!(c.visible(), "corner {i} should be visible: {c:?}");
        let px = c.pixel.unwrap();
        let found = saddle(&frame.left, px);
        let err = ((found[0] - px[0]).powi(2) + (found[1] - px[1]).powi(2)).sqrt();
        eprintln!(
            "corner {i}: truth ({:.2}, {:.2}) found ({:.2}, {:.2}) error {err:.3} px",
            px[0], px[1], found[0], found[1]
        );
        worst = worst.max(err);
        n += 1;
    }
    assert_eq!(n, 5);
    assert!(worst <= 0.3, "worst {worst} px");
    // Corners on the far side face away; corner 12 is straight behind.
    assert!(!marker.corners[12].facing && !marker.corners[12].visible());
}

#[test]
fn an_occluder_hides_the_corners_behind_it() {
    let rig = StereoRig::default_endoscope();
    let world_t_wm = marker_facing_the_lens();
    // A hex key 20 mm in front of the marker, crossing corner 0's line of sight vertically.
    let key = Occluder::HexKey {
        world_t_key: Pose::from_rpy(
            std::f64::consts::FRAC_PI_2,
            0.0,
            0.0,
            Vector3::new(0.0, 0.0, 0.04),
        ),
        across_flats: 2e-3,
        length: 0.06,
    };
    let scene = Scene {
        markers: vec![MarkerInstance { id: 5, world_t_wm }],
        occluders: vec![key],
        ..Scene::default()
    };
    let settings = RenderSettings {
        sensor: SensorSettings::ideal(),
        ..RenderSettings::default()
    };
    let mut renderer = StereoRenderer::new(rig, settings).unwrap();
    renderer
        .render(&scene, &Pose::identity(), None, 1, true)
        .unwrap();
    let truth = renderer.truth(&scene, &Pose::identity());
    let c = &truth.left.markers[0].corners;
    assert!(
        c[0].in_view && c[0].facing && !c[0].unoccluded,
        "corner 0 is behind the key: {:?}",
        c[0]
    );
    assert!(c[3].visible(), "corner 3 is beside the key: {:?}", c[3]);
}
