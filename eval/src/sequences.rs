//! The tracker through the occlusions of a suturing scene, on rendered sequences: a marker
//! tracked in the clear for a few frames, then, while it keeps moving, the needle, the other
//! instrument's shaft or a flap of tissue in front of it, hiding a chosen share of its visible
//! face; and two instruments' markers crossing in the image. Frames are tracked in order by
//! one tracker (the way the loop runs it), so what is measured is what the loop would get.

use crate::bench::{Bench, pose_error, stats, uniform};
use ctwin_controller::kinematics::ManipulatorGeometry;
use ctwin_geometry::Pose;
use ctwin_geometry::grey::GreyImage;
use ctwin_render::scene::{Instrument, MarkerInstance, Needle, Occluder, Scene, Tissue};
use ctwin_render::truth::FrameTruth;
use ctwin_tracker::{LossReason, MarkerEstimate, TrackStatus, Tracker, TrackerConfig};
use nalgebra::{Rotation3, Vector3};
use serde::Serialize;

/// What passes in front of the marker.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// The suture needle: a half circle of 6 mm radius, 0.4 mm wire, bright metal.
    Needle,
    /// The other instrument's shaft (8 mm diameter), 8 mm in front, along the marker's axis.
    Cylinder,
    /// A flap of tissue, 6 mm in front, its straight edge across the corner row.
    Tissue,
}

/// One sequence of the occlusion sweep.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct OcclusionSpec {
    /// What is in front.
    pub shape: Shape,
    /// Share of the visible corners it is placed to hide (%), from one end of the row.
    pub target_pct: u32,
    /// Depth of the marker (mm).
    pub depth_mm: f64,
    /// Angle between the marker axis and the optical axis (deg).
    pub tilt_deg: f64,
    /// Frames with the occluder in place (after the clear ones).
    pub frames: usize,
}

/// Clear frames before the occluder comes in.
pub const CLEAR_FRAMES: usize = 4;

/// What one occlusion sequence measured, over its occluded frames.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OcclusionResult {
    /// The sequence.
    #[serde(flatten)]
    pub spec: OcclusionSpec,
    /// Mean and largest share of the visible corners hidden (%), by the renderer's truth.
    pub hidden_pct: [f64; 2],
    /// Frames in which the truth still shows at least four corners and one distinctive
    /// unit in each lens (the "half hidden" needs both).
    pub identifiable: usize,
    /// Of those, frames tracked (right identity, within 2 mm).
    pub tracked: usize,
    /// `tracked / identifiable`.
    pub tracked_rate: f64,
    /// Frames reported tracked more than 2 mm or one corner step from the truth.
    pub wrong: usize,
    /// Mean, standard deviation and maximum position error of tracked frames (mm).
    pub position_mm: [f64; 3],
    /// Mean, standard deviation and maximum orientation error of tracked frames (deg).
    pub orientation_deg: [f64; 3],
}

/// The occlusion sweep: each shape at each target share; `quick` is a CI-sized subset.
pub fn occlusion_specs(quick: bool) -> Vec<OcclusionSpec> {
    let (targets, frames): (&[u32], usize) = if quick {
        (&[30, 50], 8)
    } else {
        (&[0, 15, 30, 45, 60], 24)
    };
    let mut out = Vec::new();
    for shape in [Shape::Needle, Shape::Cylinder, Shape::Tissue] {
        for &target_pct in targets {
            out.push(OcclusionSpec {
                shape,
                target_pct,
                depth_mm: 60.0,
                tilt_deg: 80.0,
                frames,
            });
        }
    }
    out
}

/// Rendered left and right grey images and the truth of one frame (its left image written
/// into `CTWIN_EVAL_SAVE` when that names a folder).
fn render(
    bench: &mut Bench,
    scene: &Scene,
    seed: u64,
) -> anyhow::Result<(GreyImage, GreyImage, FrameTruth)> {
    let save = std::env::var_os("CTWIN_EVAL_SAVE")
        .map(|dir| std::path::Path::new(&dir).join(format!("seq-{seed}.png")));
    bench.render_grey(scene, seed, save.as_deref())
}

