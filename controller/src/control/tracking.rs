//! The `tracking` law's memory: a Kalman filter on the offset between vision and the nominal
//! kinematics (the cycle's joint history gives the configuration at each frame's stamp).
//!
//! Why an offset: under a load the nominal model is millimetres off, but smoothly so — the
//! sag changes with the configuration, slowly against a 60 Hz loop. Vision measures it once a
//! frame, with noise; the nominal model moves with the measured joints at once and without
//! noise. `kinematics(q_now) ⊕ offset` is then a pose for *now* (the frame's latency
//! compensated by the joints measured since), less noisy than any one frame, and one that
//! predicted frames and the open-loop hand-over can go on using.

use super::TrackingConfig;
use crate::kinematics::pose_error;
use ctwin_geometry::Pose;
use ctwin_geometry::pose::exp_so3;
use nalgebra::{Vector3, Vector6};

/// The vision − kinematics offset `[p_v − p_k; log(R_v R_kᵀ)]` in `{tc}` (m, rad), one
/// scalar Kalman filter per axis with a random-walk model: each axis is measured directly, and
/// the axes of a tracker's pose are nearly independent at this scale.
#[derive(Clone, Debug)]
pub(super) struct OffsetFilter {
    state: Option<OffsetState>,
}

#[derive(Clone, Copy, Debug)]
struct OffsetState {
    offset: Vector6<f64>,
    variance: Vector6<f64>,
    time: f64,
}

impl OffsetFilter {
    pub(super) fn new() -> Self {
        Self { state: None }
    }

    /// The offset, once vision has measured it.
    pub(super) fn offset(&self) -> Option<Vector6<f64>> {
        self.state.map(|s| s.offset)
    }

    /// Take in the vision pose `vision` seen while the nominal kinematics said `kinematic`,
    /// at `time` (s), with the tracker's standard deviations `std` (m, rad).
    pub(super) fn measure(
        &mut self,
        config: &TrackingConfig,
        time: f64,
        vision: &Pose,
        kinematic: &Pose,
        std: [f64; 2],
    ) {
        let z = pose_error(vision, kinematic);
        let r = |k: usize| std[k / 3].powi(2);
        let state = match self.state {
            None => OffsetState {
                offset: z,
                variance: Vector6::from_fn(|k, _| r(k)),
                time,
            },
            Some(mut s) => {
                let elapsed = (time - s.time).max(0.0);
                for k in 0..6 {
                    let q = config.offset_walk[k / 3].powi(2) * elapsed;
                    let p = s.variance[k] + q;
                    let gain = p / (p + r(k));
                    s.offset[k] += gain * (z[k] - s.offset[k]);
                    s.variance[k] = (1.0 - gain) * p;
                }
                s.time = time;
                s
            }
        };
        self.state = Some(state);
    }

    /// `kinematic` corrected by the offset: where the tip is when the model says `kinematic`
    /// (the pose unchanged while no offset is known).
    #[cfg(test)]
    pub(super) fn apply(&self, kinematic: &Pose) -> Pose {
        match self.offset() {
            Some(o) => apply_offset(&o, kinematic),
            None => *kinematic,
        }
    }

    /// The inverse of [`apply`](Self::apply): the pose the nominal model must reach for the
    /// tip to be at `wanted`.
    pub(super) fn remove(&self, wanted: &Pose) -> Pose {
        match self.offset() {
            Some(o) => Pose::new(
                exp_so3(&Vector3::new(-o[3], -o[4], -o[5])) * wanted.rotation,
                wanted.translation - Vector3::new(o[0], o[1], o[2]),
            ),
            None => *wanted,
        }
    }
}

/// `kinematic` corrected by the vision − kinematics offset `o` (`[Δp; log(R_v R_kᵀ)]` in
/// `{tc}`).
pub(super) fn apply_offset(o: &Vector6<f64>, kinematic: &Pose) -> Pose {
    Pose::new(
        exp_so3(&Vector3::new(o[3], o[4], o[5])) * kinematic.rotation,
        kinematic.translation + Vector3::new(o[0], o[1], o[2]),
    )
}

/// `pose` moved on by the twist `velocity` (`[v; ω]` in `{tc}`, m/s and rad/s) for `ahead`
/// seconds.
pub(super) fn ahead_of(pose: &Pose, velocity: &Vector6<f64>, ahead: f64) -> Pose {
    Pose::new(
        exp_so3(&(Vector3::new(velocity[3], velocity[4], velocity[5]) * ahead)) * pose.rotation,
        pose.translation + Vector3::new(velocity[0], velocity[1], velocity[2]) * ahead,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_offset_filter_averages_noise_and_apply_undoes_remove() {
        // A slowly wandering offset (0.1 mm a √s) against 0.1 mm of vision noise: the
        // filter averages over many frames. (The default walk, 2 mm a √s, follows a sag that
        // changes with the configuration and weighs each frame more.)
        let config = TrackingConfig {
            offset_walk: [0.1e-3, 0.1f64.to_radians()],
            ..TrackingConfig::default()
        };
        let kinematic = Pose::from_rpy(0.3, -0.2, 0.1, Vector3::new(0.01, 0.02, 0.1));
        let truth = Pose::new(
            exp_so3(&Vector3::new(0.0, 0.02, 0.0)) * kinematic.rotation,
            kinematic.translation + Vector3::new(3e-3, -2e-3, 1e-3),
        );
        let mut f = OffsetFilter::new();
        // Alternating ±0.2 mm of noise on x: the filter's estimate settles far closer.
        for k in 0..600 {
            let noise = if k % 2 == 0 { 0.2e-3 } else { -0.2e-3 };
            let seen = Pose::new(
                truth.rotation,
                truth.translation + Vector3::new(noise, 0.0, 0.0),
            );
            f.measure(&config, k as f64 / 60.0, &seen, &kinematic, [0.1e-3, 0.005]);
        }
        let corrected = f.apply(&kinematic);
        let e = pose_error(&truth, &corrected);
        assert!(e.fixed_rows::<3>(0).norm() < 0.05e-3, "{e}");
        assert!(e.fixed_rows::<3>(3).norm() < 1e-6, "{e}");
        let back = f.apply(&f.remove(&truth));
        assert!(pose_error(&truth, &back).norm() < 1e-12);
        // With the default walk a 1 mm step of the offset is learnt within a few frames.
        let config = TrackingConfig::default();
        let mut f = OffsetFilter::new();
        f.measure(&config, 0.0, &kinematic, &kinematic, [0.1e-3, 0.005]);
        let stepped = Pose::new(
            kinematic.rotation,
            kinematic.translation + Vector3::x() * 1e-3,
        );
        for k in 1..=3 {
            f.measure(
                &config,
                k as f64 / 60.0,
                &stepped,
                &kinematic,
                [0.1e-3, 0.005],
            );
        }
        assert!(
            (f.offset().unwrap()[0] - 1e-3).abs() < 0.05e-3,
            "{}",
            f.offset().unwrap()
        );
    }

    #[test]
    fn a_pose_moved_ahead_follows_its_twist() {
        let p = Pose::from_rpy(0.0, 0.0, 0.0, Vector3::new(0.0, 0.0, 0.1));
        let v = Vector6::new(0.01, 0.0, 0.0, 0.0, 0.0, 1.0);
        let a = ahead_of(&p, &v, 0.5);
        assert!((a.translation.x - 0.005).abs() < 1e-15);
        assert!((pose_error(&a, &p)[5] - 0.5).abs() < 1e-12);
    }
}
