//! One campaign run's scenario: the base scenario with what its `[randomize]` declares drawn
//! afresh, from a stream seeded by the scenario's seed and the run's index alone, so that run
//! `i` is the same run whichever machine, shard or thread runs it.

use crate::runner::scenario::{Randomize, Scenario};
use ctwin_controller::Pose;
use ctwin_controller::camera::{CameraModel, Intrinsics, StereoRig};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, seedable from any integer, the same numbers on
/// every platform.
#[derive(Clone, Debug)]
pub struct Stream(u64);

impl Stream {
    /// The stream of run `run` of a scenario seeded `seed`.
    pub fn for_run(seed: u64, run: u64) -> Self {
        let mut s = Self(seed ^ 0x6a09_e667_f3bc_c909);
        let a = s.next_u64();
        Self(a ^ run.wrapping_mul(0x9e37_79b9_7f4a_7c15))
    }

    /// The next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi].
    pub fn uniform(&mut self, [lo, hi]: [f64; 2]) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = 1.0 - self.unit();
        let v = self.unit();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// Uniform below `n` (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.unit() * n as f64) as usize).min(n - 1)
    }
}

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
    Ok((s, drawn))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_stream_depends_on_seed_and_index_only() {
        let a: Vec<u64> = (0..4).map(|_| Stream::for_run(1, 7).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(
            Stream::for_run(1, 7).next_u64(),
            Stream::for_run(1, 8).next_u64()
        );
        assert_ne!(
            Stream::for_run(1, 7).next_u64(),
            Stream::for_run(2, 7).next_u64()
        );
    }

    #[test]
    fn uniform_and_normal_draws_have_their_moments() {
        let mut s = Stream::for_run(3, 0);
        let n = 20_000;
        let u: Vec<f64> = (0..n).map(|_| s.uniform([2.0, 4.0])).collect();
        assert!(u.iter().all(|v| (2.0..=4.0).contains(v)));
        let mean = u.iter().sum::<f64>() / n as f64;
        assert!((mean - 3.0).abs() < 0.02, "{mean}");
        let g: Vec<f64> = (0..n).map(|_| s.normal()).collect();
        let m = g.iter().sum::<f64>() / n as f64;
        let var = g.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n as f64;
        assert!(m.abs() < 0.03 && (var - 1.0).abs() < 0.04, "{m} {var}");
    }
}
