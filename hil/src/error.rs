//! What can go wrong on the transport.

use thiserror::Error;

/// A transport failure.
#[derive(Debug, Error)]
pub enum HilError {
    /// A Zenoh configuration value was refused.
    #[error("zenoh configuration: {0}")]
    Config(String),
    /// A namespace or arm name that ROS does not allow.
    #[error("{0}")]
    Name(String),
    /// The session, a publisher or a subscriber failed.
    #[error("transport: {0}")]
    Transport(String),
    /// No robot answered within the time allowed.
    #[error("no robot found on {endpoint} (namespace {namespace}) within {waited_s:.1} s")]
    NoRobot {
        /// Where it was looked for.
        endpoint: String,
        /// Its namespace.
        namespace: String,
        /// How long.
        waited_s: f64,
    },
    /// The robot went away mid-run.
    #[error("robot lost: {0}")]
    RobotLost(String),
    /// The robot answered, but not as the robot-config file says it would (joint names,
    /// states).
    #[error("robot refused: {0}")]
    Refused(String),
    /// The robot process itself failed (its plant, its camera).
    #[error("robot: {0}")]
    Robot(String),
}