/// Visible corners and pattern centres of marker `id` in lens `lens` by the truth.
fn visible_in(truth: &FrameTruth, lens: usize, id: u32) -> (usize, usize) {
    let t = if lens == 0 { &truth.left } else { &truth.right };
    t.markers.iter().find(|m| m.id == id).map_or((0, 0), |m| {
        (
            m.corners.iter().filter(|c| c.visible()).count(),
            m.pattern_centres.iter().filter(|c| c.visible()).count(),
        )
    })
}

/// A straight instrument body along `axis` through `centre` (world = `{ll}`), 60 mm long.
fn straight_shaft(centre: Vector3<f64>, axis: Vector3<f64>) -> Instrument {
    let geometry = ManipulatorGeometry::default();
    let z = axis.normalize();
    let x = if z.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let x = (x - z * x.dot(&z)).normalize();
    let rotation = Rotation3::from_basis_unchecked(&[x, z.cross(&x), z]);
    let frames: Vec<Pose> = (0..=12)
        .map(|k| Pose::new(rotation, centre + z * (-0.03 + 0.005 * k as f64)))
        .collect();
    let end = *frames.last().expect("frames");
    Instrument {
        centerline: frames,
        radius: 0.5 * geometry.outer_diameter,
        disk_spacing: 0.0,
        world_t_wrist: end,
        wrist_length: 0.0,
        world_t_tip: end,
        jaw_opening: 0.0,
    }
}

/// Where the row is cut: the image-plane direction across the row (`across`, `{ll}`), along
/// the marker axis (`along`), and the position along `across` (m, at the marker's depth,
/// from its centre) below which `fraction` of `visible` (`{ll}` corner positions) lie.
fn cut_of(
    ll_t_wm: &Pose,
    visible: &[nalgebra::Point3<f64>],
    fraction: f64,
) -> (Vector3<f64>, Vector3<f64>, f64) {
    let axis = ll_t_wm.rotation * Vector3::z();
    let mut along = Vector3::new(axis.x, axis.y, 0.0);
    if along.norm() < 1e-6 {
        along = Vector3::x();
    }
    let along = along.normalize();
    let across = Vector3::z().cross(&along);
    let centre = ll_t_wm.translation;
    let mut s: Vec<f64> = visible
        .iter()
        .map(|p| (p.coords - centre).dot(&across))
        .collect();
    s.sort_by(f64::total_cmp);
    let hide = (fraction * s.len() as f64).round() as usize;
    let cut = match (hide, s.len()) {
        (_, 0) | (0, _) => f64::NEG_INFINITY,
        (h, n) if h >= n => s[n - 1] + 1e-3,
        (h, _) => 0.5 * (s[h - 1] + s[h]),
    };
    (across, along, cut)
}

/// The scene's occluder of `shape` hiding the part of the row below `cut` (see [`cut_of`]),
/// for a marker whose origin is at `centre` (`{ll}`).
fn place(
    scene: &mut Scene,
    shape: Shape,
    centre: Vector3<f64>,
    cut: (Vector3<f64>, Vector3<f64>, f64),
) {
    let (across, along, s) = cut;
    if !s.is_finite() {
        return;
    }
    // The point `gap` nearer the lens than the marker on the line of sight through the cut.
    let at_depth = |gap: f64| (centre + across * s) * ((centre.z - gap) / centre.z);
    match shape {
        Shape::Tissue => {
            // A 40 mm flap facing the lens, its edge at the cut, covering the side below it.
            let size = 0.04;
            let gap = 6e-3;
            let edge = at_depth(gap);
            let z = -Vector3::z();
            let rotation = Rotation3::from_basis_unchecked(&[across, z.cross(&across), z]);
            scene.occluders.push(Occluder::TissueFlap {
                world_t_flap: Pose::new(rotation, edge - across * (0.5 * size)),
                size,
            });
        }
        Shape::Cylinder => {
            // The shaft's far edge on the cut: its axis one radius (at its depth) below it.
            let gap = 8e-3;
            let radius = 0.5 * ManipulatorGeometry::default().outer_diameter;
            let axis_at = at_depth(gap) - across * radius;
            scene.instruments.push(straight_shaft(axis_at, along));
        }
        Shape::Needle => {
            // A half circle of 6 mm in a plane facing the lens, 5 mm in front, its apex on the
            // cut and crossing the row there at 45° (the wire hides a corner or two; its
            // bright edges are what the corners must not be confused with).
            let gap = 5e-3;
            let radius = 6e-3;
            let u = (across + along).normalize();
            let v = Vector3::z().cross(&u);
            let centre_of_arc = at_depth(gap) - v * radius;
            let frames: Vec<Pose> = (0..=24)
                .map(|k| {
                    let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * k as f64 / 24.0;
                    let radial = v * a.cos() + u * a.sin();
                    let tangent = -v * a.sin() + u * a.cos();
                    let rotation =
                        Rotation3::from_basis_unchecked(&[radial, tangent.cross(&radial), tangent]);
                    Pose::new(rotation, centre_of_arc + radial * radius)
                })
                .collect();
            scene.needles.push(Needle {
                frames,
                radius: 0.2e-3,
            });
        }
    }
}

