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

use super::Placement;
use super::{Noise, instrument_for, ll_t_wm, occluder_over, pose_error, settings};
use crate::seeded::Stream;
use ctwin_assets::catalog::{Catalog, MarkerDesign};
use ctwin_assets::geometry::corner_positions;
use ctwin_controller::Pose;
use ctwin_controller::camera::{CameraModel, StereoRig};
use ctwin_controller::tracker::grey::GreyImage;
use ctwin_controller::tracker::{LossReason, TrackStatus, Tracker, TrackerConfig};
use ctwin_render::scene::{MarkerInstance, Occluder, Tissue};
use ctwin_render::{Roi, Scene, StereoRenderer};
use nalgebra::Vector3;
use serde::Serialize;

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

/// Counts of one bin (or of all frames).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Counts {
    /// Frames.
    pub frames: usize,
    /// Frames where a lens saw at least [`MIN_VISIBLE_CORNERS`] corners.
    pub in_view: usize,
    /// The drawn id tracked.
    pub identified: usize,
    /// In view, and neither identified nor ambiguous.
    pub lost: usize,
    /// In view, and the drawn marker reported ambiguous.
    pub ambiguous: usize,
    /// Frames in which any other id was reported with a pose (in view or not).
    pub wrong: usize,
}

impl Counts {
    fn add(&mut self, o: &Outcome) {
        self.frames += 1;
        self.wrong += usize::from(!o.wrong.is_empty());
        if o.in_view {
            self.in_view += 1;
            match o.status {
                TrackStatus::Tracked => self.identified += 1,
                TrackStatus::Ambiguous => self.ambiguous += 1,
                TrackStatus::Lost => self.lost += 1,
            }
        }
    }

    /// Identified over in view.
    pub fn identified_rate(&self) -> f64 {
        if self.in_view == 0 {
            f64::NAN
        } else {
            self.identified as f64 / self.in_view as f64
        }
    }
}

/// One bin's row.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BinRow {
    /// Depth range (mm).
    pub depth_mm: [f64; 2],
    /// Tilt range (deg).
    pub tilt_deg: [f64; 2],
    /// Its counts.
    pub counts: Counts,
}

/// A frame in which another marker was reported.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WrongIdentity {
    /// Frame index.
    pub frame: usize,
    /// What was drawn.
    pub draw: Draw,
    /// The ids reported instead of (or beside) it.
    pub reported: Vec<u32>,
}

/// The sweep's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IdentityReport {
    /// Frames rendered.
    pub frames: usize,
    /// Seed.
    pub seed: u64,
    /// Which markers were drawn.
    pub markers: MarkerChoice,
    /// Markers in the catalog (all deployed in every frame).
    pub catalog_markers: usize,
    /// Cycled units and distinctive groups of the catalog.
    pub catalog_cycled: usize,
    /// See `catalog_cycled`.
    pub catalog_groups: usize,
    /// Different ids drawn.
    pub distinct_ids_drawn: usize,
    /// Image size (px) per lens.
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// All frames.
    pub total: Counts,
    /// Per depth × tilt bin.
    pub bins: Vec<BinRow>,
    /// Per sensor setting (`noise/blur`) and occlusion (`key`, `clear`).
    pub by_condition: std::collections::BTreeMap<String, Counts>,
    /// In-view frames not identified, by the tracker's reason.
    pub missed_by_reason: std::collections::BTreeMap<String, usize>,
    /// Every frame with a wrong identity.
    pub wrong: Vec<WrongIdentity>,
    /// Position error of the identified frames (mm): mean, p99, max.
    pub position_mm: [f64; 3],
    /// Orientation error of the identified frames (deg): mean, p99, max.
    pub orientation_deg: [f64; 3],
    /// Mean read-out region per lens (px): the tracker searches these whole.
    pub region_px_per_lens: f64,
    /// Mean tracker time per frame (ms, wall clock) with the whole catalog deployed.
    pub tracker_ms_whole_catalog: f64,
    /// Mean tracker time per frame (ms) of the same frames with only their own marker
    /// deployed.
    pub tracker_ms_own_marker: f64,
    /// In-view frames also tracked with only their own marker deployed.
    pub own_marker_frames: usize,
    /// Of those, identified with the whole catalog deployed, and with their own marker alone:
    /// what the bigger catalog costs in detection.
    pub own_marker_identified: [usize; 2],
    /// Mean tracker time (ms) with the whole catalog of the frames timed with their own.
    pub tracker_ms_whole_catalog_same_frames: f64,
}

