//! The transport between ctwin's control cycle and a robot process: Zenoh, with the key
//! expressions, liveliness tokens and attachments of ROS 2's Zenoh middleware (rmw_zenoh,
//! ROS 2 Jazzy), CDR-encoded standard messages, and CRTK topic names. See `hil/README.md`
//! for the keys, types and hashes.
//!
//! - [`RobotServer`](server::RobotServer) serves a robot process (any
//!   [`RobotProcess`](server::RobotProcess): the twin, or a hardware driver) with robot-side
//!   safety: a watchdog, limits, a clean `DISABLED` on shutdown;
//! - [`RobotClient`](client::RobotClient) gives the controller a
//!   [`ManipulatorDriver`](ctwin_controller::driver::ManipulatorDriver) per arm and a
//!   [`StereoFrameSource`](ctwin_controller::driver::StereoFrameSource) over the transport.
//!
//! This crate depends on `ctwin-controller` only: the robot side must not pull in the twin.

pub mod cdr;
pub mod client;
pub mod convert;
pub mod encoding;
mod error;
pub mod keys;
pub mod layout;
pub mod memory;
pub mod msgs;
pub mod node;
pub mod robot_config;
pub mod ros_calibration;
pub mod server;
pub mod tls;

pub use error::HilError;
