//! Task state machines that run on the robot beside the control cycle: the paper's dual-arm
//! suture (§V.C). They read the arms through what the cycle estimates and command goals, jaws
//! and the operation transition; they know nothing of the simulator.

pub mod needle;
pub mod suture;

pub use needle::NeedleGeometry;
pub use suture::{
    ArmView, SutureCommand, SutureFailure, SuturePhase, SuturePlan, SutureTask, entry_pose,
};
