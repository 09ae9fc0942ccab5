//! Geometric truth of the renderer on lavapipe (or any adapter): bright dots at known 3-D
//! points, distortion on, land where the controller's `project` says; stereo disparity gives
//! their depth; frames are deterministic and a region of interest equals the same pixels of a
//! full frame.

use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::{RenderSettings, Roi, Scene, SensorSettings, Sphere, StereoRenderer};
use image::RgbImage;
use nalgebra::{Matrix3, Point2, Point3, Vector3};

fn ideal_settings() -> RenderSettings {
    RenderSettings {
        sensor: SensorSettings::ideal(),
        ..RenderSettings::default()
    }
}

/// Dots at 60 mm whose left-image projections cover the image to 40 px from its edges.
fn dot_scene(rig: &StereoRig) -> (Scene, Vec<Point3<f64>>) {
    let cam = &rig.left;
    let mut centres = Vec::new();
    for j in 0..5 {
        for i in 0..7 {
            let u = 40.0 + (cam.width as f64 - 81.0) * i as f64 / 6.0;
            let v = 40.0 + (cam.height as f64 - 81.0) * j as f64 / 4.0;
            let ray = cam.unproject(&Point2::new(u, v)).unwrap();
            centres.push(Point3::from(ray * 0.06));
        }
    }
    let spheres = centres
        .iter()
        .map(|c| Sphere {
            centre: *c,
            radius: 0.4e-3,
            emissive: true,
        })
        .collect();
    (
        Scene {
            spheres,
            ..Scene::default()
        },
        centres,
    )
}

/// Intensity-weighted centroid (pixel centres at integers) of the blob near `guess`.
fn centroid(img: &RgbImage, guess: Point2<f64>, half: i64) -> Option<Point2<f64>> {
    let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for y in guess.y.round() as i64 - half..=guess.y.round() as i64 + half {
        for x in guess.x.round() as i64 - half..=guess.x.round() as i64 + half {
            if x < 0 || y < 0 || x >= img.width() as i64 || y >= img.height() as i64 {
                return None;
            }
            let p = img.get_pixel(x as u32, y as u32).0;
            let w = ((p[0] as f64 + p[1] as f64 + p[2] as f64) / 765.0 - 0.05).max(0.0);
            sw += w;
            sx += w * x as f64;
            sy += w * y as f64;
        }
    }
    (sw > 0.0).then(|| Point2::new(sx / sw, sy / sw))
}

/// The worst distance (px) between a dot's centroid and its projection, over both lenses, and
/// the number of right-lens dots checked.
fn worst_dot_error(settings: RenderSettings) -> (f64, usize) {
    let rig = StereoRig::default_endoscope();
    let (scene, centres) = dot_scene(&rig);
    let mut renderer = StereoRenderer::new(rig.clone(), settings).unwrap();
    let frame = renderer
        .render(&scene, &Pose::identity(), None, 1, false)
        .unwrap();
    let mut worst: f64 = 0.0;
    let rl_t_ll = rig.ll_t_rl.inverse();
    let mut checked = 0;
    for c in &centres {
        let expected = rig.left.project(c).unwrap();
        let found = centroid(&frame.left, expected, 12).expect("dot in the left image");
        if std::env::var("CTWIN_DEBUG").is_ok() {
            eprintln!(
                "{:8.2} {:8.2}  err {:+.3} {:+.3}",
                expected.x,
                expected.y,
                found.x - expected.x,
                found.y - expected.y
            );
        }
        worst = worst.max((found - expected).norm());
        if let Ok(expected_r) = rig.right.project(&rl_t_ll.transform_point(c))
            && rig.right.contains(&expected_r)
            && let Some(found_r) = centroid(&frame.right, expected_r, 12)
        {
            worst = worst.max((found_r - expected_r).norm());
            checked += 1;
        }
    }
    eprintln!(
        "dot centroids vs project: worst {worst:.4} px over {} left + {checked} right dots",
        centres.len()
    );
    (worst, checked)
}

#[test]
fn dots_land_where_project_says_across_the_whole_image() {
    let (worst, checked) = worst_dot_error(ideal_settings());
    assert!(checked > 20);
    assert!(worst <= 0.1, "worst {worst} px");
}

#[test]
fn dots_land_where_project_says_with_msaa_instead_of_supersampling() {
    let (worst, checked) = worst_dot_error(RenderSettings {
        supersampling: 1,
        msaa_samples: 4,
        ..ideal_settings()
    });
    assert!(checked > 20);
    assert!(worst <= 0.1, "worst {worst} px");
}

