//! Sensor effects and the objects later scenarios need: motion blur smears along its vector,
//! vignetting darkens the corners, noise has the configured spread, and a grape (sphere) and a
//! curved needle are drawn where their truth projects; settings changed in place draw as a
//! renderer made for them.

use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::{Needle, RenderSettings, Scene, SensorSettings, Sphere, StereoRenderer, Tissue};
use image::RgbImage;
use nalgebra::{Point2, Point3, Vector3};

fn luminance(img: &RgbImage, x: u32, y: u32) -> f64 {
    let p = img.get_pixel(x, y).0;
    (p[0] as f64 + p[1] as f64 + p[2] as f64) / 765.0
}

/// Second moments (xx, yy) of the bright blob around `c`.
fn spread(img: &RgbImage, c: Point2<f64>, half: i64) -> (f64, f64) {
    let (mut w, mut sx, mut sy, mut sxx, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for y in c.y as i64 - half..=c.y as i64 + half {
        for x in c.x as i64 - half..=c.x as i64 + half {
            let l = (luminance(img, x as u32, y as u32) - 0.05).max(0.0);
            w += l;
            sx += l * x as f64;
            sy += l * y as f64;
            sxx += l * (x * x) as f64;
            syy += l * (y * y) as f64;
        }
    }
    let (mx, my) = (sx / w, sy / w);
    (sxx / w - mx * mx, syy / w - my * my)
}

#[test]
fn motion_blur_smears_along_its_vector() {
    let rig = StereoRig::default_endoscope();
    let dot = Point3::new(0.0, 0.0, 0.06);
    let scene = Scene {
        spheres: vec![Sphere {
            centre: dot,
            radius: 0.3e-3,
            emissive: true,
        }],
        ..Scene::default()
    };
    let px = rig.left.project(&dot).unwrap();
    let sharp = SensorSettings::ideal();
    let blurred = SensorSettings {
        motion_blur_px: [12.0, 0.0],
        ..SensorSettings::ideal()
    };
    let mut spreads = Vec::new();
    for sensor in [sharp, blurred] {
        let mut r = StereoRenderer::new(
            rig.clone(),
            RenderSettings {
                sensor,
                ..RenderSettings::default()
            },
        )
        .unwrap();
        let f = r.render(&scene, &Pose::identity(), None, 1, false).unwrap();
        spreads.push(spread(&f.left, px, 20));
    }
    let ((sx0, sy0), (sx1, sy1)) = (spreads[0], spreads[1]);
    eprintln!("blob variance x/y: sharp {sx0:.1}/{sy0:.1} px², blurred {sx1:.1}/{sy1:.1} px²");
    assert!(sx1 > sx0 + 5.0, "no horizontal smear");
    assert!((sy1 - sy0).abs() < 0.5 * sy0, "vertical spread should stay");
}

#[test]
fn vignetting_and_noise_follow_their_settings() {
    let rig = StereoRig::default_endoscope();
    // A flat grey wall 80 mm away, facing the lens.
    let scene = Scene {
        tissue: Some(Tissue {
            world_t_plane: Pose::from_rpy(
                std::f64::consts::PI,
                0.0,
                0.0,
                Vector3::new(0.0, 0.0, 0.08),
            ),
            size: 1.0,
        }),
        ..Scene::default()
    };
    let render = |sensor: SensorSettings| {
        let mut r = StereoRenderer::new(
            rig.clone(),
            RenderSettings {
                sensor,
                ..RenderSettings::default()
            },
        )
        .unwrap();
        r.render(&scene, &Pose::identity(), None, 3, false)
            .unwrap()
            .left
    };
    let plain = render(SensorSettings::ideal());
    let vignetted = render(SensorSettings {
        vignetting: 0.35,
        ..SensorSettings::ideal()
    });
    let ratio = |img: &RgbImage, x, y| luminance(img, x, y) / luminance(&plain, x, y);
    let centre = ratio(&vignetted, 963, 542);
    let corner = ratio(&vignetted, 20, 20);
    // Gain 1/(1 + k r²)², r ≈ 1 at the corner: 0.55.
    assert!(
        (centre - 1.0).abs() < 0.02 && (corner - 1.0 / 1.35f64.powi(2)).abs() < 0.06,
        "{centre} {corner}"
    );
    let read = 0.02;
    let noisy = render(SensorSettings {
        read_noise: read as f32,
        ..SensorSettings::ideal()
    });
    let (mut sum, mut sum2, mut n) = (0.0, 0.0, 0.0);
    for y in (400..700).step_by(3) {
        for x in (800..1100).step_by(3) {
            let d = noisy.get_pixel(x, y).0[1] as f64 / 255.0
                - plain.get_pixel(x, y).0[1] as f64 / 255.0;
            sum += d;
            sum2 += d * d;
            n += 1.0;
        }
    }
    let sigma = (sum2 / n - (sum / n).powi(2)).sqrt();
    eprintln!("measured read noise σ = {sigma:.4} (set {read})");
    assert!((sigma - read).abs() < 0.1 * read + 0.003, "{sigma}");
}

#[test]
fn grape_and_needle_are_drawn_where_they_project() {
    let rig = StereoRig::default_endoscope();
    let grape = Point3::new(-0.012, 0.0, 0.07);
    // A half-circle needle of 6 mm radius around (10 mm, 0, 65 mm), in the image plane.
    let frames: Vec<Pose> = (0..=24)
        .map(|k| {
            let a = std::f64::consts::PI * k as f64 / 24.0;
            let p = Vector3::new(0.010 + 0.006 * a.cos(), 0.006 * a.sin(), 0.065);
            let tangent = Vector3::new(-a.sin(), a.cos(), 0.0);
            let r = nalgebra::Rotation3::rotation_between(&Vector3::z(), &tangent)
                .unwrap_or_else(nalgebra::Rotation3::identity);
            Pose::new(r, p)
        })
        .collect();
    let scene = Scene {
        spheres: vec![Sphere {
            centre: grape,
            radius: 0.005,
            emissive: false,
        }],
        needles: vec![Needle {
            frames: frames.clone(),
            radius: 0.25e-3,
        }],
        ..Scene::default()
    };
    let mut r = StereoRenderer::new(
        rig.clone(),
        RenderSettings {
            sensor: SensorSettings::ideal(),
            ..RenderSettings::default()
        },
    )
    .unwrap();
    let f = r.render(&scene, &Pose::identity(), None, 1, false).unwrap();
    let background = luminance(&f.left, 5, 5);
    let g = rig.left.project(&grape).unwrap();
    assert!(
        luminance(&f.left, g.x as u32, g.y as u32) > background + 0.1,
        "grape missing"
    );
    let p = f.left.get_pixel(g.x as u32, g.y as u32).0;
    assert!(p[1] > p[2], "a grape is green: {p:?}");
    let mid = rig
        .left
        .project(&Point3::from(frames[12].translation))
        .unwrap();
    assert!(
        luminance(&f.left, mid.x.round() as u32, mid.y.round() as u32) > background + 0.1,
        "needle missing"
    );
}

/// The 95th-percentile luminance of the left image in a box around the marker origin.
fn label_white(renderer: &mut StereoRenderer, depth: f64) -> f64 {
    use ctwin_render::scene::MarkerInstance;
    // Axis along x of the lens, corner 0 facing the lens.
    let r = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0,
    ));
    let scene = Scene {
        markers: vec![MarkerInstance {
            id: 3,
            world_t_wm: Pose::new(r, Vector3::new(0.0, 0.0, depth)),
        }],
        ..Scene::default()
    };
    let frame = renderer
        .render(&scene, &Pose::identity(), None, 1, false)
        .unwrap();
    let c = renderer
        .rig()
        .left
        .project(&Point3::new(0.0, 0.0, depth))
        .unwrap();
    let half = (0.002 * 1150.0 / depth) as i64;
    let mut values = Vec::new();
    for y in c.y as i64 - half..=c.y as i64 + half {
        for x in c.x as i64 - half..=c.x as i64 + half {
            values.push(luminance(&frame.left, x as u32, y as u32));
        }
    }
    values.sort_by(f64::total_cmp);
    values[values.len() * 95 / 100]
}