/// Whether `estimate` of a marker at `truth` is a wrong reading: more than 2 mm or half a
/// corner step (7.5°) off.
fn is_wrong(estimate: &Pose, truth: &Pose) -> bool {
    let e = pose_error(estimate, truth);
    e.position > 2e-3 || e.orientation > 7.5f64.to_radians()
}

/// The marker's pose in frame `f` of a sequence: it rolls by 0.25° and drifts by 0.03 mm a
/// frame (about 2 mm/s at 60 Hz), from a seeded start.
fn moving_pose(start: &crate::scene::Placement, f: usize) -> Pose {
    let mut p = *start;
    p.roll += (0.25 * f as f64).to_radians();
    p.lateral[0] += 0.03e-3 * f as f64;
    crate::scene::ll_t_wm(&p)
}

/// Run one occlusion sequence of marker `id`.
pub fn run_occlusion(
    bench: &mut Bench,
    spec: &OcclusionSpec,
    id: u32,
    seed: u64,
) -> anyhow::Result<OcclusionResult> {
    let mut rng = seed;
    let depth = spec.depth_mm * 1e-3;
    let start = crate::scene::Placement {
        depth,
        tilt: spec.tilt_deg.to_radians(),
        roll: std::f64::consts::TAU * uniform(&mut rng),
        lateral: [
            (uniform(&mut rng) - 0.5) * 0.2 * depth,
            (uniform(&mut rng) - 0.5) * 0.2 * depth,
        ],
        azimuth: std::f64::consts::TAU * uniform(&mut rng),
    };
    let design = bench.catalog.marker(id)?;
    let mut tracker = Tracker::new(bench.rig.clone(), &[design], TrackerConfig::default())?;
    let (mut hidden, mut pos, mut rot) = (Vec::new(), Vec::new(), Vec::new());
    let (mut identifiable, mut tracked, mut wrong) = (0, 0, 0);
    let mut cut = None;
    let corners = ctwin_assets::geometry::corner_positions();
    for f in 0..CLEAR_FRAMES + spec.frames {
        let truth_pose = moving_pose(&start, f);
        let mut scene = crate::scene::marker_scene(&[(id, truth_pose)]);
        let frame_seed = seed.wrapping_mul(131).wrapping_add(f as u64);
        if f >= CLEAR_FRAMES {
            // The occluder stays where the last clear frame put it; the marker moves on.
            if let Some(cut) = cut {
                let centre = moving_pose(&start, CLEAR_FRAMES - 1).translation;
                place(&mut scene, spec.shape, centre, cut);
            }
        }
        let (left, right, truth) = render(bench, &scene, frame_seed)?;
        let estimate = tracker.track(&left, &right, &[])?.remove(0);
        if f + 1 == CLEAR_FRAMES {
            // Where to cut, from this clear frame's visible corners (left lens).
            let visible: Vec<_> = truth
                .left
                .markers
                .iter()
                .flat_map(|m| m.corners.iter().filter(|c| c.visible()).map(|c| c.index))
                .map(|i| truth_pose.transform_point(&corners[i]))
                .collect();
            cut = Some(cut_of(
                &truth_pose,
                &visible,
                spec.target_pct as f64 / 100.0,
            ));
        }
        if f < CLEAR_FRAMES {
            continue;
        }
        // The share hidden: this frame's visible corners against the same frame without
        // the occluder (by geometry: facing and in view).
        let facing = truth
            .left
            .markers
            .iter()
            .find(|m| m.id == id)
            .map_or(0, |m| {
                m.corners.iter().filter(|c| c.in_view && c.facing).count()
            });
        let (seen_l, units_l) = visible_in(&truth, 0, id);
        let (seen_r, units_r) = visible_in(&truth, 1, id);
        hidden.push(100.0 * facing.saturating_sub(seen_l) as f64 / facing.max(1) as f64);
        let ok = seen_l >= 4 && seen_r >= 4 && units_l >= 1 && units_r >= 1;
        if std::env::var_os("CTWIN_EVAL_DEBUG").is_some() {
            let err = estimate.ll_t_wm.map(|p| pose_error(&p, &truth_pose));
            eprintln!(
                "frame {f}: seen {seen_l}/{seen_r} corners, {units_l}/{units_r} units; {:?} {:?} points {:?} rms {:.2?} std {:.2e} {:.2e} error {:?}",
                estimate.status,
                estimate.loss,
                estimate.points,
                estimate.rms_px,
                estimate.std[0],
                estimate.std[1],
                err.map(|e| (e.position * 1e3, e.orientation.to_degrees()))
            );
        }
        match estimate
            .ll_t_wm
            .filter(|_| estimate.status == TrackStatus::Tracked)
        {
            Some(p) if is_wrong(&p, &truth_pose) => wrong += 1,
            Some(p) => {
                if ok {
                    identifiable += 1;
                    tracked += 1;
                }
                let e = pose_error(&p, &truth_pose);
                pos.push(e.position * 1e3);
                rot.push(e.orientation.to_degrees());
            }
            None => {
                if ok {
                    identifiable += 1;
                }
            }
        }
    }
    Ok(OcclusionResult {
        spec: *spec,
        hidden_pct: [
            hidden.iter().sum::<f64>() / hidden.len().max(1) as f64,
            hidden.iter().cloned().fold(0.0, f64::max),
        ],
        identifiable,
        tracked,
        tracked_rate: if identifiable > 0 {
            tracked as f64 / identifiable as f64
        } else {
            f64::NAN
        },
        wrong,
        position_mm: stats(&pos),
        orientation_deg: stats(&rot),
    })
}

