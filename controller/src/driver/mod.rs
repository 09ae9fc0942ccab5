//! Driver traits: the only way the controller talks to a robot and its camera (docs/design.md §9).
//!
//! Named after the CRTK conventions used by the dVRK: `measured_js` (measured joint state),
//! `servo_jp` (joint position set-point), `servo_jv` (joint velocity set-point), the
//! optional `measured_cp` (measured Cartesian pose) and the gripper's `jaw/measured_js` and
//! `jaw/servo_jp`. The simulator and renderer implement them
//! in `ctwin-twin`; a hardware transport or a recorded MCAP can replace them without a
//! change to the controller.

mod memory;
mod raycast;
mod traits;

pub use memory::{InMemoryManipulator, InMemoryStereoSource, check_position_command};
pub use raycast::RayCastCamera;
pub use traits::{
    JawState, JointState, ManipulatorDriver, StereoFrame, StereoFrameSource, Timestamp,
};
