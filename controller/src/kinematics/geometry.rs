use super::Configuration;
use crate::error::KinematicsError;
use serde::{Deserialize, Serialize};

/// Nominal geometry of the manipulator (docs/design.md §3), in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManipulatorGeometry {
    /// Outer diameter of the segments and the stem (m). Used for drawing and collision only.
    pub outer_diameter: f64,
    /// Length L1 of segment 1 (m).
    pub segment1_length: f64,
    /// Length of the rigid link between the end ring of segment 1 and the base ring of
    /// segment 2 (m).
    pub rigid_link_length: f64,
    /// Length L2 of segment 2 (m).
    pub segment2_length: f64,
    /// Distance `l_2e^tip` from the end ring of segment 2 to `{tip}` along `z_2e` (wrist with
    /// marker carrier, then gripper) (m).
    pub tip_offset: f64,
    /// Joint limits.
    pub limits: JointLimits,
}

/// Joint limits of `ψ`. The directions δ1, δ2 are unlimited: they are angles on a circle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointLimits {
    /// Stem rotation range `[min, max]` (rad).
    pub phi: [f64; 2],
    /// Feed range `[min, max]`: the stem's stroke (m).
    pub feed: [f64; 2],
    /// Largest bending angle magnitude |θt| (rad).
    pub theta_max: f64,
}

impl Default for JointLimits {
    /// φ within ±180°, feed within 0–100 mm, |θt| ≤ 120°.
    fn default() -> Self {
        Self {
            phi: [-std::f64::consts::PI, std::f64::consts::PI],
            feed: [0.0, 0.100],
            theta_max: 120f64.to_radians(),
        }
    }
}

impl Default for ManipulatorGeometry {
    /// 8 mm diameter, L1 = 40 mm, rigid link 10 mm, L2 = 25 mm, tip 15 mm beyond `2e`.
    fn default() -> Self {
        Self {
            outer_diameter: 8e-3,
            segment1_length: 40e-3,
            rigid_link_length: 10e-3,
            segment2_length: 25e-3,
            tip_offset: 15e-3,
            limits: JointLimits::default(),
        }
    }
}

impl JointLimits {
    /// Lower and upper bound of each component of `ψ` (±∞ for δ1, δ2).
    pub fn bounds(&self) -> [[f64; 2]; 6] {
        let inf = f64::INFINITY;
        let t = self.theta_max;
        [
            self.phi,
            self.feed,
            [-t, t],
            [-inf, inf],
            [-t, t],
            [-inf, inf],
        ]
    }

    /// Whether `q` lies within the limits.
    pub fn contains(&self, q: &Configuration) -> bool {
        self.bounds()
            .iter()
            .zip(q.as_vector().iter())
            .all(|(b, v)| *v >= b[0] && *v <= b[1])
    }

    /// `q` with every component clamped into the limits.
    pub fn clamp(&self, q: &Configuration) -> Configuration {
        let mut psi = *q.as_vector();
        for (v, b) in psi.iter_mut().zip(self.bounds()) {
            *v = v.clamp(b[0], b[1]);
        }
        Configuration::from_vector(psi)
    }
}

impl ManipulatorGeometry {
    /// Check that lengths are positive and finite and the limits are ordered.
    pub fn validate(&self) -> Result<(), KinematicsError> {
        let lengths = [
            ("outer_diameter", self.outer_diameter),
            ("segment1_length", self.segment1_length),
            ("segment2_length", self.segment2_length),
        ];
        for (name, v) in lengths {
            if !(v.is_finite() && v > 0.0) {
                return Err(KinematicsError::InvalidGeometry(format!(
                    "{name} must be positive and finite, got {v}"
                )));
            }
        }
        for (name, v) in [
            ("rigid_link_length", self.rigid_link_length),
            ("tip_offset", self.tip_offset),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(KinematicsError::InvalidGeometry(format!(
                    "{name} must be non-negative and finite, got {v}"
                )));
            }
        }
        let l = &self.limits;
        let ordered = |r: [f64; 2]| r[0].is_finite() && r[1].is_finite() && r[0] <= r[1];
        if !(ordered(l.phi) && ordered(l.feed) && l.theta_max.is_finite() && l.theta_max > 0.0) {
            return Err(KinematicsError::InvalidGeometry(format!(
                "joint limits must be finite and ordered, got {l:?}"
            )));
        }
        Ok(())
    }
}
