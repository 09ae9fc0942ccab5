//! `ctwin eval false-positives`: marker-free stereo frames through the tracker, which must
//! never report an identity in them. Frames cycle through six kinds, each seeded by the sweep's
//! seed and the frame's index:
//!
//! - `rendered`: the renderer's tissue with one or two instruments whose wrists carry no
//!   marker, a hex key, a needle or a grape, at random poses;
//! - `checkerboard`: a rotated, sheared checkerboard of 3–40 px cells;
//! - `cylinder-checkerboard`: a checkerboard foreshortened as if wrapped round a cylinder of a
//!   marker's size and spacing, the case nearest a marker without its pattern;
//! - `stripes`: gratings of random period and direction;
//! - `tissue-noise`: smooth value noise with specular blobs;
//! - `corners`: scattered X-corners (two-by-two checker tiles) of a marker's corner spacing.
//!
//! The right image is the left one shifted by a random disparity (a textured surface at a
//! depth), so a pattern is stereo-consistent and the tracker's stereo checks do not reject it
//! for free.

use ctwin_assets::catalog::Catalog;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::GreyImage;
use ctwin_render::{Occluder, RenderSettings, Scene, Sphere, StereoRenderer, Tissue};
use ctwin_scenarios::seeded::Stream;
use ctwin_tracker::{Tracker, TrackerConfig};
use nalgebra::Vector3;
use serde::Serialize;
use std::collections::BTreeMap;

/// The kinds of frame, in the order they cycle.
pub const KINDS: [&str; 6] = [
    "rendered",
    "checkerboard",
    "cylinder-checkerboard",
    "stripes",
    "tissue-noise",
    "corners",
];

/// One kind's counts.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct KindCounts {
    /// Frames of this kind.
    pub frames: usize,
    /// Frames in which the tracker reported a marker.
    pub frames_with_identity: usize,
}

/// A frame in which the tracker reported a marker.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FalseIdentity {
    /// The frame's index.
    pub frame: usize,
    /// Its kind.
    pub kind: String,
    /// The id reported.
    pub id: u32,
}

/// The sweep's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FalsePositiveReport {
    /// Frames tracked.
    pub frames: usize,
    /// The sweep's seed.
    pub seed: u64,
    /// Image size (px) of each lens.
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// The marker ids the tracker looked for.
    pub candidates: Vec<u32>,
    /// Per kind.
    pub by_kind: BTreeMap<String, KindCounts>,
    /// Frames with any identity (must be 0).
    pub frames_with_identity: usize,
    /// Every one of them.
    pub identities: Vec<FalseIdentity>,
    /// Mean tracker time per frame, whole-image search (ms; wall clock).
    pub tracker_ms_per_frame: f64,
}

/// A grey frame of the rig's size from a function of the pixel position (0–1 out).
fn paint(w: u32, h: u32, shift: f64, f: &dyn Fn(f64, f64) -> f64) -> GreyImage {
    let mut img = image::GrayImage::new(w, h);
    for (x, y, p) in img.enumerate_pixels_mut() {
        let v = f(x as f64 + shift, y as f64).clamp(0.0, 1.0);
        *p = image::Luma([(v * 255.0).round() as u8]);
    }
    GreyImage::from_luma(&img)
}

/// Value noise on a lattice of `cell` px (smoothstep interpolation), seeded.
fn value_noise(seed: u64, cell: f64) -> impl Fn(f64, f64) -> f64 {
    let lattice = move |i: i64, j: i64| -> f64 {
        let mut s = Stream::for_run(seed, (i as u64).wrapping_mul(0x1_0000_0001) ^ j as u64);
        s.unit()
    };
    move |x: f64, y: f64| {
        let (u, v) = (x / cell, y / cell);
        let (i, j) = (u.floor() as i64, v.floor() as i64);
        let (fu, fv) = (u - u.floor(), v - v.floor());
        let s = |t: f64| t * t * (3.0 - 2.0 * t);
        let (a, b) = (lattice(i, j), lattice(i + 1, j));
        let (c, d) = (lattice(i, j + 1), lattice(i + 1, j + 1));
        let top = a + (b - a) * s(fu);
        let bottom = c + (d - c) * s(fu);
        top + (bottom - top) * s(fv)
    }
}

