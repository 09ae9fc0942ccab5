//! Test images made without the renderer: a marker cylinder ray-cast per pixel through the
//! camera model (8×8 sub-samples, rays linearised about the pixel centre), black 0.1, white 0.9, on a 0.45 grey background. The
//! tracker's tests use it so that they check the tracker against geometry alone.

use ctwin_assets::catalog::MarkerDesign;
use ctwin_assets::element::elements;
use ctwin_assets::geometry::{RADIUS, Z_MAX, Z_MIN};
use ctwin_assets::texture::is_black;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::CameraModel;
use ctwin_geometry::grey::{GreyImage, Rect};
use nalgebra::{Point2, Point3};

/// Draw `markers` (`lens_T_wm`, design) into a full frame of `camera`.
#[cfg(test)]
pub fn draw_markers(camera: &CameraModel, markers: &[(Pose, &MarkerDesign)]) -> GreyImage {
    let full = Rect {
        x0: 0,
        y0: 0,
        x1: camera.width as i32,
        y1: camera.height as i32,
    };
    draw_markers_in(camera, markers, &full, 8)
}

/// As `draw_markers` (the tests' whole frame), only the region `clip` of the frame (a region read-out), with
/// `sub` × `sub` rays per pixel.
pub fn draw_markers_in(
    camera: &CameraModel,
    markers: &[(Pose, &MarkerDesign)],
    clip: &Rect,
    sub: usize,
) -> GreyImage {
    let frame = Rect {
        x0: 0,
        y0: 0,
        x1: camera.width as i32,
        y1: camera.height as i32,
    };
    let clip = clip.intersect(&frame);
    let (w, h) = (clip.width(), clip.height());
    let mut data = vec![0.45f32; w * h];
    let e = elements();
    for (lens_t_wm, design) in markers {
        let wm_t_lens = lens_t_wm.inverse();
        let origin = wm_t_lens.translation;
        // Bounding box of the marker's image.
        let (mut lo, mut hi) = (
            Point2::new(f64::MAX, f64::MAX),
            Point2::new(f64::MIN, f64::MIN),
        );
        for k in 0..16 {
            let a = k as f64 * std::f64::consts::TAU / 16.0;
            for z in [Z_MIN, Z_MAX] {
                let p = Point3::new(1.2 * RADIUS * a.cos(), 1.2 * RADIUS * a.sin(), z);
                if let Ok(px) = camera.project(&lens_t_wm.transform_point(&p)) {
                    lo = lo.inf(&px);
                    hi = hi.sup(&px);
                }
            }
        }
        let x0 = lo.x.floor().max(clip.x0 as f64) as i32;
        let y0 = lo.y.floor().max(clip.y0 as f64) as i32;
        let x1 = hi.x.ceil().min(clip.x1 as f64 - 1.0) as i32;
        let y1 = hi.y.ceil().min(clip.y1 as f64 - 1.0) as i32;
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (mut sum, mut hits) = (0.0, 0);
                let centre = Point2::new(x as f64, y as f64);
                let (Ok(r0), Ok(rx), Ok(ry)) = (
                    camera.unproject(&centre),
                    camera.unproject(&Point2::new(centre.x + 0.5, centre.y)),
                    camera.unproject(&Point2::new(centre.x, centre.y + 0.5)),
                ) else {
                    continue;
                };
                let sub = sub.max(1);
                for sy in 0..sub {
                    for sx in 0..sub {
                        let ox = (sx as f64 + 0.5) / sub as f64 - 0.5;
                        let oy = (sy as f64 + 0.5) / sub as f64 - 0.5;
                        let ray = r0 + (rx - r0) * (2.0 * ox) + (ry - r0) * (2.0 * oy);
                        let d = wm_t_lens.transform_vector(&ray);
                        // |o_xy + t d_xy| = r, nearest positive root.
                        let a = d.x * d.x + d.y * d.y;
                        let b = 2.0 * (origin.x * d.x + origin.y * d.y);
                        let c = origin.x * origin.x + origin.y * origin.y - RADIUS * RADIUS;
                        let disc = b * b - 4.0 * a * c;
                        if a <= 0.0 || disc < 0.0 {
                            sum += 0.45;
                            continue;
                        }
                        let t = (-b - disc.sqrt()) / (2.0 * a);
                        let p = origin + d * t;
                        if t <= 0.0 || !(Z_MIN..Z_MAX).contains(&p.z) {
                            sum += 0.45;
                            continue;
                        }
                        hits += 1;
                        let angle = p.y.atan2(p.x);
                        sum += if is_black(&e, design, angle, p.z) {
                            0.1
                        } else {
                            0.9
                        };
                    }
                }
                if hits > 0 {
                    let i = (y - clip.y0) as usize * w + (x - clip.x0) as usize;
                    data[i] = sum as f32 / (sub * sub) as f32;
                }
            }
        }
    }
    GreyImage::new(camera.width, camera.height, clip, data).expect("a region of the frame")
}
