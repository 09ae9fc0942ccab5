//! Evaluation of the tracker on rendered frames: marker placements (depth, tilt of the marker
//! axis to the optical axis, roll), a renderer with chosen sensor effects, and the errors of
//! the tracker's `ll_T_wm` against the renderer's truth.

pub mod false_positives;
pub mod identity;
pub mod sequences;

use ctwin_assets::catalog::Catalog;
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::kinematics::ManipulatorGeometry;
use ctwin_controller::tracker::grey::GreyImage;
use ctwin_controller::tracker::{MarkerEstimate, TrackStatus, Tracker, TrackerConfig};
use ctwin_render::scene::{Instrument, MARKER_OFFSET, MarkerInstance, Occluder, Tissue};
use ctwin_render::truth::FrameTruth;
use ctwin_render::{RenderSettings, Scene, SensorSettings, StereoRenderer};
use nalgebra::{Rotation3, Unit, Vector3};
use serde::Serialize;

/// Run `frame(state, k)` for every `k` in `0..frames` over `jobs` threads, each thread with
/// its own state made by `init` (a renderer and a tracker: neither is shared between
/// threads); `on_frame` gets the count done after each frame. The results in frame order, or
/// the first error.
pub fn over_frames<S, T: Send>(
    frames: usize,
    jobs: usize,
    init: &(dyn Fn() -> anyhow::Result<S> + Sync),
    frame: &(dyn Fn(&mut S, usize) -> anyhow::Result<T> + Sync),
    on_frame: &(dyn Fn(usize) + Sync),
) -> anyhow::Result<Vec<T>> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let (next, done) = (AtomicUsize::new(0), AtomicUsize::new(0));
    let results: Mutex<Vec<(usize, T)>> = Mutex::new(Vec::with_capacity(frames));
    let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                let work = || -> anyhow::Result<()> {
                    let mut state = init()?;
                    loop {
                        let k = next.fetch_add(1, Ordering::SeqCst);
                        if k >= frames || first_error.lock().is_ok_and(|e| e.is_some()) {
                            return Ok(());
                        }
                        let out = frame(&mut state, k)?;
                        results
                            .lock()
                            .unwrap_or_else(|p| p.into_inner())
                            .push((k, out));
                        on_frame(done.fetch_add(1, Ordering::SeqCst) + 1);
                    }
                };
                if let Err(e) = work() {
                    first_error
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .get_or_insert(e);
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    let mut results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    results.sort_by_key(|r| r.0);
    Ok(results.into_iter().map(|r| r.1).collect())
}

/// Where a marker is put in front of the left lens.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Placement {
    /// Depth of the marker origin along the optical axis (m).
    pub depth: f64,
    /// Angle between the marker axis and the optical axis (rad): π/2 is side-on.
    pub tilt: f64,
    /// Roll of the marker about its axis (rad): 0 puts corner 0 ('A') towards the lens.
    pub roll: f64,
    /// Lateral offset of the marker origin in the image plane (m), x and y of `{ll}`.
    pub lateral: [f64; 2],
    /// Direction, in the image plane, that the marker axis leans towards (rad from x_ll).
    pub azimuth: f64,
}

