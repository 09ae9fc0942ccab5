//! `ctwin eval identity`: does every marker of the catalog read as itself? Each frame renders
//! one marker of the catalog on a straight instrument before tissue, at a seeded pose (depth
//! 35–120 mm, axis 30–90° to the optical axis, any roll, anywhere in the central half of the
//! view), sensor noise off / default / high, blur on or off, and in some frames a hex key over
//! part of its row; each lens reads out a region round the marker ([`marker_region`]), and a
//! fresh tracker with **the whole catalog deployed** searches both regions whole. The counts
//! per depth and tilt bin: identified (the drawn id, tracked), lost, ambiguous, and wrongly
//! identified (any other id reported: must never happen).
//!
//! The markers cycle through a seeded permutation of the catalog (`--markers all`, each id
//! once before any twice) or of a seeded sample of it (`--markers N`).

use crate::bench::pose_error;
use crate::scene::Placement;
use crate::scene::{Noise, instrument_for, ll_t_wm, occluder_over, settings};
use ctwin_assets::catalog::{Catalog, MarkerDesign};
use ctwin_assets::geometry::corner_positions;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::GreyImage;
use ctwin_render::scene::{MarkerInstance, Tissue};
use ctwin_render::{Scene, StereoRenderer};
use ctwin_scenarios::seeded::Stream;
use ctwin_tracker::{LossReason, TrackStatus, Tracker, TrackerConfig};
use nalgebra::Vector3;
use serde::Serialize;

mod frames_csv;
mod report;
mod visibility;

pub use frames_csv::{FRAMES_CSV_HEADER, FrameRow, frames_csv};
use report::report;
pub use report::{
    BinRow, Counts, IdentityReport, MISSES_LISTED_PER_REASON, Miss, OUTLIER_DEG, OUTLIER_MM,
    Outlier, WrongIdentity, markdown,
};
pub use visibility::{REGION_MARGIN_PX, VisibleCorners, marker_region, visible_corner_counts};
/// Depth bin edges (mm).
pub const DEPTH_BINS_MM: [f64; 5] = [35.0, 50.0, 70.0, 90.0, 120.0];
/// Tilt bin edges (deg): the angle between the marker axis and the optical axis.
pub const TILT_BINS_DEG: [f64; 4] = [30.0, 50.0, 70.0, 90.0];
/// Share of frames with a hex key over the row.
pub const OCCLUDED_SHARE: f64 = 0.3;
/// Share of the facing corners a key hides, when there is one.
pub const HIDDEN_FRACTION: [f64; 2] = [0.1, 0.5];
/// A marker counts as in view when a lens sees this many of its corners (the tracker's
/// `min_corners`).
pub const MIN_VISIBLE_CORNERS: usize = 5;

/// Which markers the sweep draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MarkerChoice {
    /// Every id of the catalog.
    All,
    /// A seeded sample of this many ids.
    Sample(usize),
}

impl std::str::FromStr for MarkerChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "all" {
            return Ok(Self::All);
        }
        match s.parse::<usize>() {
            Ok(n) if n > 0 => Ok(Self::Sample(n)),
            _ => Err(format!("expected `all` or a positive count, got `{s}`")),
        }
    }
}

/// One frame's draw.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Draw {
    /// Marker id rendered.
    pub id: u32,
    /// Depth (mm).
    pub depth_mm: f64,
    /// Axis to optical axis (deg).
    pub tilt_deg: f64,
    /// Roll (deg).
    pub roll_deg: f64,
    /// Sensor noise.
    pub noise: Noise,
    /// Blur on.
    pub blur: bool,
    /// Share of the facing corners a key was laid over (0: no key).
    pub hidden_fraction: f64,
}

/// What the tracker reported of a tracked marker beside its pose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Reading {
    /// Its deviations: position (mm) and orientation (deg).
    pub std_mm_deg: [f64; 2],
    /// Points per lens in its fit.
    pub points: [usize; 2],
    /// Of them, corners.
    pub corners: [usize; 2],
}

/// What happened in one frame.
#[derive(Clone, Debug)]
struct Outcome {
    frame: usize,
    draw: Draw,
    in_view: bool,
    /// In view with the instruments counted as occluders too.
    unhidden: bool,
    status: TrackStatus,
    wrong: Vec<u32>,
    error: Option<(f64, f64)>,
    /// The drawn marker's reported deviations (mm, deg) and points per lens, when tracked.
    reading: Option<Reading>,
    ms: f64,
    /// Time (ms) and the drawn marker's status with only it deployed, on the timed frames.
    own_ms: Option<(f64, TrackStatus)>,
    pixels: f64,
    loss: Option<LossReason>,
}

/// The ids the sweep draws, frame by frame: a seeded permutation of the catalog's ids (or of
/// a seeded sample of `n`), cycled.
pub fn drawn_ids(catalog_markers: usize, choice: MarkerChoice, seed: u64) -> Vec<u32> {
    let mut ids: Vec<u32> = (0..catalog_markers as u32).collect();
    let mut rng = Stream::for_run(seed, u64::MAX);
    for i in (1..ids.len()).rev() {
        ids.swap(i, rng.below(i + 1));
    }
    if let MarkerChoice::Sample(n) = choice {
        ids.truncate(n.min(catalog_markers));
    }
    ids
}