/// Two markers crossing in the image: one passing `separation_mm` in front of the other.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CrossingSpec {
    /// Depth of the near marker (mm).
    pub depth_mm: f64,
    /// How far behind it the other passes (mm).
    pub separation_mm: f64,
    /// Frames of the crossing.
    pub frames: usize,
}

/// What a crossing measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CrossingResult {
    /// The crossing.
    #[serde(flatten)]
    pub spec: CrossingSpec,
    /// Markers in the crossing (near, far).
    pub ids: [u32; 2],
    /// Frames each was tracked.
    pub tracked: [usize; 2],
    /// Frames each was reported `occluded` (behind the other).
    pub occluded: [usize; 2],
    /// Frames each was neither (lost for another reason).
    pub lost: [usize; 2],
    /// Frames a marker was reported where the other one is, or more than 2 mm off.
    pub wrong: usize,
    /// Largest position error of a tracked frame (mm).
    pub max_position_mm: f64,
}

/// The crossings of the sweep.
pub fn crossing_specs(quick: bool) -> Vec<CrossingSpec> {
    let frames = if quick { 24 } else { 48 };
    let mut out = vec![CrossingSpec {
        depth_mm: 55.0,
        separation_mm: 12.0,
        frames,
    }];
    if !quick {
        out.push(CrossingSpec {
            depth_mm: 70.0,
            separation_mm: 20.0,
            frames,
        });
    }
    out
}