#[test]
fn disparity_gives_depth_within_one_percent() {
    let rig = StereoRig::default_endoscope();
    let cal = rig.rectified();
    let r1 = Matrix3::from_row_slice(&cal.left.R);
    let r2 = Matrix3::from_row_slice(&cal.right.R);
    let f = cal.left.P[0];
    let mut renderer = StereoRenderer::new(rig.clone(), ideal_settings()).unwrap();
    let rl_t_ll = rig.ll_t_rl.inverse();
    let mut worst: f64 = 0.0;
    for depth in [0.03, 0.06, 0.12] {
        let centres: Vec<Point3<f64>> = [(-0.3, -0.2), (0.0, 0.0), (0.25, 0.15)]
            .iter()
            .map(|&(x, y)| Point3::new(x * depth, y * depth, depth))
            .collect();
        let radius = 0.004 * depth;
        let scene = Scene {
            spheres: centres
                .iter()
                .map(|c| Sphere {
                    centre: *c,
                    radius,
                    emissive: true,
                })
                .collect(),
            ..Scene::default()
        };
        let frame = renderer
            .render(&scene, &Pose::identity(), None, 1, false)
            .unwrap();
        for c in &centres {
            let half = (radius / depth * 1150.0 * 1.5).ceil() as i64 + 2;
            let l = centroid(&frame.left, rig.left.project(c).unwrap(), half).unwrap();
            let r = centroid(
                &frame.right,
                rig.right.project(&rl_t_ll.transform_point(c)).unwrap(),
                half,
            )
            .unwrap();
            let rect =
                |cam: &ctwin_geometry::camera::CameraModel, rot: &Matrix3<f64>, px: Point2<f64>| {
                    let ray: Vector3<f64> = rot * cam.unproject(&px).unwrap();
                    f * ray.x / ray.z
                };
            let disparity = rect(&rig.left, &r1, l) - rect(&rig.right, &r2, r);
            let z = f * rig.baseline() / disparity;
            let truth = (r1 * c.coords).z;
            worst = worst.max(((z - truth) / truth).abs());
        }
    }
    eprintln!(
        "stereo depth from disparity: worst relative error {:.4} %",
        worst * 100.0
    );
    assert!(worst <= 0.01, "{worst}");
}

#[test]
fn frames_are_deterministic_and_regions_equal_the_full_frame() {
    // Default sensor: noise, blur and vignetting on.
    check_determinism_and_regions(RenderSettings::default());
}

#[test]
fn msaa_frames_are_deterministic_and_regions_equal_the_full_frame() {
    check_determinism_and_regions(RenderSettings {
        supersampling: 1,
        msaa_samples: 4,
        ..RenderSettings::default()
    });
}

/// Same scene and seed → same bytes; a region (with or without the truth's depth pass) is the
/// same pixels as the full frame.
fn check_determinism_and_regions(settings: RenderSettings) {
    let rig = StereoRig::default_endoscope();
    let (scene, _) = dot_scene(&rig);
    let mut renderer = StereoRenderer::new(rig, settings).unwrap();
    let a = renderer
        .render(&scene, &Pose::identity(), None, 42, false)
        .unwrap();
    let b = renderer
        .render(&scene, &Pose::identity(), None, 42, false)
        .unwrap();
    assert!(a == b, "same scene and seed must give the same bytes");
    let other = renderer
        .render(&scene, &Pose::identity(), None, 43, false)
        .unwrap();
    assert!(a.left != other.left, "the seed must change the noise");
    for roi in [
        Roi {
            x: 0,
            y: 0,
            width: 256,
            height: 256,
        },
        Roi {
            x: 1500,
            y: 700,
            width: 300,
            height: 200,
        },
        Roi {
            x: 777,
            y: 333,
            width: 64,
            height: 48,
        },
    ] {
        for keep_depth in [false, true] {
            let part = renderer
                .render(&scene, &Pose::identity(), Some(roi), 42, keep_depth)
                .unwrap();
            for (full, crop) in [(&a.left, &part.left), (&a.right, &part.right)] {
                let expected =
                    image::imageops::crop_imm(full, roi.x, roi.y, roi.width, roi.height).to_image();
                assert!(
                    expected == *crop,
                    "region {roi:?} (depth kept: {keep_depth}) differs from the full frame"
                );
            }
        }
    }
    assert!(
        renderer
            .render(
                &scene,
                &Pose::identity(),
                Some(Roi {
                    x: 1900,
                    y: 0,
                    width: 64,
                    height: 8
                }),
                1,
                false
            )
            .is_err()
    );
}