/// Frame `k`'s draw and its scene (world = `{ll}`).
fn draw_frame(k: usize, ids: &[u32], seed: u64) -> (Draw, Pose, Scene) {
    let mut rng = Stream::for_run(seed, k as u64);
    let depth = rng.uniform([DEPTH_BINS_MM[0], DEPTH_BINS_MM[4]]) * 1e-3;
    let placement = Placement {
        depth,
        tilt: rng
            .uniform([TILT_BINS_DEG[0], TILT_BINS_DEG[3]])
            .to_radians(),
        roll: rng.uniform([0.0, std::f64::consts::TAU]),
        lateral: [
            (rng.unit() - 0.5) * 0.5 * depth * 960.0 / 1150.0,
            (rng.unit() - 0.5) * 0.5 * depth * 540.0 / 1150.0,
        ],
        azimuth: rng.uniform([0.0, std::f64::consts::TAU]),
    };
    let noise = [Noise::Off, Noise::Default, Noise::High][rng.below(3)];
    let blur = rng.unit() < 0.5;
    let hidden_fraction = if rng.unit() < OCCLUDED_SHARE {
        rng.uniform(HIDDEN_FRACTION)
    } else {
        0.0
    };
    let id = ids[k % ids.len()];
    let pose = ll_t_wm(&placement);
    let mut scene = Scene {
        instruments: vec![instrument_for(&pose)],
        markers: vec![MarkerInstance {
            id,
            world_t_wm: pose,
        }],
        tissue: Some(Tissue::facing_lens(rng.uniform([0.13, 0.2]), 0.5)),
        ..Scene::default()
    };
    if hidden_fraction > 0.0 {
        // The corners facing the lens, in {ll}, choose where the key goes.
        let facing: Vec<_> = corner_positions()
            .iter()
            .filter_map(|c| {
                let p = pose.transform_point(c);
                let normal = pose.rotation * Vector3::new(c.x, c.y, 0.0);
                (normal.dot(&p.coords) < 0.0).then_some(p)
            })
            .collect();
        if let Some(key) = occluder_over(&pose, &facing, hidden_fraction) {
            scene.occluders.push(key);
        }
    }
    let draw = Draw {
        id,
        depth_mm: depth * 1e3,
        tilt_deg: placement.tilt.to_degrees(),
        roll_deg: placement.roll.to_degrees(),
        noise,
        blur,
        hidden_fraction,
    };
    (draw, pose, scene)
}

/// Run the sweep: `frames` frames over `jobs` threads, `on_frame` called after each.
pub fn run(
    frames: usize,
    markers: MarkerChoice,
    seed: u64,
    jobs: usize,
    on_frame: &(dyn Fn(usize) + Sync),
) -> anyhow::Result<IdentityReport> {
    let all: Vec<usize> = (0..frames).collect();
    run_frames(&all, markers, seed, jobs, None, on_frame)
}