/// Run one crossing of markers `ids` (near, far) on straight instruments, the near one
/// moving right to left across the far one moving the other way.
pub fn run_crossing(
    bench: &mut Bench,
    spec: &CrossingSpec,
    ids: [u32; 2],
    seed: u64,
) -> anyhow::Result<CrossingResult> {
    let designs = [bench.catalog.marker(ids[0])?, bench.catalog.marker(ids[1])?];
    let mut tracker = Tracker::new(bench.rig.clone(), &designs, TrackerConfig::default())?;
    let (mut tracked, mut occluded, mut lost, mut wrong) = ([0; 2], [0; 2], [0; 2], 0);
    let mut max_position = 0.0f64;
    for f in 0..spec.frames {
        let s = f as f64 / (spec.frames - 1).max(1) as f64;
        let near_z = spec.depth_mm * 1e-3;
        let far_z = near_z + spec.separation_mm * 1e-3;
        let span = 0.2 * near_z;
        let poses = [
            crate::scene::ll_t_wm(&crate::scene::Placement {
                depth: near_z,
                tilt: 80f64.to_radians(),
                roll: 0.4 + 0.01 * f as f64,
                lateral: [span * (0.5 - s), 0.0015],
                azimuth: 1.4,
            }),
            crate::scene::ll_t_wm(&crate::scene::Placement {
                depth: far_z,
                tilt: 75f64.to_radians(),
                roll: 2.1 - 0.01 * f as f64,
                lateral: [span * (s - 0.5) * far_z / near_z, -0.0015],
                azimuth: 1.7,
            }),
        ];
        let scene = Scene {
            instruments: poses.iter().map(crate::scene::instrument_for).collect(),
            markers: ids
                .iter()
                .zip(&poses)
                .map(|(&id, p)| MarkerInstance { id, world_t_wm: *p })
                .collect(),
            tissue: Some(Tissue::facing_lens(0.16, 0.5)),
            ..Scene::default()
        };
        let (left, right, _) = render(bench, &scene, seed.wrapping_mul(7).wrapping_add(f as u64))?;
        let out = tracker.track(&left, &right, &[])?;
        for (k, e) in out.iter().enumerate() {
            account_crossing(
                e,
                k,
                &poses,
                &mut tracked,
                &mut occluded,
                &mut lost,
                &mut wrong,
                &mut max_position,
            );
        }
    }
    Ok(CrossingResult {
        spec: *spec,
        ids,
        tracked,
        occluded,
        lost,
        wrong,
        max_position_mm: max_position * 1e3,
    })
}

#[allow(clippy::too_many_arguments)] // the crossing's running tallies, updated in one place
fn account_crossing(
    e: &MarkerEstimate,
    k: usize,
    poses: &[Pose; 2],
    tracked: &mut [usize; 2],
    occluded: &mut [usize; 2],
    lost: &mut [usize; 2],
    wrong: &mut usize,
    max_position: &mut f64,
) {
    match e.ll_t_wm.filter(|_| e.status == TrackStatus::Tracked) {
        Some(p) => {
            let own = pose_error(&p, &poses[k]);
            let other = pose_error(&p, &poses[1 - k]);
            if is_wrong(&p, &poses[k]) || other.position < own.position {
                *wrong += 1;
            } else {
                tracked[k] += 1;
                *max_position = max_position.max(own.position);
            }
        }
        None if e.loss == Some(LossReason::Occluded) => occluded[k] += 1,
        None => lost[k] += 1,
    }
}

/// The occlusion sequences' table as markdown.
pub fn occlusion_markdown(results: &[OcclusionResult]) -> String {
    let mut out = String::from(
        "| occluder | target % | hidden % mean / max | identifiable | tracked | wrong | pos. mean / max mm | rot. mean / max ° |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        out.push_str(&format!(
            "| {:?} | {} | {:.0} / {:.0} | {} | {} ({:.0} %) | {} | {:.3} / {:.3} | {:.3} / {:.3} |\n",
            r.spec.shape,
            r.spec.target_pct,
            r.hidden_pct[0],
            r.hidden_pct[1],
            r.identifiable,
            r.tracked,
            100.0 * r.tracked_rate,
            r.wrong,
            r.position_mm[0],
            r.position_mm[2],
            r.orientation_deg[0],
            r.orientation_deg[2],
        ));
    }
    out
}

/// The crossings' table as markdown.
pub fn crossing_markdown(results: &[CrossingResult]) -> String {
    let mut out = String::from(
        "| near mm | behind mm | frames | tracked near / far | occluded near / far | lost near / far | wrong ids | max pos. mm |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        out.push_str(&format!(
            "| {:.0} | {:.0} | {} | {} / {} | {} / {} | {} / {} | {} | {:.3} |\n",
            r.spec.depth_mm,
            r.spec.separation_mm,
            r.spec.frames,
            r.tracked[0],
            r.tracked[1],
            r.occluded[0],
            r.occluded[1],
            r.lost[0],
            r.lost[1],
            r.wrong,
            r.max_position_mm,
        ));
    }
    out
}