#[test]
fn automatic_exposure_keeps_the_label_from_burning_out_up_close() {
    let rig = StereoRig::default_endoscope();
    let mut settings = RenderSettings {
        sensor: SensorSettings::ideal(),
        ..RenderSettings::default()
    };
    let mut auto = StereoRenderer::new(rig.clone(), settings).unwrap();
    let near = label_white(&mut auto, 0.03);
    let mid = label_white(&mut auto, 0.06);
    let far = label_white(&mut auto, 0.12);
    settings.light.auto_exposure = false;
    let mut fixed = StereoRenderer::new(rig, settings).unwrap();
    let near_fixed = label_white(&mut fixed, 0.03);
    let far_fixed = label_white(&mut fixed, 0.12);
    eprintln!(
        "label white (95th pct.) auto 30/60/120 mm: {near:.3} {mid:.3} {far:.3}; fixed 30/120 mm: {near_fixed:.3} {far_fixed:.3}"
    );
    assert!(
        near_fixed >= 0.99,
        "fixed exposure burns out at 30 mm: {near_fixed}"
    );
    assert!(near < 0.95 && far < 0.95, "{near} {far}");
    assert!(
        (near - mid).abs() < 0.08 && (far - mid).abs() < 0.08,
        "{near} {mid} {far}"
    );
    assert!(
        far_fixed < mid - 0.2,
        "fixed exposure is dim at 120 mm: {far_fixed}"
    );
}