/// Run frames `indices` of the sweep (each frame's draw depends only on its index and the
/// seed: a frame of a 5000-frame sweep is the same frame run alone), over `jobs` threads;
/// with `save`, each frame's two read-out regions are written there as
/// `frame-NNNNNN-{left,right}.png`.
pub fn run_frames(
    indices: &[usize],
    markers: MarkerChoice,
    seed: u64,
    jobs: usize,
    save: Option<&std::path::Path>,
    on_frame: &(dyn Fn(usize) + Sync),
) -> anyhow::Result<IdentityReport> {
    let rig = StereoRig::default_endoscope();
    let catalog = Catalog::committed()?;
    let all: Vec<MarkerDesign> = (0..catalog.counts.markers as u32)
        .map(|id| catalog.marker(id))
        .collect::<Result<_, _>>()?;
    let ids = drawn_ids(all.len(), markers, seed);
    anyhow::ensure!(!ids.is_empty(), "the catalog has no marker");
    // Built for the largest blur drawn; each frame sets its own sensor.
    let init = || -> anyhow::Result<(StereoRenderer, Tracker)> {
        Ok((
            StereoRenderer::new(rig.clone(), settings(Noise::High, true))?,
            Tracker::new(rig.clone(), &all, TrackerConfig::default())?,
        ))
    };
    let frame = |state: &mut (StereoRenderer, Tracker), i: usize| -> anyhow::Result<Outcome> {
        let k = indices[i];
        let (draw, pose, scene) = draw_frame(k, &ids, seed);
        state.0.set_sensor(settings(draw.noise, draw.blur).sensor)?;
        let noise_seed = Stream::for_run(seed ^ 0x1D, k as u64).next_u64();
        let rois = [0, 1].map(|lens| {
            let lens_t_ll = if lens == 0 {
                Pose::identity()
            } else {
                rig.ll_t_rl.inverse()
            };
            let camera = if lens == 0 { &rig.left } else { &rig.right };
            marker_region(camera, &(lens_t_ll * pose))
        });
        let regions = state.0.render_region_parts(
            &scene,
            &Pose::identity(),
            [&rois[..1], &rois[1..]],
            noise_seed,
        )?;
        let grey = |g: ctwin_render::GreyRegion| -> anyhow::Result<GreyImage> {
            let img = image::GrayImage::from_raw(g.roi.width, g.roi.height, g.pixels)
                .ok_or_else(|| anyhow::anyhow!("region {:?} size", g.roi))?;
            GreyImage::region_from_luma(&img, rig.left.width, rig.left.height, g.roi.x, g.roi.y)
                .ok_or_else(|| anyhow::anyhow!("region {:?} outside the frame", g.roi))
        };
        let pixels = rois
            .iter()
            .map(|r| (r.width * r.height) as f64)
            .sum::<f64>()
            / 2.0;
        if let Some(dir) = save {
            for (side, g) in [("left", &regions.left), ("right", &regions.right)] {
                let img = image::GrayImage::from_raw(g.roi.width, g.roi.height, g.pixels.clone())
                    .ok_or_else(|| anyhow::anyhow!("region {:?} size", g.roi))?;
                img.save(dir.join(format!("frame-{k:06}-{side}.png")))?;
            }
        }
        let (left, right) = (grey(regions.left)?, grey(regions.right)?);
        state.1.reset();
        let started = std::time::Instant::now();
        let estimates = state.1.track(&left, &right, &[])?;
        let ms = started.elapsed().as_secs_f64() * 1e3;
        // The same frame with only its own marker deployed: what the bigger catalog costs.
        let own_ms = {
            let mut own = Tracker::new(
                rig.clone(),
                std::slice::from_ref(&all[draw.id as usize]),
                TrackerConfig::default(),
            )?;
            let started = std::time::Instant::now();
            let estimates = own.track(&left, &right, &[])?;
            let ms = started.elapsed().as_secs_f64() * 1e3;
            Some((
                ms,
                estimates.first().map_or(TrackStatus::Lost, |e| e.status),
            ))
        };
        let seen = [0, 1].map(|lens| visible_corner_counts(&rig, lens, &pose, &scene));
        let in_view = seen.iter().any(|v| v.geometry >= MIN_VISIBLE_CORNERS);
        let unhidden = seen.iter().any(|v| v.unhidden >= MIN_VISIBLE_CORNERS);
        let own = estimates.iter().find(|e| e.id == draw.id);
        let status = own.map_or(TrackStatus::Lost, |e| e.status);
        let loss = own.and_then(|e| e.loss);
        let error = own
            .filter(|e| e.status == TrackStatus::Tracked)
            .and_then(|e| e.ll_t_wm)
            .map(|p| {
                let e = pose_error(&p, &pose);
                (e.position * 1e3, e.orientation.to_degrees())
            });
        let reading = own
            .filter(|e| e.status == TrackStatus::Tracked)
            .map(|e| Reading {
                std_mm_deg: [e.std[0] * 1e3, e.std[1].to_degrees()],
                points: e.points,
                corners: e.corners,
            });
        let wrong = estimates
            .iter()
            .filter(|e| e.id != draw.id && e.ll_t_wm.is_some())
            .map(|e| e.id)
            .collect();
        Ok(Outcome {
            frame: k,
            draw,
            in_view,
            unhidden,
            status,
            wrong,
            error,
            reading,
            ms,
            own_ms,
            pixels,
            loss,
        })
    };
    let results = crate::frames::over_frames(indices.len(), jobs, &init, &frame, on_frame)?;
    Ok(report(&results, &catalog, markers, seed, &rig))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_id_is_drawn_once_before_any_twice_and_samples_are_seeded() {
        let ids = drawn_ids(100, MarkerChoice::All, 3);
        let mut sorted = ids.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..100).collect::<Vec<u32>>());
        assert_ne!(ids, (0..100).collect::<Vec<u32>>());
        let sample = drawn_ids(100, MarkerChoice::Sample(7), 3);
        assert_eq!(sample, ids[..7]);
        assert_ne!(drawn_ids(100, MarkerChoice::Sample(7), 4), sample);
        assert_eq!("all".parse::<MarkerChoice>(), Ok(MarkerChoice::All));
        assert_eq!("12".parse::<MarkerChoice>(), Ok(MarkerChoice::Sample(12)));
        assert!("0".parse::<MarkerChoice>().is_err());
        assert!("some".parse::<MarkerChoice>().is_err());
    }

    #[test]
    fn a_frame_draw_is_seeded_and_within_its_ranges() {
        let ids = drawn_ids(50, MarkerChoice::All, 1);
        for k in 0..40 {
            let (d, pose, scene) = draw_frame(k, &ids, 1);
            assert_eq!(draw_frame(k, &ids, 1).0, d);
            assert!((35.0..=120.0).contains(&d.depth_mm) && (30.0..=90.0).contains(&d.tilt_deg));
            assert!((pose.translation.z * 1e3 - d.depth_mm).abs() < 1e-9);
            assert_eq!(scene.markers[0].id, d.id);
            assert_eq!(scene.occluders.is_empty(), d.hidden_fraction == 0.0);
        }
    }
}
