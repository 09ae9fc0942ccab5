//! Statics of Cosserat and Kirchhoff rods, and of chains of rods and rigid bodies, by
//! shooting (Rucker & Webster 2011; Till & Rucker's formulation with its globals removed).

mod chain;
pub mod dual;
mod material;
pub mod ode;
mod options;
mod plan;
mod shape_record;
mod shooting;
pub mod spec;

pub use chain::{Chain, CurvaturePiece, Element, PointLoad, RigidBody, Rod, Wrench};
pub use material::{ConstitutiveModel, Stiffness};
pub use options::SolverOptions;
pub use shooting::{Solution, WarmStart, solve};

#[cfg(test)]
mod validation;
