//! A serial chain of rods and rigid bodies, clamped at a base frame: the data of a shooting
//! problem (what is loaded where), independent of how it is solved.

use super::material::{ConstitutiveModel, Stiffness, positive};
use crate::SimError;
use ctwin_geometry::Pose;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// A piece of piecewise-constant intrinsic curvature: `u*` (body frame, 1/m) holds from the
/// end of the previous piece (or 0) until arc length `until` (m). Past the last piece u* = 0.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurvaturePiece {
    /// Arc length where the piece ends (m).
    pub until: f64,
    /// Intrinsic curvature in the body frame (1/m).
    pub u: Vector3<f64>,
}

/// A force and a moment, world frame (N, N m).
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    /// Force (N).
    pub force: Vector3<f64>,
    /// Moment (N m).
    pub moment: Vector3<f64>,
}

impl Wrench {
    /// The weight of `mass` (kg) under `gravity` (m/s²).
    pub fn weight(mass: f64, gravity: &Vector3<f64>) -> Self {
        Self {
            force: gravity * mass,
            moment: Vector3::zeros(),
        }
    }

    fn is_finite(&self) -> bool {
        self.force
            .iter()
            .chain(self.moment.iter())
            .all(|v| v.is_finite())
    }
}

/// A concentrated load on a rod at arc length `s` (m), world frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointLoad {
    /// Where along the rod (m), 0 < s ≤ length.
    pub s: f64,
    /// The load.
    pub wrench: Wrench,
}

/// An elastic rod of the chain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rod {
    /// Reference length (m).
    pub length: f64,
    /// Constitutive model.
    pub model: ConstitutiveModel,
    /// Section stiffness.
    pub stiffness: Stiffness,
    /// Mass per unit length (kg/m); its weight is the distributed load.
    pub mass_per_length: f64,
    /// Intrinsic curvature `u*(s)`, piecewise constant.
    pub curvature: Vec<CurvaturePiece>,
    /// Concentrated loads along the rod.
    pub point_loads: Vec<PointLoad>,
}

/// A rigid body of the chain between two joints: the rigid link, the wrist.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RigidBody {
    /// Pose of the distal joint in the proximal joint's frame (m).
    pub offset: Pose,
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the proximal joint's frame (m).
    pub centre_of_mass: Vector3<f64>,
}

/// One element of the chain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Element {
    /// An elastic rod.
    Rod(Rod),
    /// A rigid body.
    Rigid(RigidBody),
}

/// A chain clamped at `base`, loaded by gravity, point loads and a wrench at its free end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Chain {
    /// The clamp: pose of the first element's proximal end in the world (the rod tangent is
    /// the base's z axis).
    pub base: Pose,
    /// Elements from the base out.
    pub elements: Vec<Element>,
    /// Gravity in the world frame (m/s²).
    pub gravity: Vector3<f64>,
    /// External wrench at the free end, world frame, moment about the end point.
    pub tip_load: Wrench,
}

impl Rod {
    /// A straight, unloaded rod.
    pub fn straight(length: f64, model: ConstitutiveModel, stiffness: Stiffness) -> Self {
        Self {
            length,
            model,
            stiffness,
            mass_per_length: 0.0,
            curvature: Vec::new(),
            point_loads: Vec::new(),
        }
    }

    /// A rod bent into a circular arc: constant `u*` over its whole length.
    pub fn arc(
        length: f64,
        model: ConstitutiveModel,
        stiffness: Stiffness,
        u: Vector3<f64>,
    ) -> Self {
        let mut rod = Self::straight(length, model, stiffness);
        rod.curvature.push(CurvaturePiece { until: length, u });
        rod
    }

    /// Validate lengths, stiffness, curvature pieces and loads.
    pub fn validate(&self) -> Result<(), SimError> {
        positive("rod length", self.length)?;
        self.stiffness.validate()?;
        if !(self.mass_per_length.is_finite() && self.mass_per_length >= 0.0) {
            return Err(SimError::InvalidInput(format!(
                "mass per length must be non-negative and finite, got {}",
                self.mass_per_length
            )));
        }
        let mut previous = 0.0;
        for (i, piece) in self.curvature.iter().enumerate() {
            if !(piece.until.is_finite()
                && piece.until > previous
                && piece.until <= self.length * (1.0 + 1e-12))
            {
                return Err(SimError::InvalidInput(format!(
                    "curvature piece {i} must end after {previous} m and within the rod length {} m, got {}",
                    self.length, piece.until
                )));
            }
            if !piece.u.iter().all(|v| v.is_finite()) {
                return Err(SimError::InvalidInput(format!(
                    "curvature piece {i} is not finite"
                )));
            }
            previous = piece.until;
        }
        for (i, load) in self.point_loads.iter().enumerate() {
            if !(load.s.is_finite()
                && load.s > 0.0
                && load.s <= self.length
                && load.wrench.is_finite())
            {
                return Err(SimError::InvalidInput(format!(
                    "point load {i} must lie in (0, {}] m with finite force and moment",
                    self.length
                )));
            }
        }
        Ok(())
    }
}

impl Chain {
    /// Validate every element and the loads.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.elements.is_empty() {
            return Err(SimError::InvalidInput("the chain has no elements".into()));
        }
        if !self.base.is_finite() {
            return Err(SimError::InvalidInput("base pose is not finite".into()));
        }
        if !self.gravity.iter().all(|v| v.is_finite()) || !self.tip_load.is_finite() {
            return Err(SimError::InvalidInput(
                "gravity and tip load must be finite".into(),
            ));
        }
        for element in &self.elements {
            match element {
                Element::Rod(rod) => rod.validate()?,
                Element::Rigid(body) => {
                    if !(body.offset.is_finite()
                        && body.mass.is_finite()
                        && body.mass >= 0.0
                        && body.centre_of_mass.iter().all(|v| v.is_finite()))
                    {
                        return Err(SimError::InvalidInput(
                            "rigid body needs a finite offset, centre of mass and a non-negative mass".into(),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Total external force on the chain (N): weights, point loads and the tip force. It is
    /// the internal force at the base whatever the shape, since all loads are world-fixed.
    pub fn total_force(&self) -> Vector3<f64> {
        let mut total = self.tip_load.force;
        for element in &self.elements {
            match element {
                Element::Rod(rod) => {
                    total += self.gravity * (rod.mass_per_length * rod.length);
                    for load in &rod.point_loads {
                        total += load.wrench.force;
                    }
                }
                Element::Rigid(body) => total += self.gravity * body.mass,
            }
        }
        total
    }

    /// Sum of element lengths (rod lengths and rigid offsets) (m).
    pub fn reach(&self) -> f64 {
        self.elements
            .iter()
            .map(|e| match e {
                Element::Rod(rod) => rod.length,
                Element::Rigid(body) => body.offset.translation.norm(),
            })
            .sum()
    }
}
