//! One campaign run's scenario: the base scenario with what its `[randomize]` declares drawn
//! afresh, from a stream seeded by the scenario's seed and the run's index alone, so that run
//! `i` is the same run whichever machine, shard or thread runs it.

use crate::scenario::{Randomize, Scenario};
use crate::seeded::Stream;
use crate::spec::SutureDraw;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::{CameraModel, Intrinsics, StereoRig};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// What a run drew (file units, for the run's summary).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Drawn {
    /// The sensor-noise seed.
    pub seed: u64,
    /// Each arm's tip load (g).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub load_g: Option<Vec<f64>>,
    /// The mismatch scale.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mismatch_scale: Option<f64>,
    /// Each arm's registration error (mm, and rotation vector in degrees).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub registration_mm_deg: Option<Vec<[f64; 6]>>,
    /// The tracker calibration's error per lens (fx, fy, cx, cy; px).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration_px: Option<[[f64; 4]; 2]>,
    /// The light scale.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub light_scale: Option<f64>,
    /// The noise scale.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_scale: Option<f64>,
    /// The defocus blur (px).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub blur_px: Option<f64>,
    /// Each arm's marker.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub marker_ids: Option<Vec<u32>>,
    /// The occlusion's start (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub occlusion_start_s: Option<f64>,
    /// The suture's grape and needle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub suture: Option<SutureDrawn>,
}

/// What a suture run drew (mm, degrees).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SutureDrawn {
    /// The grape's offset from the file's place (mm).
    pub phantom_offset_mm: [f64; 3],
    /// The grape's radius (mm).
    pub phantom_radius_mm: f64,
    /// The needle's radius (mm).
    pub needle_radius_mm: f64,
    /// Its wire (mm).
    pub needle_wire_mm: f64,
    /// Each grasp's move along the arc (degrees).
    pub grasp_offset_deg: [f64; 2],
}

/// A lens whose intrinsics are off by `d` (fx, fy, cx, cy; px).
fn perturbed(lens: &CameraModel, d: [f64; 4]) -> anyhow::Result<CameraModel> {
    let k = &lens.intrinsics;
    Ok(CameraModel::new(
        lens.width,
        lens.height,
        Intrinsics {
            fx: k.fx + d[0],
            fy: k.fy + d[1],
            cx: k.cx + d[2],
            cy: k.cy + d[3],
            skew: k.skew,
        },
        lens.distortion,
    )?)
}

