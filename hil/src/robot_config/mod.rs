//! The robot-connection file: how ctwin meets one robot (a served twin or a lab's ROS 2 rig)
//! on the wire. Read by `ctwin run --robot ENDPOINT --robot-config FILE` and by
//! `ctwin serve --robot-config FILE` (the twin then plays such a robot).
//!
//! Every key is optional; a missing key keeps ctwin's own behaviour (`ctwin serve`'s topics in
//! namespace `/ctwin`, lock-step, `mono8`, ctwin's joint names, `servo_jv`). The key names are
//! a contract with the labs and programs that write these files: they do not change.
//!
//! ```toml
//! [transport]
//! mode = "peer"              # or "client": through a router; ENDPOINT is then the router's
//! domain = 0                 # ROS_DOMAIN_ID
//! lost_after_ms = 500        # the robot is lost when measured_js or frames stop this long
//! # tls_ca = "ca.pem"        # mutual TLS (quic/ or tls/ endpoints): all three or none, paths from
//! #                          # this file's folder
//! # tls_cert = "me.pem"
//! # tls_key = "me.key"
//!
//! [arm]                      # or [[arm]] with name = …, one per scenario arm
//! namespace = "/PSM1"
//! joint_names = ["stem_rotation", "stem_feed", "segment1_bend", "segment1_direction",
//!                "segment2_bend", "segment2_direction"]   # the robot's names, in ψ's order
//! command = "servo_jv"       # or "servo_jp": position at the command's stamp + velocity
//! enable = false             # true: state_command "enable" then "home", wait ENABLED + homed
//! state_rate_hz = 200        # ctwin serve, free-running: measured_js per second
//!
//! [camera]
//! left_image = "/PSM1/camera/left/image_raw"   # a topic ending in /compressed: CompressedImage
//! right_image = "/PSM1/camera/right/image_raw"
//! left_info = "/PSM1/camera/left/camera_info"
//! right_info = "/PSM1/camera/right/camera_info"
//! sync_slop_ms = 0.0         # 0: stamps must match; > 0: pair the closest within it
//! lock_step = true           # false: free-running, no region requests needed
//! calibration = "scenario"   # or "camera_info": the rig from the CameraInfo messages
//! encoding = "mono8"         # ctwin serve: what it publishes (see `encoding`)
//! # rate_hz = 30             # ctwin serve, free-running: frames per second (default: as fast
//! #                          # as it renders)
//! lens_offset_ms = 0.0       # ctwin serve: the right lens stamped this much after the left
//!
//! # latency_ms = 120         # ctwin run: from mid-exposure to arrival, with rate_hz the
//! #                          # camera's timing declared to the controller (its gains are
//! #                          # derived from it until the frames' own timing is measured)
//!
//! [robot]                    # ctwin serve
//! allow = []                 # Zenoh ids that may command the robot; empty: anyone
//!
//! [control]                  # ctwin run: this rig's gains, over the scenario's [control]
//! # gains = "derived"        # or "fixed"; the same keys, ranges and defaults as a scenario's
//! # p_position_per_s = 6.0
//! # p_orientation_per_s = 6.0
//! # d_position = 0.5
//! # d_orientation = 0.5
//! # delay_compensation = true
//! ```

use crate::convert::JOINT_NAMES;
use crate::encoding::Encoding;
use ctwin_controller::control::{CameraTiming, ControllerConfig, GainMode};
use ctwin_controller::error::ControlError;
use std::path::PathBuf;
use std::time::Duration;

mod parse;

pub use parse::{load_robot_config, parse_robot_config};

/// The namespace of a robot whose file does not name one (`ctwin serve`'s default).
pub const DEFAULT_NAMESPACE: &str = "/ctwin";

/// How a process joins the network.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransportMode {
    /// Peer to peer: the controller connects to the robot's listening endpoint (the default,
    /// and how `ctwin serve` is met without a router).
    Peer,
    /// Through a Zenoh router (ROS 2's `rmw_zenohd`): both sides connect to the router's
    /// endpoint, which forwards between them.
    Client,
}

