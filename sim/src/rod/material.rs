//! Cross-section stiffness of a rod and the two constitutive models.

use crate::SimError;
use serde::{Deserialize, Serialize};

/// How the rod resists deformation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConstitutiveModel {
    /// Inextensible and unshearable: `v = e3`, `m = R K_bt (u − u*)`.
    Kirchhoff,
    /// Shear and extension too: `n = R K_se (v − e3)` with `K_se = diag(GA, GA, EA)`.
    Cosserat,
}

/// Stiffness of a cross-section in its body frame: `K_bt = diag(EI_x, EI_y, GJ)` (N m²) and
/// `K_se = diag(GA, GA, EA)` (N).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stiffness {
    /// Bending stiffness about body x and y (N m²).
    pub bending: [f64; 2],
    /// Torsional stiffness GJ (N m²).
    pub torsion: f64,
    /// Shear stiffness GA, both directions (N); only the Cosserat model uses it.
    pub shear: f64,
    /// Axial stiffness EA (N); only the Cosserat model uses it.
    pub axial: f64,
}

impl Stiffness {
    /// A solid circular section of `radius` (m) of an isotropic material with Young's modulus
    /// `youngs_modulus` (Pa) and Poisson ratio `poisson_ratio`: `G = E / (2(1 + ν))`,
    /// `I = π r⁴ / 4`, `J = 2I`, `A = π r²`. (Shear correction factor taken as 1.)
    pub fn solid_circle(
        radius: f64,
        youngs_modulus: f64,
        poisson_ratio: f64,
    ) -> Result<Self, SimError> {
        positive("radius", radius)?;
        positive("youngs_modulus", youngs_modulus)?;
        if !(poisson_ratio.is_finite() && poisson_ratio > -1.0 && poisson_ratio < 0.5) {
            return Err(SimError::InvalidInput(format!(
                "poisson_ratio must lie in (-1, 0.5), got {poisson_ratio}"
            )));
        }
        let shear_modulus = youngs_modulus / (2.0 * (1.0 + poisson_ratio));
        let area = std::f64::consts::PI * radius * radius;
        let second_moment = area * radius * radius / 4.0;
        Ok(Self {
            bending: [youngs_modulus * second_moment; 2],
            torsion: shear_modulus * 2.0 * second_moment,
            shear: shear_modulus * area,
            axial: youngs_modulus * area,
        })
    }

    /// The same section with an effective bending and torsional stiffness, e.g. of a bundle of
    /// backbones that bend about their own axes (N m²).
    pub fn with_effective(mut self, bending: f64, torsion: f64) -> Result<Self, SimError> {
        positive("effective bending stiffness", bending)?;
        positive("effective torsional stiffness", torsion)?;
        self.bending = [bending; 2];
        self.torsion = torsion;
        Ok(self)
    }

    /// Check that every entry is positive and finite.
    pub fn validate(&self) -> Result<(), SimError> {
        positive("bending stiffness", self.bending[0])?;
        positive("bending stiffness", self.bending[1])?;
        positive("torsional stiffness", self.torsion)?;
        positive("shear stiffness", self.shear)?;
        positive("axial stiffness", self.axial)
    }
}

/// `Ok` if `value` is positive and finite, else an error naming it.
pub(crate) fn positive(name: &str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SimError::InvalidInput(format!(
            "{name} must be positive and finite, got {value}"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nitinol_wire_figures() {
        // 1 mm NiTi wire: EI = 60e9 · π (0.5e-3)⁴ / 4 = 2.945e-3 N m².
        let s = Stiffness::solid_circle(0.5e-3, 60e9, 0.3).unwrap();
        assert!(
            (s.bending[0] - 60e9 * std::f64::consts::PI * 0.5e-3f64.powi(4) / 4.0).abs() < 1e-15
        );
        assert!((s.torsion / s.bending[0] - 2.0 / 2.6).abs() < 1e-12);
        assert!(Stiffness::solid_circle(-1.0, 1.0, 0.3).is_err());
        assert!(Stiffness::solid_circle(1.0, f64::NAN, 0.3).is_err());
        assert!(Stiffness::solid_circle(1.0, 1.0, 0.5).is_err());
    }
}
