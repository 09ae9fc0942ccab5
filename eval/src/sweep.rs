//! The placement sweep of `ctwin eval tracker`: cells of depth × tilt, sensor settings and
//! occlusion, each a set of seeded placements.

use crate::bench::{Bench, FrameResult, is_tracked, pose_error, stats, uniform, visible_corners};
use crate::scene::{Noise, Placement, ll_t_wm, marker_scene, occluder_over, settings};
use ctwin_geometry::Pose;
use serde::Serialize;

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