/// The three PEM files of mutual TLS.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TlsFiles {
    /// The certificate authority every side trusts.
    pub ca: PathBuf,
    /// This side's certificate, signed by `ca`.
    pub cert: PathBuf,
    /// This side's private key.
    pub key: PathBuf,
}

/// `[transport]`.
#[derive(Clone, Debug, PartialEq)]
pub struct TransportConfig {
    /// Peer or client.
    pub mode: TransportMode,
    /// ROS domain.
    pub domain: u32,
    /// Mutual TLS, when given.
    pub tls: Option<TlsFiles>,
    /// The robot counts as lost when its `measured_js` or its frames stop this long.
    pub lost_after: Duration,
}

/// How the controller commands an arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CommandKind {
    /// `servo_jv`: the controller's rate.
    ServoJv,
    /// `servo_jp`: the position the rate reaches at the command's stamp, with the rate as the
    /// velocity feed-forward.
    ServoJp,
}

impl CommandKind {
    /// As the file spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::ServoJv => "servo_jv",
            Self::ServoJp => "servo_jp",
        }
    }
}

/// One `[arm]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmConnection {
    /// The scenario arm it is (`None` in the one-arm `[arm]` form).
    pub name: Option<String>,
    /// Its CRTK namespace (`/PSM1`), with a leading `/`.
    pub namespace: String,
    /// The robot's names of `ψ = [φ, d, θ1, δ1, θ2, δ2]`, in that order.
    pub joint_names: [String; 6],
    /// `servo_jv` or `servo_jp`.
    pub command: CommandKind,
    /// Send `state_command` `enable` then `home`, and wait for `ENABLED` and homed.
    pub enable: bool,
    /// `ctwin serve`, free-running: `measured_js` per second.
    pub state_rate_hz: f64,
}

/// Where the controller's rig comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CalibrationSource {
    /// The scenario's rig.
    Scenario,
    /// The `CameraInfo` messages on the wire.
    CameraInfo,
}

/// `[camera]`.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraConnection {
    /// Left and right image topics; one ending in `/compressed` carries
    /// `sensor_msgs/CompressedImage`.
    pub image: [String; 2],
    /// Left and right `camera_info` topics.
    pub info: [String; 2],
    /// `Duration::ZERO`: a pair's stamps must match; otherwise the closest within this.
    pub sync_slop: Duration,
    /// Lock-step with region requests (`ctwin serve`'s way), or free-running.
    pub lock_step: bool,
    /// The scenario's rig or the wire's `CameraInfo`.
    pub calibration: CalibrationSource,
    /// `ctwin serve`: the encoding it publishes raw images in.
    pub encoding: Encoding,
    /// `ctwin serve`, free-running: frames per second (`None`: as fast as it renders).
    pub rate_hz: Option<f64>,
    /// `ctwin run`, with [`rate_hz`](Self::rate_hz): from mid-exposure to arrival, declared
    /// to the controller.
    pub latency: Option<Duration>,
    /// `ctwin serve`: the right lens's stamp after the left's.
    pub lens_offset: Duration,
}

impl CameraConnection {
    /// The camera's timing as the file declares it (`rate_hz`, and `latency_ms` or 0), for
    /// the controller's derived gains; `None` when the file gives no rate.
    pub fn declared_timing(&self) -> Option<CameraTiming> {
        self.rate_hz.map(|hz| CameraTiming {
            period: 1.0 / hz,
            latency: self.latency.map_or(0.0, |l| l.as_secs_f64()),
            jitter: 0.0,
        })
    }
}

/// `[control]`: a rig's gains, laid over the scenario's `[control]` by `ctwin run`. Each
/// `None` keeps the scenario's.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlOverrides {
    /// `gains`.
    pub gains: Option<GainMode>,
    /// `p_position_per_s`: the law in force's P on position (1/s).
    pub p_position_per_s: Option<f64>,
    /// `p_orientation_per_s` (1/s).
    pub p_orientation_per_s: Option<f64>,
    /// `d_position`.
    pub d_position: Option<f64>,
    /// `d_orientation`.
    pub d_orientation: Option<f64>,
    /// `delay_compensation`.
    pub delay_compensation: Option<bool>,
}