/// `ll_T_wm` of a placement.
pub fn ll_t_wm(p: &Placement) -> Pose {
    // Axis: leaning from the optical axis (−z_ll, towards the lens, would hide the row) by the
    // tilt, in the plane that contains the azimuth direction.
    let lean = Vector3::new(p.azimuth.cos(), p.azimuth.sin(), 0.0);
    let z = (lean * p.tilt.sin() + Vector3::new(0.0, 0.0, 1.0) * p.tilt.cos()).normalize();
    // x_wm points towards the lens (−z_ll) as far as it is perpendicular to the axis.
    let toward = -Vector3::z();
    let mut x = toward - z * toward.dot(&z);
    if x.norm() < 1e-9 {
        x = Vector3::new(-lean.y, lean.x, 0.0);
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let base = Rotation3::from_basis_unchecked(&[x, y, z]);
    let roll = Rotation3::from_axis_angle(&Unit::new_normalize(z), p.roll);
    Pose::new(
        roll * base,
        Vector3::new(p.lateral[0], p.lateral[1], p.depth),
    )
}

/// A straight instrument carrying a marker at `world_t_wm` (world = `{ll}`), its stem leaving
/// the view along −z_wm.
pub fn instrument_for(world_t_wm: &Pose) -> Instrument {
    let geometry = ManipulatorGeometry::default();
    let world_t_2e = *world_t_wm * Pose::translation_z(-MARKER_OFFSET);
    let centerline: Vec<Pose> = (0..=12)
        .rev()
        .map(|k| world_t_2e * Pose::translation_z(-0.005 * k as f64))
        .collect();
    let world_t_tip = world_t_2e * Pose::translation_z(geometry.tip_offset);
    Instrument::with_marker(&geometry, centerline, world_t_2e, world_t_tip).0
}

/// A scene with the markers `(id, ll_T_wm)` on straight instruments and tissue behind.
pub fn marker_scene(markers: &[(u32, Pose)]) -> Scene {
    Scene {
        instruments: markers.iter().map(|(_, p)| instrument_for(p)).collect(),
        ..markers_only_scene(markers)
    }
}

/// The markers alone (no instruments) before the tissue: many markers close together, whose
/// stems would hide each other.
pub fn markers_only_scene(markers: &[(u32, Pose)]) -> Scene {
    Scene {
        markers: markers
            .iter()
            .map(|(id, p)| MarkerInstance {
                id: *id,
                world_t_wm: *p,
            })
            .collect(),
        tissue: Some(Tissue::facing_lens(0.16, 0.5)),
        ..Scene::default()
    }
}

/// A hex key between the lens and the marker, laid along the marker axis' image direction so
/// that it crosses the corner row and hides about `fraction` of the corners that `visible`
/// (their `{ll}` positions) holds, from one end of the row. `None` when nothing is to be hidden.
pub fn occluder_over(
    ll_t_wm: &Pose,
    visible: &[nalgebra::Point3<f64>],
    fraction: f64,
) -> Option<Occluder> {
    let hide = (fraction * visible.len() as f64).round() as usize;
    if hide == 0 || visible.is_empty() {
        return None;
    }
    let centre = ll_t_wm.translation;
    let axis = ll_t_wm.rotation * Vector3::z();
    // The axis' direction in the image plane, and the row's (perpendicular to it).
    let mut along = Vector3::new(axis.x, axis.y, 0.0);
    if along.norm() < 1e-6 {
        along = Vector3::x();
    }
    let along = along.normalize();
    let across = Vector3::z().cross(&along);
    let mut s: Vec<f64> = visible
        .iter()
        .map(|p| (p.coords - centre).dot(&across))
        .collect();
    s.sort_by(f64::total_cmp);
    let group = &s[..hide.min(s.len())];
    let spacing = if s.len() > 1 {
        (s[s.len() - 1] - s[0]) / (s.len() - 1) as f64
    } else {
        1e-3
    };
    // Cover the group from half a spacing before its first to half a spacing after its last.
    let (lo, hi) = (
        group[0] - 0.5 * spacing,
        group[group.len() - 1] + 0.5 * spacing,
    );
    let depth_ratio = (centre.z - 0.008) / centre.z;
    let at = centre + across * (0.5 * (lo + hi)) * depth_ratio - Vector3::new(0.0, 0.0, 0.008);
    let width = (hi - lo) * depth_ratio;
    let z = along;
    let x = across;
    let y = z.cross(&x);
    Some(Occluder::HexKey {
        world_t_key: Pose::new(Rotation3::from_basis_unchecked(&[x, y, z]), at),
        across_flats: width.max(0.5e-3),
        length: 0.08,
    })
}

/// Sensor presets of the sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Noise {
    /// No noise.
    Off,
    /// The renderer's default endoscope noise.
    Default,
    /// Three times the default read and shot noise.
    High,
}

/// Render settings for a noise level and blur on/off (distortion is always on: it is the rig's).
pub fn settings(noise: Noise, blur: bool) -> RenderSettings {
    let mut sensor = SensorSettings::default();
    match noise {
        Noise::Off => {
            sensor.read_noise = 0.0;
            sensor.shot_noise = 0.0;
        }
        Noise::Default => {}
        Noise::High => {
            sensor.read_noise *= 3.0;
            sensor.shot_noise *= 9.0;
        }
    }
    if blur {
        sensor.defocus_px = 1.0;
        sensor.motion_blur_px = [1.5, 0.5];
    }
    RenderSettings {
        sensor,
        ..RenderSettings::default()
    }
}

/// The error of one estimate against the truth.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PoseError {
    /// Position error (m).
    pub position: f64,
    /// Orientation error (rad).
    pub orientation: f64,
}

/// Position and orientation error of `estimate` against `truth` (both `ll_T_wm`).
pub fn pose_error(estimate: &Pose, truth: &Pose) -> PoseError {
    PoseError {
        position: (estimate.translation - truth.translation).norm(),
        orientation: ctwin_controller::pose::angle_error(&estimate.rotation, &truth.rotation)
            .norm(),
    }
}

