//! Sensor effects and the objects later scenarios need: motion blur smears along its vector,
//! vignetting darkens the corners, noise has the configured spread, and a grape (sphere) and a
//! curved needle are drawn where their truth projects.

use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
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