/// Run `run` of a campaign over `base`: the scenario with `randomize`'s draws applied.
pub fn draw(base: &Scenario, randomize: &Randomize, run: u64) -> anyhow::Result<(Scenario, Drawn)> {
    let mut rng = Stream::for_run(base.seed, run);
    let mut s = base.clone();
    let mut drawn = Drawn::default();
    // Always draw in the same order, used or not, so adding a key to [randomize] does not
    // reshuffle the others' draws.
    let seed = rng.next_u64();
    if randomize.seed {
        s.seed = seed;
    }
    drawn.seed = s.seed;
    if let Some(range) = randomize.load_kg {
        let loads: Vec<f64> = s.arms.iter().map(|_| rng.uniform(range)).collect();
        for (a, load) in s.arms.iter_mut().zip(&loads) {
            a.load_kg = *load;
        }
        drawn.load_g = Some(loads.iter().map(|l| l * 1e3).collect());
    }
    if let Some(range) = randomize.mismatch_scale {
        let k = rng.uniform(range);
        for a in &mut s.arms {
            let m = &mut a.params.mismatch;
            m.theta_gain = m.theta_gain.map(|g| 1.0 + k * (g - 1.0));
            m.delta_offset = m.delta_offset.map(|d| k * d);
            m.backlash.phi *= k;
            m.backlash.feed *= k;
            m.backlash.bending = m.backlash.bending.map(|b| k * b);
        }
        drawn.mismatch_scale = Some(k);
    }
    if randomize.registration_m.is_some() || randomize.registration_rad.is_some() {
        let (sp, sr) = (
            randomize.registration_m.unwrap_or(0.0),
            randomize.registration_rad.unwrap_or(0.0),
        );
        let mut each = Vec::new();
        for a in &mut s.arms {
            let t = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * sp;
            let r = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * sr;
            a.params.mismatch.registration = Pose::from_rpy(r.x, r.y, r.z, t);
            each.push([
                t.x * 1e3,
                t.y * 1e3,
                t.z * 1e3,
                r.x.to_degrees(),
                r.y.to_degrees(),
                r.z.to_degrees(),
            ]);
        }
        drawn.registration_mm_deg = Some(each);
    }
    if let Some(sigma) = randomize.calibration_px {
        let mut d = [[0.0; 4]; 2];
        for lens in &mut d {
            for v in lens.iter_mut() {
                *v = rng.normal() * sigma;
            }
        }
        let rig = &s.tracker_rig;
        s.tracker_rig = StereoRig::new(
            perturbed(&rig.left, d[0])?,
            perturbed(&rig.right, d[1])?,
            rig.ll_t_rl,
        )?;
        drawn.calibration_px = Some(d);
    }
    if let Some(range) = randomize.light_scale {
        let k = rng.uniform(range);
        s.render.light.power *= k as f32;
        drawn.light_scale = Some(k);
    }
    if let Some(range) = randomize.noise_scale {
        let k = rng.uniform(range);
        s.render.sensor.read_noise *= k as f32;
        s.render.sensor.shot_noise *= k as f32;
        drawn.noise_scale = Some(k);
    }
    if let Some(range) = randomize.blur_px {
        let b = rng.uniform(range);
        s.render.sensor.defocus_px = b as f32;
        drawn.blur_px = Some(b);
    }
    if let Some(ids) = &randomize.marker_ids {
        // Distinct ids per arm: a partial Fisher–Yates shuffle.
        let mut pool = ids.clone();
        let mut chosen = Vec::new();
        for a in &mut s.arms {
            let k = rng.below(pool.len());
            a.marker_id = pool.swap_remove(k);
            chosen.push(a.marker_id);
        }
        drawn.marker_ids = Some(chosen);
    }
    if let (Some(range), Some(o)) = (randomize.occlusion_start, s.occlusion.as_mut()) {
        let length = o.end - o.start;
        o.start = rng.uniform(range);
        o.end = o.start + length;
        drawn.occlusion_start_s = Some(o.start);
    }
    if let (Some(r), Some(suture)) = (&randomize.suture, s.suture.clone()) {
        let p = &suture.physics;
        let mut within = |w: Option<f64>| w.map_or(0.0, |w| rng.uniform([-w, w]));
        let phantom_offset = Vector3::new(
            within(r.phantom_offset),
            within(r.phantom_offset),
            within(r.phantom_offset),
        );
        let grasp_offset = [within(r.grasp_offset), within(r.grasp_offset)];
        let mut pick = |range: Option<[f64; 2]>, kept: f64| range.map_or(kept, |r| rng.uniform(r));
        let d = SutureDraw {
            phantom_offset,
            phantom_radius: pick(r.phantom_radius, p.phantom.radius),
            needle_radius: pick(r.needle_radius, p.needle.radius),
            wire_diameter: pick(r.needle_wire, p.needle.wire_diameter),
            grasp_offset,
        };
        let redrawn = suture.redrawn(&d)?;
        let task = ctwin_controller::task::SutureTask::new(redrawn.plan)
            .ok_or_else(|| anyhow::anyhow!("the drawn needle cannot join entry and exit"))?;
        // Each arm waits where the task starts it, in its own trocar frame.
        for (k, arm) in s.arms.iter_mut().enumerate() {
            let world_t_tip = redrawn.world_t_ph() * redrawn.home(&task, k);
            arm.path = crate::scenario::PathKind::Hold {
                target: arm.params.world_t_tc.inverse() * world_t_tip,
                duration: redrawn.duration,
            };
        }
        s.suture = Some(redrawn);
        drawn.suture = Some(SutureDrawn {
            phantom_offset_mm: (d.phantom_offset * 1e3).into(),
            phantom_radius_mm: d.phantom_radius * 1e3,
            needle_radius_mm: d.needle_radius * 1e3,
            needle_wire_mm: d.wire_diameter * 1e3,
            grasp_offset_deg: d.grasp_offset.map(f64::to_degrees),
        });
    }
    Ok((s, drawn))
}