/// Renders frames and tracks them: one renderer per setting, one tracker.
pub struct Bench {
    /// The rig.
    pub rig: StereoRig,
    /// The renderer.
    pub renderer: StereoRenderer,
    /// The catalog.
    pub catalog: Catalog,
}

/// One frame's result.
#[derive(Clone, Debug)]
pub struct FrameResult {
    /// The tracker's output.
    pub estimates: Vec<MarkerEstimate>,
    /// The renderer's truth.
    pub truth: FrameTruth,
}

impl Bench {
    /// A bench with the default rig.
    pub fn new(settings: RenderSettings) -> anyhow::Result<Self> {
        let rig = StereoRig::default_endoscope();
        Ok(Self {
            renderer: StereoRenderer::new(rig.clone(), settings)?,
            rig,
            catalog: Catalog::committed()?,
        })
    }

    /// Render `scene` (world = `{ll}`) with noise seed `seed`: both lenses' grey images and
    /// the truth; the left colour image is also written to `save_left` when given.
    pub fn render_grey(
        &mut self,
        scene: &Scene,
        seed: u64,
        save_left: Option<&std::path::Path>,
    ) -> anyhow::Result<(GreyImage, GreyImage, FrameTruth)> {
        let frame = self
            .renderer
            .render(scene, &Pose::identity(), None, seed, true)?;
        if let Some(path) = save_left {
            frame.left.save(path)?;
        }
        let truth = self.renderer.truth(scene, &Pose::identity());
        Ok((
            GreyImage::from_rgb(&frame.left),
            GreyImage::from_rgb(&frame.right),
            truth,
        ))
    }

    /// Render `scene` (world = `{ll}`) and track `ids` in it with a fresh tracker (a first
    /// detection over the whole images).
    pub fn track(&mut self, scene: &Scene, ids: &[u32], seed: u64) -> anyhow::Result<FrameResult> {
        let (left, right, truth) = self.render_grey(scene, seed, None)?;
        let designs = ids
            .iter()
            .map(|&id| self.catalog.marker(id))
            .collect::<Result<Vec<_>, _>>()?;
        let mut tracker = Tracker::new(self.rig.clone(), &designs, TrackerConfig::default())?;
        let estimates = tracker.track(&left, &right, &[])?;
        Ok(FrameResult { estimates, truth })
    }
}

/// The truth's `ll_T_wm` of marker `id`.
pub fn truth_pose(truth: &FrameTruth, id: u32) -> Option<Pose> {
    truth
        .left
        .markers
        .iter()
        .find(|m| m.id == id)
        .map(|m| m.lens_t_wm)
}

/// Visible corners of marker `id` in the left lens, by the truth.
pub fn visible_corners(truth: &FrameTruth, id: u32) -> usize {
    truth
        .left
        .markers
        .iter()
        .find(|m| m.id == id)
        .map_or(0, |m| m.corners.iter().filter(|c| c.visible()).count())
}

/// Whether an estimate is tracked.
pub fn is_tracked(e: &MarkerEstimate) -> bool {
    e.status == TrackStatus::Tracked
}

/// One cell of the sweep: a set of placements rendered with one sensor setting.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CellSpec {
    /// Which part of the sweep: "range" (depth × tilt at default noise with blur),
    /// "sensor" (noise × blur), "occlusion".
    pub group: &'static str,
    /// Depth of the marker (mm).
    pub depth_mm: f64,
    /// Angle between the marker axis and the optical axis (deg).
    pub tilt_deg: f64,
    /// Sensor noise.
    pub noise: Noise,
    /// Defocus and motion blur on.
    pub blur: bool,
    /// Share of the visible corners hidden by a hex key (%).
    pub occlusion_pct: u32,
    /// Rolls (frames) in the cell, evenly spread with a seeded jitter.
    pub rolls: usize,
}

/// What a cell measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CellResult {
    /// The cell.
    #[serde(flatten)]
    pub spec: CellSpec,
    /// Frames rendered.
    pub frames: usize,
    /// Frames in which the truth shows at least five corners in a lens.
    pub in_range: usize,
    /// Of those, frames tracked with the right id.
    pub tracked: usize,
    /// `tracked / in_range`.
    pub detection_rate: f64,
    /// Frames reported tracked although out of range (should be 0).
    pub tracked_out_of_range: usize,
    /// Mean, standard deviation and maximum position error of tracked frames (mm).
    pub position_mm: [f64; 3],
    /// Mean, standard deviation and maximum orientation error of tracked frames (deg).
    pub orientation_deg: [f64; 3],
    /// Share of visible corners the occluder actually hid, mean over frames (%).
    pub hidden_pct: f64,
}

