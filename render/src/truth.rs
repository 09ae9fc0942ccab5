//! Ground truth of a frame: where every marker corner and pattern centre truly is, per lens.

use crate::StereoRenderer;
use crate::scene::Scene;
use ctwin_assets::geometry;
use ctwin_geometry::Pose;
use nalgebra::{Point2, Point3};
use serde::Serialize;

/// Depth tolerance when testing occlusion against the depth buffer (m).
pub const OCCLUSION_TOLERANCE: f64 = 0.3e-3;

/// One point of a marker in one lens.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PointTruth {
    /// Corner or pattern index.
    pub index: usize,
    /// Pixel through the lens model (px, pixel centres at integers), when it projects.
    pub pixel: Option<[f64; 2]>,
    /// Inside the image.
    pub in_view: bool,
    /// Its surface faces the lens.
    pub facing: bool,
    /// Nothing nearer in the depth buffer.
    pub unoccluded: bool,
}

impl PointTruth {
    /// In view, facing and not occluded.
    pub fn visible(&self) -> bool {
        self.in_view && self.facing && self.unoccluded
    }
}

/// One marker in one lens.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MarkerTruth {
    /// Marker id.
    pub id: u32,
    /// `lens_T_wm`.
    pub lens_t_wm: Pose,
    /// The 24 corners.
    pub corners: Vec<PointTruth>,
    /// The six distinctive pattern centres.
    pub pattern_centres: Vec<PointTruth>,
}

/// Ground truth of one lens.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LensTruth {
    /// Markers.
    pub markers: Vec<MarkerTruth>,
    /// `lens_T_tip` of every instrument.
    pub tips: Vec<Pose>,
}

/// Ground truth of a stereo frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameTruth {
    /// Left lens (`ll_T_wm`, …).
    pub left: LensTruth,
    /// Right lens (`rl_T_wm`, …).
    pub right: LensTruth,
}

impl StereoRenderer {
    /// Ground truth of the last frame rendered with `keep_depth` (visibility uses its depth).
    pub fn truth(&self, scene: &Scene, world_t_ll: &Pose) -> FrameTruth {
        let poses = [*world_t_ll, *world_t_ll * self.rig().ll_t_rl];
        let lens = |k: usize| {
            let view = self.lens_view(k);
            let cam = &view.camera;
            let depth = self.last_depth[k].as_deref();
            let lens_t_world = poses[k].inverse();
            let point = |index: usize, lens_t_wm: &Pose, wm_p: Point3<f64>| {
                let p = lens_t_wm.transform_point(&wm_p);
                let normal =
                    lens_t_wm.rotation * nalgebra::Vector3::new(wm_p.x, wm_p.y, 0.0).normalize();
                let facing = normal.dot(&(-p.coords)) > 0.0;
                let pixel = cam.project(&p).ok();
                let in_view = pixel.is_some_and(|px| cam.contains(&px));
                // Occlusion: the depth buffer at the point's undistorted intermediate pixel.
                let unoccluded = match (depth, p.z > 0.0) {
                    (Some(d), true) => {
                        let u = view.fx * p.x / p.z + view.cx;
                        let v = view.fy * p.y / p.z + view.cy;
                        let (x, y) = (u.floor() as i64, v.floor() as i64);
                        if x < 0 || y < 0 || x >= view.width as i64 || y >= view.height as i64 {
                            false
                        } else {
                            let z = d[y as usize * view.width as usize + x as usize] as f64;
                            z >= p.z - OCCLUSION_TOLERANCE
                        }
                    }
                    _ => false,
                };
                PointTruth {
                    index,
                    pixel: pixel.map(|px: Point2<f64>| [px.x, px.y]),
                    in_view,
                    facing,
                    unoccluded,
                }
            };
            let markers = scene
                .markers
                .iter()
                .map(|m| {
                    let lens_t_wm = lens_t_world * m.world_t_wm;
                    MarkerTruth {
                        id: m.id,
                        lens_t_wm,
                        corners: geometry::corner_positions()
                            .iter()
                            .enumerate()
                            .map(|(i, c)| point(i, &lens_t_wm, *c))
                            .collect(),
                        pattern_centres: geometry::distinctive_centres()
                            .iter()
                            .enumerate()
                            .map(|(i, c)| point(i, &lens_t_wm, *c))
                            .collect(),
                    }
                })
                .collect();
            LensTruth {
                markers,
                tips: scene
                    .instruments
                    .iter()
                    .map(|i| lens_t_world * i.world_t_tip)
                    .collect(),
            }
        };
        FrameTruth {
            left: lens(0),
            right: lens(1),
        }
    }
}