/// A synthetic frame pair of `kind` (1–5), drawn from `rng`.
fn synthetic(kind: usize, rng: &mut Stream, w: u32, h: u32) -> (GreyImage, GreyImage) {
    let disparity = rng.uniform([10.0, 120.0]);
    let (lo, hi) = (rng.uniform([0.0, 0.35]), rng.uniform([0.6, 1.0]));
    let angle = rng.uniform([0.0, std::f64::consts::PI]);
    let (ca, sa) = (angle.cos(), angle.sin());
    let shear = rng.uniform([-0.4, 0.4]);
    let (cx, cy) = (rng.uniform([0.0, w as f64]), rng.uniform([0.0, h as f64]));
    let level = move |on: bool| if on { hi } else { lo };
    let pattern: Box<dyn Fn(f64, f64) -> f64> = match kind {
        1 => {
            let cell = rng.uniform([3.0, 40.0]);
            Box::new(move |x, y| {
                let (u, v) = (
                    (x - cx) * ca + (y - cy) * sa,
                    -(x - cx) * sa + (y - cy) * ca,
                );
                let u = u + shear * v;
                level(((u / cell).floor() as i64 + (v / cell).floor() as i64) % 2 == 0)
            })
        }
        2 => {
            // Round a cylinder of radius r px: the cells shrink towards its limbs, as a
            // marker's do.
            let r = rng.uniform([20.0, 120.0]);
            let cells = 24.0;
            let rows = rng.uniform([2.0, 6.0]);
            let band = r * rng.uniform([0.6, 1.4]);
            Box::new(move |x, y| {
                let (u, v) = (
                    (x - cx) * ca + (y - cy) * sa,
                    -(x - cx) * sa + (y - cy) * ca,
                );
                if u.abs() >= r || v.abs() > band {
                    return 0.5 * (lo + hi);
                }
                let phi = (u / r).asin();
                let i = (phi / std::f64::consts::TAU * cells).floor() as i64;
                let j = (v / (band / rows)).floor() as i64;
                level((i + j).rem_euclid(2) == 0)
            })
        }
        3 => {
            let period = rng.uniform([4.0, 60.0]);
            let square = rng.unit() < 0.5;
            Box::new(move |x, y| {
                let u = (x - cx) * ca + (y - cy) * sa;
                let s = (u / period * std::f64::consts::TAU).sin();
                if square {
                    level(s > 0.0)
                } else {
                    lo + (hi - lo) * 0.5 * (1.0 + s)
                }
            })
        }
        4 => {
            let noise = value_noise(rng.next_u64(), rng.uniform([8.0, 80.0]));
            let fine = value_noise(rng.next_u64(), 3.0);
            let blobs: Vec<(f64, f64, f64)> = (0..12)
                .map(|_| {
                    (
                        rng.uniform([0.0, w as f64]),
                        rng.uniform([0.0, h as f64]),
                        rng.uniform([2.0, 12.0]),
                    )
                })
                .collect();
            Box::new(move |x, y| {
                let base = lo + (hi - lo) * (0.75 * noise(x, y) + 0.25 * fine(x, y));
                let spec = blobs
                    .iter()
                    .map(|(bx, by, br)| (-((x - bx).powi(2) + (y - by).powi(2)) / (br * br)).exp())
                    .fold(0.0, f64::max);
                base + spec
            })
        }
        _ => {
            let spacing = rng.uniform([6.0, 30.0]);
            let corners: Vec<(f64, f64)> = (0..rng.below(60) + 10)
                .map(|_| (rng.uniform([0.0, w as f64]), rng.uniform([0.0, h as f64])))
                .collect();
            Box::new(move |x, y| {
                for (px, py) in &corners {
                    let (u, v) = (x - px, y - py);
                    if u.abs() < spacing && v.abs() < spacing {
                        let (u, v) = (u * ca + v * sa, -u * sa + v * ca);
                        return level((u > 0.0) == (v > 0.0));
                    }
                }
                0.5 * (lo + hi)
            })
        }
    };
    let noise = rng.uniform([0.0, 0.03]);
    let mut grain = Stream::for_run(rng.next_u64(), 0);
    let grains: Vec<f64> = (0..4096).map(|_| grain.normal() * noise).collect();
    let with_grain = |x: f64, y: f64| {
        let k = ((x as i64).wrapping_mul(31) ^ (y as i64).wrapping_mul(977)) as usize & 4095;
        pattern(x, y) + grains[k]
    };
    (
        paint(w, h, 0.0, &with_grain),
        paint(w, h, disparity, &with_grain),
    )
}

/// A rendered marker-free scene: tissue, instruments without markers, a key, a needle or a
/// grape.
fn rendered_scene(rng: &mut Stream) -> Scene {
    let mut scene = Scene {
        tissue: Some(Tissue::facing_lens(rng.uniform([0.08, 0.2]), 0.5)),
        ..Scene::default()
    };
    for _ in 0..1 + rng.below(2) {
        let at = Pose::from_rpy(
            rng.uniform([-1.2, 1.2]),
            rng.uniform([-1.2, 1.2]),
            rng.uniform([-3.1, 3.1]),
            Vector3::new(
                rng.uniform([-0.012, 0.012]),
                rng.uniform([-0.008, 0.008]),
                rng.uniform([0.035, 0.11]),
            ),
        );
        scene.instruments.push(crate::scene::instrument_for(&at));
    }
    if rng.unit() < 0.5 {
        scene.occluders.push(Occluder::HexKey {
            world_t_key: Pose::from_rpy(
                rng.uniform([-1.5, 1.5]),
                rng.uniform([-1.5, 1.5]),
                0.0,
                Vector3::new(
                    rng.uniform([-0.01, 0.01]),
                    rng.uniform([-0.01, 0.01]),
                    rng.uniform([0.03, 0.08]),
                ),
            ),
            across_flats: 8e-3,
            length: 0.08,
        });
    }
    if rng.unit() < 0.3 {
        scene.spheres.push(Sphere {
            centre: nalgebra::Point3::new(
                rng.uniform([-0.01, 0.01]),
                rng.uniform([-0.01, 0.01]),
                rng.uniform([0.05, 0.1]),
            ),
            radius: rng.uniform([0.004, 0.01]),
            emissive: false,
        });
    }
    scene
}