/// The cells of the sweep; `quick` is a CI-sized subset (clearly fewer frames).
pub fn sweep_cells(quick: bool) -> Vec<CellSpec> {
    let base = |group, depth_mm, tilt_deg, noise, blur, occlusion_pct, rolls| CellSpec {
        group,
        depth_mm,
        tilt_deg,
        noise,
        blur,
        occlusion_pct,
        rolls,
    };
    let mut cells = Vec::new();
    let (depths, tilts, rolls): (&[f64], &[f64], usize) = if quick {
        (&[30.0, 60.0, 120.0], &[45.0, 90.0], 2)
    } else {
        (
            &[30.0, 45.0, 60.0, 90.0, 120.0],
            &[30.0, 45.0, 60.0, 75.0, 90.0],
            6,
        )
    };
    for &d in depths {
        for &t in tilts {
            cells.push(base("range", d, t, Noise::Default, true, 0, rolls));
        }
    }
    let sensor_depths: &[f64] = if quick { &[60.0] } else { &[45.0, 90.0] };
    for &d in sensor_depths {
        for noise in [Noise::Off, Noise::Default, Noise::High] {
            for blur in [false, true] {
                cells.push(base("sensor", d, 60.0, noise, blur, 0, rolls));
            }
        }
    }
    for occlusion in [0, 20, 40] {
        cells.push(base(
            "occlusion",
            60.0,
            75.0,
            Noise::Default,
            true,
            occlusion,
            rolls,
        ));
    }
    cells
}