impl ControlOverrides {
    /// Lay these over `control`, and the file's declared camera timing, when it gives one;
    /// the result is checked as a scenario's is (a fixed gain the declared timing cannot
    /// hold is an error naming both).
    pub fn apply(
        &self,
        control: &mut ControllerConfig,
        timing: Option<CameraTiming>,
    ) -> Result<(), ControlError> {
        if let Some(g) = self.gains {
            control.gains = g;
        }
        if let Some(on) = self.delay_compensation {
            control.delay_compensation = on;
        }
        let [p_position, p_orientation] = control.configured_p_mut();
        if let Some(p) = self.p_position_per_s {
            *p_position = p;
        }
        if let Some(p) = self.p_orientation_per_s {
            *p_orientation = p;
        }
        if let Some(d) = self.d_position {
            control.d_v = d;
        }
        if let Some(d) = self.d_orientation {
            control.d_w = d;
        }
        if timing.is_some() {
            control.camera = timing;
        }
        control.validate()
    }
}

impl CameraConnection {
    /// Whether lens `lens`'s images come as `CompressedImage`.
    pub fn compressed(&self, lens: usize) -> bool {
        self.image[lens].ends_with("/compressed")
    }
}

/// `[robot]`: the robot side's own settings.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RobotSide {
    /// The Zenoh ids allowed to command the robot; empty: anyone who reaches it.
    pub allow: Vec<String>,
}

/// A whole robot-connection file.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotConfig {
    /// `[transport]`.
    pub transport: TransportConfig,
    /// The robot's own namespace: its node's, its camera's unless `[camera]` names topics, and
    /// the twin's truth topics' (the one `[arm]`'s namespace, or [`DEFAULT_NAMESPACE`] with
    /// `[[arm]]`).
    pub namespace: String,
    /// `[arm]` or `[[arm]]`, in the file's order.
    pub arms: Vec<ArmConnection>,
    /// Whether the file gave `[[arm]]` (named arms) rather than one `[arm]`.
    pub named_arms: bool,
    /// `[camera]`.
    pub camera: CameraConnection,
    /// `[robot]`.
    pub robot: RobotSide,
    /// `[control]`.
    pub control: ControlOverrides,
}

impl RobotConfig {
    /// Fit the file to a scenario's arms: one `[arm]` for a one-arm scenario, or one `[[arm]]`
    /// per scenario arm by name (in the scenario's order). A file without `[arm]` serves every
    /// arm under [`DEFAULT_NAMESPACE`] as ctwin always has.
    pub fn for_arms(&self, scenario_arms: &[String]) -> Result<Vec<ArmConnection>, String> {
        if !self.named_arms {
            if scenario_arms.len() == 1 {
                return Ok(self.arms.clone());
            }
            let one = &self.arms[0];
            if one.namespace != DEFAULT_NAMESPACE
                || one.joint_names != JOINT_NAMES.map(String::from)
            {
                return Err(format!(
                    "the scenario has {} arms ({}): name each in an [[arm]] table",
                    scenario_arms.len(),
                    scenario_arms.join(", ")
                ));
            }
            return Ok(scenario_arms
                .iter()
                .map(|n| ArmConnection {
                    name: Some(n.clone()),
                    namespace: format!("{DEFAULT_NAMESPACE}/{n}"),
                    ..one.clone()
                })
                .collect());
        }
        let mut out = Vec::new();
        for n in scenario_arms {
            let a = self
                .arms
                .iter()
                .find(|a| a.name.as_deref() == Some(n))
                .ok_or_else(|| format!("no [[arm]] named \"{n}\" for the scenario's arm"))?;
            out.push(a.clone());
        }
        if let Some(extra) = self
            .arms
            .iter()
            .find(|a| !scenario_arms.iter().any(|n| a.name.as_deref() == Some(n)))
        {
            return Err(format!(
                "[[arm]] \"{}\" is not one of the scenario's arms ({})",
                extra.name.as_deref().unwrap_or(""),
                scenario_arms.join(", ")
            ));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests;
