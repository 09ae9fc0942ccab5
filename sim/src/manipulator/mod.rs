//! The simulated continuum manipulator: base stem (rotation φ, feed d, optional compliance),
//! segment 1 rod, rigid link, segment 2 rod, rigid wrist with marker carrier and gripper,
//! under gravity set by the mounting and a tip load; actuated through transmission gain,
//! bending-plane offsets and backlash. See [`params`] for the defaults and their reasons.

mod arm;
mod driver;
mod hysteresis;
pub mod params;

pub use arm::{Actuation, ActuatorState, ArmLoad, ArmSim, ArmState};
pub use driver::{SimulatedArm, SimulatedJaw};
pub use hysteresis::Backlash;
pub use params::{
    ArmParameters, BacklashWidths, Mismatch, StemCompliance, reference_configuration,
};

#[cfg(test)]
mod tests;