/// SplitMix64: the sweep's seeded random numbers in [0, 1).
fn uniform(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

fn stats(v: &[f64]) -> [f64; 3] {
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    [mean, var.sqrt(), v.iter().cloned().fold(f64::MIN, f64::max)]
}

/// Benches by sensor setting, created on first use.
#[derive(Default)]
pub struct Benches {
    benches: Vec<((Noise, bool), Bench)>,
}

impl Benches {
    /// The bench of a sensor setting.
    pub fn bench(&mut self, noise: Noise, blur: bool) -> anyhow::Result<&mut Bench> {
        self.get(noise, blur)
    }

    fn get(&mut self, noise: Noise, blur: bool) -> anyhow::Result<&mut Bench> {
        if let Some(i) = self.benches.iter().position(|(k, _)| *k == (noise, blur)) {
            return Ok(&mut self.benches[i].1);
        }
        self.benches
            .push(((noise, blur), Bench::new(settings(noise, blur))?));
        Ok(&mut self.benches.last_mut().expect("pushed").1)
    }
}

/// Marker used by the sweep.
pub const SWEEP_MARKER: u32 = 3;

/// Run one cell: `rolls` seeded placements (roll spread evenly, lateral position and the
/// axis' lean direction random within the central part of the view).
pub fn run_cell(benches: &mut Benches, spec: &CellSpec, seed: u64) -> anyhow::Result<CellResult> {
    let bench = benches.get(spec.noise, spec.blur)?;
    let mut rng = seed;
    let (mut pos, mut rot, mut hidden) = (Vec::new(), Vec::new(), Vec::new());
    let (mut in_range, mut tracked, mut tracked_out) = (0, 0, 0);
    let depth = spec.depth_mm * 1e-3;
    for k in 0..spec.rolls {
        let placement = Placement {
            depth,
            tilt: spec.tilt_deg.to_radians(),
            roll: std::f64::consts::TAU * (k as f64 + uniform(&mut rng)) / spec.rolls as f64,
            lateral: [
                (uniform(&mut rng) - 0.5) * 0.5 * depth * 960.0 / 1150.0,
                (uniform(&mut rng) - 0.5) * 0.5 * depth * 540.0 / 1150.0,
            ],
            azimuth: std::f64::consts::TAU * uniform(&mut rng),
        };
        let pose = ll_t_wm(&placement);
        if std::env::var("CTWIN_EVAL_DEBUG").is_ok() {
            eprintln!("placement {placement:?}");
        }
        let mut scene = marker_scene(&[(SWEEP_MARKER, pose)]);
        let frame_seed = seed.wrapping_mul(31).wrapping_add(k as u64);
        let r = if spec.occlusion_pct > 0 {
            // The corners visible without the key, in {ll}, choose where it goes.
            let clear = bench.track(&scene, &[SWEEP_MARKER], frame_seed)?;
            let corners = ctwin_assets::geometry::corner_positions();
            let visible: Vec<_> = clear
                .truth
                .left
                .markers
                .iter()
                .flat_map(|m| m.corners.iter().filter(|c| c.visible()).map(|c| c.index))
                .map(|i| pose.transform_point(&corners[i]))
                .collect();
            let before = visible.len();
            if let Some(o) = occluder_over(&pose, &visible, spec.occlusion_pct as f64 / 100.0) {
                scene.occluders.push(o);
            }
            let with = bench.track(&scene, &[SWEEP_MARKER], frame_seed)?;
            let after = visible_corners(&with.truth, SWEEP_MARKER);
            hidden.push(100.0 * (before.saturating_sub(after)) as f64 / before.max(1) as f64);
            with
        } else {
            bench.track(&scene, &[SWEEP_MARKER], frame_seed)?
        };
        account(
            &r,
            &pose,
            &mut in_range,
            &mut tracked,
            &mut tracked_out,
            &mut pos,
            &mut rot,
        );
    }
    Ok(CellResult {
        spec: *spec,
        frames: spec.rolls,
        in_range,
        tracked,
        detection_rate: if in_range > 0 {
            tracked as f64 / in_range as f64
        } else {
            f64::NAN
        },
        tracked_out_of_range: tracked_out,
        position_mm: stats(&pos),
        orientation_deg: stats(&rot),
        hidden_pct: if hidden.is_empty() {
            0.0
        } else {
            hidden.iter().sum::<f64>() / hidden.len() as f64
        },
    })
}

#[allow(clippy::too_many_arguments)] // the cell's running tallies, updated in one place
fn account(
    r: &FrameResult,
    pose: &Pose,
    in_range: &mut usize,
    tracked: &mut usize,
    tracked_out: &mut usize,
    pos: &mut Vec<f64>,
    rot: &mut Vec<f64>,
) {
    let visible_right = r
        .truth
        .right
        .markers
        .iter()
        .find(|m| m.id == SWEEP_MARKER)
        .map_or(0, |m| m.corners.iter().filter(|c| c.visible()).count());
    let ok = visible_corners(&r.truth, SWEEP_MARKER).max(visible_right) >= 5;
    let estimate = r.estimates.iter().find(|e| e.id == SWEEP_MARKER);
    let found = estimate.and_then(|e| e.ll_t_wm.filter(|_| is_tracked(e)));
    match (ok, found) {
        (true, Some(p)) => {
            *in_range += 1;
            *tracked += 1;
            let e = pose_error(&p, pose);
            if std::env::var("CTWIN_EVAL_DEBUG").is_ok() {
                eprintln!(
                    "  error {:.3} mm {:.3}°: {:?}",
                    e.position * 1e3,
                    e.orientation.to_degrees(),
                    r.estimates
                );
            }
            pos.push(e.position * 1e3);
            rot.push(e.orientation.to_degrees());
        }
        (true, None) => {
            if std::env::var("CTWIN_EVAL_DEBUG").is_ok() {
                eprintln!(
                    "  not tracked ({} / {visible_right} corners visible): {:?}",
                    visible_corners(&r.truth, SWEEP_MARKER),
                    r.estimates
                );
            }
            *in_range += 1
        }
        (false, Some(_)) => *tracked_out += 1,
        (false, None) => {}
    }
}

/// The sweep's table as markdown.
pub fn markdown(results: &[CellResult]) -> String {
    let mut out = String::from(
        "| group | depth mm | tilt ° | noise | blur | occl. % (hidden) | in range | detected | pos. mean / std / max mm | rot. mean / std / max ° |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        let s = &r.spec;
        out.push_str(&format!(
            "| {} | {:.0} | {:.0} | {:?} | {} | {} ({:.0}) | {}/{} | {:.0} % | {:.3} / {:.3} / {:.3} | {:.3} / {:.3} / {:.3} |\n",
            s.group,
            s.depth_mm,
            s.tilt_deg,
            s.noise,
            if s.blur { "on" } else { "off" },
            s.occlusion_pct,
            r.hidden_pct,
            r.in_range,
            r.frames,
            100.0 * r.detection_rate,
            r.position_mm[0],
            r.position_mm[1],
            r.position_mm[2],
            r.orientation_deg[0],
            r.orientation_deg[1],
            r.orientation_deg[2],
        ));
    }
    out
}