/// A settings change in place draws what a renderer made for the new settings draws, to the
/// byte, on both paths (whole frames and the closed loop's grey regions): the sensor and the
/// light alone (uniforms), and a blur of another reach (the lens targets made again).
#[test]
fn settings_changed_in_place_draw_as_a_renderer_made_for_them() {
    use ctwin_render::{LightSettings, Roi};
    let rig = StereoRig::default_endoscope();
    let scene = ctwin_render::scene::example_scene(3, false);
    let pose = Pose::identity();
    let roi = Roi {
        x: 860,
        y: 460,
        width: 200,
        height: 200,
    };
    let first = RenderSettings {
        supersampling: 1,
        sensor: SensorSettings::ideal(),
        ..RenderSettings::default()
    };
    let draw = |r: &mut StereoRenderer, seed: u64| {
        let whole = r.render(&scene, &pose, Some(roi), seed, false).unwrap();
        let regions = r.render_regions(&scene, &pose, [roi; 2], seed).unwrap();
        (whole.left, whole.right, regions)
    };
    let noisy = RenderSettings {
        sensor: SensorSettings {
            read_noise: 0.02,
            vignetting: 0.3,
            ..SensorSettings::ideal()
        },
        light: LightSettings {
            exposure: 1.4,
            ..LightSettings::default()
        },
        ..first
    };
    let blurred = RenderSettings {
        sensor: SensorSettings {
            defocus_px: 2.0,
            motion_blur_px: [3.0, -1.0],
            ..noisy.sensor
        },
        ..noisy
    };
    assert_ne!(
        noisy.sensor.blur_reach_px(),
        blurred.sensor.blur_reach_px(),
        "the second change must reach further"
    );
    let mut changed = StereoRenderer::new(rig.clone(), first).unwrap();
    let before = draw(&mut changed, 1);
    for (k, settings) in [noisy, blurred, first].into_iter().enumerate() {
        changed.set_settings(settings).unwrap();
        assert_eq!(*changed.settings(), settings);
        let seed = 2 + k as u64;
        let in_place = draw(&mut changed, seed);
        let made = draw(
            &mut StereoRenderer::with_gpu(changed.gpu().clone(), rig.clone(), settings).unwrap(),
            seed,
        );
        assert!(in_place.0 == made.0, "left whole view, change {k}");
        assert!(in_place.1 == made.1, "right whole view, change {k}");
        assert!(in_place.2 == made.2, "grey regions, change {k}");
    }
    // Back at the first settings, the first frame again (and the changes did change it).
    assert!(draw(&mut changed, 1) == before);
    changed.set_settings(noisy).unwrap();
    assert!(draw(&mut changed, 1) != before);
    // Another supersampling is refused and leaves the renderer as it was.
    let refused = changed.set_settings(RenderSettings {
        supersampling: 2,
        ..first
    });
    assert!(refused.is_err(), "{refused:?}");
    assert_eq!(*changed.settings(), noisy);
}