/// What happened in one frame.
#[derive(Clone, Debug)]
struct Outcome {
    frame: usize,
    draw: Draw,
    in_view: bool,
    status: TrackStatus,
    wrong: Vec<u32>,
    error: Option<(f64, f64)>,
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
/// renderer no depth buffer for its truth, so this is the geometry's own). The marker's stem
/// is coaxial and no wider, so it hides no facing corner.
pub fn visible_corner_count(rig: &StereoRig, lens: usize, ll_t_wm: &Pose, scene: &Scene) -> usize {
    let (camera, ll_t_lens) = if lens == 0 {
        (&rig.left, Pose::identity())
    } else {
        (&rig.right, rig.ll_t_rl)
    };
    let eye = nalgebra::Point3::from(ll_t_lens.translation);
    let lens_t_ll = ll_t_lens.inverse();
    corner_positions()
        .iter()
        .filter(|c| {
            let p = ll_t_wm.transform_point(c);
            let normal = ll_t_wm.rotation * Vector3::new(c.x, c.y, 0.0);
            if normal.dot(&(p - eye)) >= 0.0 {
                return false;
            }
            let in_frame = camera
                .project(&lens_t_ll.transform_point(&p))
                .is_ok_and(|px| {
                    px.x >= 0.0
                        && px.y >= 0.0
                        && px.x < camera.width as f64
                        && px.y < camera.height as f64
                });
            in_frame
                && !scene.occluders.iter().any(|o| match o {
                    Occluder::HexKey {
                        world_t_key,
                        across_flats,
                        length,
                    } => segment_meets_hex_prism(world_t_key, *across_flats, *length, &eye, &p),
                    _ => false,
                })
        })
        .count()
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

/// Run the sweep: `frames` frames over `jobs` threads, `on_frame` called after each.
pub fn run(
    frames: usize,
    markers: MarkerChoice,
    seed: u64,
    jobs: usize,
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
    let frame = |state: &mut (StereoRenderer, Tracker), k: usize| -> anyhow::Result<Outcome> {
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
        let in_view = (0..2)
            .map(|lens| visible_corner_count(&rig, lens, &pose, &scene))
            .max()
            .unwrap_or(0)
            >= MIN_VISIBLE_CORNERS;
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
        let wrong = estimates
            .iter()
            .filter(|e| e.id != draw.id && e.ll_t_wm.is_some())
            .map(|e| e.id)
            .collect();
        Ok(Outcome {
            frame: k,
            draw,
            in_view,
            status,
            wrong,
            error,
            ms,
            own_ms,
            pixels,
            loss,
        })
    };
    let results = super::over_frames(frames, jobs, &init, &frame, on_frame)?;
    Ok(report(&results, &catalog, markers, seed, &rig))
}

/// Index of the bin of `v` in `edges` (the last bin closed).
fn bin_of(v: f64, edges: &[f64]) -> usize {
    (1..edges.len() - 1)
        .find(|&i| v < edges[i])
        .unwrap_or(edges.len() - 1)
        - 1
}

/// Mean, 99th percentile (nearest rank) and maximum; NaN when empty.
fn summary(v: &mut [f64]) -> [f64; 3] {
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    v.sort_by(f64::total_cmp);
    let p99 = v[((0.99 * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    [v.iter().sum::<f64>() / v.len() as f64, p99, v[v.len() - 1]]
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

fn report(
    results: &[Outcome],
    catalog: &Catalog,
    markers: MarkerChoice,
    seed: u64,
    rig: &StereoRig,
) -> IdentityReport {
    let mut total = Counts::default();
    let mut bins: Vec<BinRow> = Vec::new();
    for d in DEPTH_BINS_MM.windows(2) {
        for t in TILT_BINS_DEG.windows(2) {
            bins.push(BinRow {
                depth_mm: [d[0], d[1]],
                tilt_deg: [t[0], t[1]],
                counts: Counts::default(),
            });
        }
    }
    let tilts = TILT_BINS_DEG.len() - 1;
    let mut by_condition = std::collections::BTreeMap::new();
    let mut wrong = Vec::new();
    for o in results {
        total.add(o);
        let b = bin_of(o.draw.depth_mm, &DEPTH_BINS_MM) * tilts
            + bin_of(o.draw.tilt_deg, &TILT_BINS_DEG);
        bins[b].counts.add(o);
        let sensor = format!(
            "noise {}, blur {}",
            serde_json::to_value(o.draw.noise)
                .map_or_else(|_| "?".into(), |v| v.as_str().unwrap_or("?").to_string()),
            if o.draw.blur { "on" } else { "off" }
        );
        by_condition
            .entry(sensor)
            .or_insert_with(Counts::default)
            .add(o);
        let key = if o.draw.hidden_fraction > 0.0 {
            "hex key over the row"
        } else {
            "no key"
        };
        by_condition
            .entry(key.to_string())
            .or_insert_with(Counts::default)
            .add(o);
        if !o.wrong.is_empty() {
            wrong.push(WrongIdentity {
                frame: o.frame,
                draw: o.draw,
                reported: o.wrong.clone(),
            });
        }
    }
    let mut missed_by_reason = std::collections::BTreeMap::new();
    for o in results
        .iter()
        .filter(|o| o.in_view && o.status != TrackStatus::Tracked)
    {
        let reason = match o.loss {
            Some(r) => serde_json::to_value(r)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_else(|| format!("{r:?}")),
            None => format!("{:?}", o.status).to_lowercase(),
        };
        *missed_by_reason.entry(reason).or_insert(0) += 1;
    }
    let mut pos: Vec<f64> = results
        .iter()
        .filter_map(|o| o.error.map(|e| e.0))
        .collect();
    let mut rot: Vec<f64> = results
        .iter()
        .filter_map(|o| o.error.map(|e| e.1))
        .collect();
    let mut distinct: Vec<u32> = results.iter().map(|o| o.draw.id).collect();
    distinct.sort_unstable();
    distinct.dedup();
    IdentityReport {
        frames: results.len(),
        seed,
        markers,
        catalog_markers: catalog.counts.markers,
        catalog_cycled: catalog.counts.cycled,
        catalog_groups: catalog.counts.groups,
        distinct_ids_drawn: distinct.len(),
        width: rig.left.width,
        height: rig.left.height,
        total,
        bins,
        by_condition,
        missed_by_reason,
        wrong,
        position_mm: summary(&mut pos),
        orientation_deg: summary(&mut rot),
        region_px_per_lens: mean(results.iter().map(|o| o.pixels)),
        tracker_ms_whole_catalog: mean(results.iter().map(|o| o.ms)),
        tracker_ms_own_marker: mean(results.iter().filter_map(|o| o.own_ms.map(|t| t.0))),
        own_marker_frames: results
            .iter()
            .filter(|o| o.in_view && o.own_ms.is_some())
            .count(),
        own_marker_identified: [
            results
                .iter()
                .filter(|o| o.in_view && o.own_ms.is_some() && o.status == TrackStatus::Tracked)
                .count(),
            results
                .iter()
                .filter(|o| o.in_view && o.own_ms.is_some_and(|t| t.1 == TrackStatus::Tracked))
                .count(),
        ],
        tracker_ms_whole_catalog_same_frames: mean(
            results.iter().filter(|o| o.own_ms.is_some()).map(|o| o.ms),
        ),
    }
}

/// The report as markdown tables.
pub fn markdown(r: &IdentityReport) -> String {
    let mut s = format!(
        "\nIdentity sweep: {} frames ({}×{} px per lens, seed {}), {} different markers drawn of the catalog's {} ({} cycled units × {} groups), all {} deployed in every frame\n\n",
        r.frames,
        r.width,
        r.height,
        r.seed,
        r.distinct_ids_drawn,
        r.catalog_markers,
        r.catalog_cycled,
        r.catalog_groups,
        r.catalog_markers
    );
    s.push_str("| depth mm | tilt ° | frames | in view | identified | lost | ambiguous | **wrong** | identified / in view |\n|---|---|---|---|---|---|---|---|---|\n");
    let row = |label: String, c: &Counts| {
        format!(
            "| {label} | {} | {} | {} | {} | {} | **{}** | {:.1} % |\n",
            c.frames,
            c.in_view,
            c.identified,
            c.lost,
            c.ambiguous,
            c.wrong,
            100.0 * c.identified_rate()
        )
    };
    for b in &r.bins {
        s.push_str(&row(
            format!(
                "{:.0}–{:.0} | {:.0}–{:.0}",
                b.depth_mm[0], b.depth_mm[1], b.tilt_deg[0], b.tilt_deg[1]
            ),
            &b.counts,
        ));
    }
    s.push_str(&row("**all** | ".into(), &r.total));
    s.push_str("\n| condition | frames | in view | identified | lost | ambiguous | **wrong** | identified / in view |\n|---|---|---|---|---|---|---|---|\n");
    for (k, c) in &r.by_condition {
        let line = row(k.clone(), c);
        // One label column here.
        s.push_str(&line);
    }
    s.push_str("\nIn view and not identified, by the tracker's reason: ");
    let reasons: Vec<String> = r
        .missed_by_reason
        .iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
    s.push_str(&if reasons.is_empty() {
        "none".to_string()
    } else {
        reasons.join(", ")
    });
    s.push('\n');
    s.push_str(&format!(
        "\nIdentified frames: position error mean {:.3} / p99 {:.3} / max {:.3} mm, orientation {:.2} / {:.2} / {:.2}°.\nEach lens reads out a region round the marker (mean {:.0} px, the marker's projection and a margin), which the tracker searches whole. Tracker (wall clock, a first search): {:.1} ms per frame with all {} markers deployed; on the same frames {:.1} ms with all against {:.1} ms with only its own marker.\n",
        r.position_mm[0],
        r.position_mm[1],
        r.position_mm[2],
        r.orientation_deg[0],
        r.orientation_deg[1],
        r.orientation_deg[2],
        r.region_px_per_lens,
        r.tracker_ms_whole_catalog,
        r.catalog_markers,
        r.tracker_ms_whole_catalog_same_frames,
        r.tracker_ms_own_marker
    ));
    s.push_str(&format!(
        "Of the {} in-view frames tracked both ways, {} were identified with the whole catalog deployed and {} with only their own marker.\n",
        r.own_marker_frames, r.own_marker_identified[0], r.own_marker_identified[1]
    ));
    s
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

    #[test]
    fn bins_cover_their_ranges() {
        assert_eq!(bin_of(35.0, &DEPTH_BINS_MM), 0);
        assert_eq!(bin_of(49.9, &DEPTH_BINS_MM), 0);
        assert_eq!(bin_of(50.0, &DEPTH_BINS_MM), 1);
        assert_eq!(bin_of(120.0, &DEPTH_BINS_MM), 3);
        assert_eq!(bin_of(90.0, &TILT_BINS_DEG), 2);
        assert_eq!(bin_of(30.0, &TILT_BINS_DEG), 0);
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