/// Track `frames` marker-free frames (seeded by `seed`) with the tracker looking for the
/// catalog's default markers, on the default endoscope scaled by `scale` (a binned read-out:
/// the same field of view at fewer pixels), over `jobs` threads.
pub fn run(
    frames: usize,
    seed: u64,
    scale: f64,
    jobs: usize,
    on_frame: &(dyn Fn(usize) + Sync),
) -> anyhow::Result<FalsePositiveReport> {
    let rig = StereoRig::default_endoscope().scaled(scale)?;
    let catalog = Catalog::committed()?;
    let markers = catalog.default_set()?;
    let candidates: Vec<u32> = markers.iter().map(|m| m.id).collect();
    let (w, h) = (rig.left.width, rig.left.height);
    type Outcome = (usize, usize, Vec<u32>, f64);
    // One tracker per thread, forgetting every frame (each is a first search); a renderer
    // made when the thread first needs one.
    let init = || -> anyhow::Result<(Option<StereoRenderer>, Tracker)> {
        Ok((
            None,
            Tracker::new(rig.clone(), &markers, TrackerConfig::default())?,
        ))
    };
    let frame =
        |state: &mut (Option<StereoRenderer>, Tracker), k: usize| -> anyhow::Result<Outcome> {
            let (renderer, tracker) = state;
            let mut rng = Stream::for_run(seed, k as u64);
            let kind = k % KINDS.len();
            let (left, right) = if kind == 0 {
                let r = match renderer {
                    Some(r) => r,
                    None => renderer
                        .insert(StereoRenderer::new(rig.clone(), RenderSettings::default())?),
                };
                let scene = rendered_scene(&mut rng);
                let frame = r.render(&scene, &Pose::identity(), None, rng.next_u64(), true)?;
                (
                    GreyImage::from_rgb(&frame.left),
                    GreyImage::from_rgb(&frame.right),
                )
            } else {
                synthetic(kind, &mut rng, w, h)
            };
            tracker.reset();
            let started = std::time::Instant::now();
            let estimates = tracker.track(&left, &right, &[])?;
            let ms = started.elapsed().as_secs_f64() * 1e3;
            let ids: Vec<u32> = estimates
                .iter()
                .filter(|e| e.ll_t_wm.is_some())
                .map(|e| e.id)
                .collect();
            Ok((k, kind, ids, ms))
        };
    let results = crate::frames::over_frames(frames, jobs, &init, &frame, on_frame)?;
    let mut by_kind: BTreeMap<String, KindCounts> = BTreeMap::new();
    let mut identities = Vec::new();
    for (k, kind, ids, _) in &results {
        let c = by_kind.entry(KINDS[*kind].to_string()).or_default();
        c.frames += 1;
        if !ids.is_empty() {
            c.frames_with_identity += 1;
        }
        identities.extend(ids.iter().map(|id| FalseIdentity {
            frame: *k,
            kind: KINDS[*kind].to_string(),
            id: *id,
        }));
    }
    Ok(FalsePositiveReport {
        frames: results.len(),
        seed,
        width: w,
        height: h,
        candidates,
        frames_with_identity: by_kind.values().map(|c| c.frames_with_identity).sum(),
        by_kind,
        identities,
        tracker_ms_per_frame: results.iter().map(|r| r.3).sum::<f64>()
            / results.len().max(1) as f64,
    })
}

/// The report as a markdown table.
pub fn markdown(r: &FalsePositiveReport) -> String {
    let mut s = format!(
        "\nTracker false positives: {} marker-free stereo frames ({}×{} px per lens, seed {}; looking for markers {:?})\n\n| kind | frames | frames with an identity |\n|---|---|---|\n",
        r.frames, r.width, r.height, r.seed, r.candidates
    );
    for (kind, c) in &r.by_kind {
        s.push_str(&format!(
            "| {kind} | {} | {} |\n",
            c.frames, c.frames_with_identity
        ));
    }
    s.push_str(&format!(
        "| **all** | {} | **{}** |\n\nTracker {:.1} ms per frame (whole-image search, wall clock).\n",
        r.frames, r.frames_with_identity, r.tracker_ms_per_frame
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_synthetic_kind_draws_contrast_and_its_right_view_is_shifted() {
        for kind in 1..KINDS.len() {
            let mut rng = Stream::for_run(4, kind as u64);
            let (l, r) = synthetic(kind, &mut rng, 160, 120);
            let d = l.data();
            let (min, max) = d
                .iter()
                .fold((f32::MAX, f32::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
            assert!(max - min > 0.2, "{}: contrast {min}–{max}", KINDS[kind]);
            assert_ne!(l.data(), r.data(), "{}", KINDS[kind]);
        }
    }
}
