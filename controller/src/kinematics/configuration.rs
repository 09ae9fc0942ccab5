use crate::error::KinematicsError;
use nalgebra::Vector6;
use serde::{Deserialize, Serialize};

/// The configuration `ψ = [φ, d, θ1, δ1, θ2, δ2]` (paper eq. 5): stem rotation about `z_tc`
/// (rad), feed along `z_tc` (m), bending angle and bending-plane direction of segment 1 and 2
/// (rad). Stored in the paper's order so that Jacobian columns line up with it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Configuration {
    psi: Vector6<f64>,
}

/// A configuration rate `ψ̇` (rad/s and m/s, in the order of [`Configuration`]).
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct ConfigurationRate(pub Vector6<f64>);

impl Configuration {
    /// From named components (rad, m).
    pub fn new(phi: f64, feed: f64, theta1: f64, delta1: f64, theta2: f64, delta2: f64) -> Self {
        Self {
            psi: Vector6::new(phi, feed, theta1, delta1, theta2, delta2),
        }
    }

    /// The default IK start: φ = 0, d = 50 mm, both segments bent 30° in opposite directions
    /// (δ1 = 0, δ2 = 180°), an S-curve in the middle of the workspace away from the straight
    /// singularity and the limits.
    pub fn default_start() -> Self {
        let bend = std::f64::consts::FRAC_PI_6;
        Self::new(0.0, 0.05, bend, 0.0, bend, std::f64::consts::PI)
    }

    /// From the vector `ψ`.
    pub fn from_vector(psi: Vector6<f64>) -> Self {
        Self { psi }
    }

    /// From the vector `ψ`, refusing NaN and infinities (the boundary check for outside data).
    pub fn try_from_vector(psi: Vector6<f64>) -> Result<Self, KinematicsError> {
        if psi.iter().all(|v| v.is_finite()) {
            Ok(Self { psi })
        } else {
            Err(KinematicsError::NonFinite {
                what: "configuration",
            })
        }
    }

    /// The vector `ψ`.
    pub fn as_vector(&self) -> &Vector6<f64> {
        &self.psi
    }

    /// Stem rotation φ about `z_tc` (rad).
    pub fn phi(&self) -> f64 {
        self.psi[0]
    }
    /// Feed d along `z_tc` (m).
    pub fn feed(&self) -> f64 {
        self.psi[1]
    }
    /// Bending angle θ1 of segment 1 (rad).
    pub fn theta1(&self) -> f64 {
        self.psi[2]
    }
    /// Bending-plane direction δ1 of segment 1 (rad).
    pub fn delta1(&self) -> f64 {
        self.psi[3]
    }
    /// Bending angle θ2 of segment 2 (rad).
    pub fn theta2(&self) -> f64 {
        self.psi[4]
    }
    /// Bending-plane direction δ2 of segment 2 (rad).
    pub fn delta2(&self) -> f64 {
        self.psi[5]
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.psi.iter().all(|v| v.is_finite())
    }

    /// The same configuration with the direction angles δ1, δ2 wrapped to (−π, π].
    pub fn with_wrapped_directions(&self) -> Self {
        let mut psi = self.psi;
        for i in [3, 5] {
            psi[i] = wrap_angle(psi[i]);
        }
        Self { psi }
    }
}

/// An angle wrapped to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI { w + 2.0 * PI } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_the_half_open_interval() {
        use std::f64::consts::PI;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-15);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn non_finite_is_refused() {
        let mut v = Vector6::zeros();
        assert!(Configuration::try_from_vector(v).is_ok());
        v[4] = f64::NAN;
        assert!(Configuration::try_from_vector(v).is_err());
    }
}
