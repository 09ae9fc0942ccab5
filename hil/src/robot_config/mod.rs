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
//! # tls_ca = "ca.pem"        # mutual TLS (tls/ endpoints): all three or none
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
//! [robot]                    # ctwin serve
//! allow = []                 # Zenoh ids that may command the robot; empty: anyone
//! ```

use crate::convert::JOINT_NAMES;
use crate::encoding::Encoding;
use crate::layout::{RobotLayout, camera as camera_leaf};
use ctwin_controller::toml_location::{Fields, FileError, read_file};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::time::Duration;
use toml::Spanned;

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
    /// `ctwin serve`: the right lens's stamp after the left's.
    pub lens_offset: Duration,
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
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec<A> {
    #[serde(default)]
    transport: TransportSpec,
    arm: Option<A>,
    #[serde(default)]
    camera: CameraSpec,
    #[serde(default)]
    robot: RobotSpec,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct TransportSpec {
    mode: Option<Spanned<String>>,
    domain: Option<Spanned<i64>>,
    lost_after_ms: Option<Spanned<f64>>,
    tls_ca: Option<Spanned<String>>,
    tls_cert: Option<Spanned<String>>,
    tls_key: Option<Spanned<String>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ArmSpec {
    name: Option<Spanned<String>>,
    namespace: Option<Spanned<String>>,
    joint_names: Option<Spanned<Vec<String>>>,
    command: Option<Spanned<String>>,
    enable: Option<bool>,
    state_rate_hz: Option<Spanned<f64>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct CameraSpec {
    left_image: Option<Spanned<String>>,
    right_image: Option<Spanned<String>>,
    left_info: Option<Spanned<String>>,
    right_info: Option<Spanned<String>>,
    sync_slop_ms: Option<Spanned<f64>>,
    lock_step: Option<bool>,
    calibration: Option<Spanned<String>>,
    encoding: Option<Spanned<String>>,
    rate_hz: Option<Spanned<f64>>,
    lens_offset_ms: Option<Spanned<f64>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RobotSpec {
    allow: Option<Spanned<Vec<String>>>,
}

/// Read and check a robot-connection file.
pub fn load_robot_config(path: &Path) -> Result<RobotConfig, FileError> {
    parse_robot_config(&read_file(path)?, path)
}

impl Default for RobotConfig {
    /// ctwin's own robot: what `ctwin serve` and `ctwin run --robot` do without a file, for
    /// one arm in [`DEFAULT_NAMESPACE`].
    fn default() -> Self {
        parse_robot_config("", Path::new("<default>")).expect("the empty file is valid")
    }
}

/// Parse and check the robot-connection file `source`; `path` only names it in errors.
pub fn parse_robot_config(source: &str, path: &Path) -> Result<RobotConfig, FileError> {
    let toml_error = |e: toml::de::Error| FileError::toml(path, source, &e);
    // `[arm]` or `[[arm]]`: which form decides the type read (spans do not survive serde's
    // untagged enums).
    let table: toml::Table = toml::from_str(source).map_err(toml_error)?;
    let fields = Fields::new(path, source);
    if matches!(table.get("arm"), Some(toml::Value::Array(_))) {
        let spec: FileSpec<Vec<ArmSpec>> = toml::from_str(source).map_err(toml_error)?;
        let arms = named_arm_list(spec.arm.as_deref().unwrap_or(&[]), &fields)?;
        return assemble(spec, arms, true, &fields);
    }
    let spec: FileSpec<ArmSpec> = toml::from_str(source).map_err(toml_error)?;
    let one = arm(
        spec.arm.as_ref().unwrap_or(&ArmSpec::default()),
        false,
        &fields,
    )?;
    assemble(spec, vec![one], false, &fields)
}

fn named_arm_list(list: &[ArmSpec], fields: &Fields<'_>) -> Result<Vec<ArmConnection>, FileError> {
    let arms = list
        .iter()
        .map(|a| arm(a, true, fields))
        .collect::<Result<Vec<_>, _>>()?;
    for (k, a) in arms.iter().enumerate() {
        if arms[..k].iter().any(|b| b.name == a.name) {
            let span = list[k].name.as_ref().map_or(0..0, |n| n.span());
            return Err(fields.error(span, "arm.name", "an arm named twice"));
        }
    }
    Ok(arms)
}

fn assemble<A>(
    spec: FileSpec<A>,
    arms: Vec<ArmConnection>,
    named_arms: bool,
    fields: &Fields<'_>,
) -> Result<RobotConfig, FileError> {
    let fields = *fields;
    let transport = transport(&spec.transport, &fields)?;
    let namespace = if named_arms {
        DEFAULT_NAMESPACE.to_string()
    } else {
        arms[0].namespace.clone()
    };
    let camera = camera(&spec.camera, &namespace, &fields)?;
    let allow = match &spec.robot.allow {
        None => Vec::new(),
        Some(list) => {
            if let Some(bad) = list.get_ref().iter().find(|z| !is_zenoh_id(z)) {
                return Err(fields.error(
                    list.span(),
                    "robot.allow",
                    format!("\"{bad}\" is not a Zenoh id (1 to 32 lowercase hex digits)"),
                ));
            }
            list.get_ref().clone()
        }
    };
    Ok(RobotConfig {
        transport,
        namespace,
        arms,
        named_arms,
        camera,
        robot: RobotSide { allow },
    })
}

/// A Zenoh id as it prints: up to 16 bytes in lowercase hex.
fn is_zenoh_id(s: &str) -> bool {
    (1..=32).contains(&s.len())
        && s.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

fn transport(spec: &TransportSpec, fields: &Fields<'_>) -> Result<TransportConfig, FileError> {
    let mode = match spec.mode.as_ref() {
        None => TransportMode::Peer,
        Some(m) => match m.get_ref().as_str() {
            "peer" => TransportMode::Peer,
            "client" => TransportMode::Client,
            other => {
                return Err(fields.error(
                    m.span(),
                    "transport.mode",
                    format!("expected \"peer\" or \"client\", got \"{other}\""),
                ));
            }
        },
    };
    let domain = match spec.domain.as_ref() {
        None => 0,
        // ROS 2 allows domain ids 0–232 (the DDS port formula); rmw_zenoh puts it in keys.
        Some(d) => match u32::try_from(*d.get_ref()) {
            Ok(v) if v <= 232 => v,
            _ => {
                return Err(fields.error(
                    d.span(),
                    "transport.domain",
                    format!("expected a ROS domain id 0–232, got {}", d.get_ref()),
                ));
            }
        },
    };
    let lost_after = match spec.lost_after_ms.as_ref() {
        None => Duration::from_millis(500),
        Some(v) => Duration::from_secs_f64(
            fields.within(v, "transport.lost_after_ms", 1.0, 600_000.0, "ms")? * 1e-3,
        ),
    };
    let tls = match (&spec.tls_ca, &spec.tls_cert, &spec.tls_key) {
        (None, None, None) => None,
        (Some(ca), Some(cert), Some(key)) => Some(TlsFiles {
            ca: ca.get_ref().into(),
            cert: cert.get_ref().into(),
            key: key.get_ref().into(),
        }),
        (ca, cert, key) => {
            let span = [ca, cert, key]
                .into_iter()
                .flatten()
                .next()
                .map_or(0..0, |s| s.span());
            return Err(fields.error(
                span,
                "transport.tls_ca",
                "mutual TLS needs all of tls_ca, tls_cert and tls_key",
            ));
        }
    };
    Ok(TransportConfig {
        mode,
        domain,
        tls,
        lost_after,
    })
}

/// A ROS namespace or topic name: parts of letters, digits and `_` (not starting with a
/// digit), split by `/`, with its leading `/`.
fn ros_name(s: &Spanned<String>, field: &str, fields: &Fields<'_>) -> Result<String, FileError> {
    let trimmed = s.get_ref().trim_end_matches('/');
    let ok = trimmed.starts_with('/')
        && trimmed[1..].split('/').all(|part| {
            !part.is_empty()
                && part.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
                && !part.as_bytes()[0].is_ascii_digit()
        });
    if ok {
        Ok(trimmed.to_string())
    } else {
        Err(fields.error(
            s.span(),
            field,
            format!(
                "\"{}\" is not an absolute ROS name (\"/\" then parts of letters, digits and '_' split by '/')",
                s.get_ref()
            ),
        ))
    }
}

fn arm(spec: &ArmSpec, named: bool, fields: &Fields<'_>) -> Result<ArmConnection, FileError> {
    let name = match (&spec.name, named) {
        (Some(n), true) => {
            let ok = !n.get_ref().is_empty()
                && n.get_ref()
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_');
            if !ok {
                return Err(fields.error(
                    n.span(),
                    "arm.name",
                    format!(
                        "\"{}\" is not an arm name (letters, digits, '_')",
                        n.get_ref()
                    ),
                ));
            }
            Some(n.get_ref().clone())
        }
        (None, true) => {
            return Err(fields.error(
                0..0,
                "arm.name",
                "each [[arm]] names its scenario arm (name = \"left\")",
            ));
        }
        (Some(n), false) => {
            return Err(fields.error(
                n.span(),
                "arm.name",
                "one [arm] is the scenario's only arm; name arms with [[arm]]",
            ));
        }
        (None, false) => None,
    };
    let namespace = match &spec.namespace {
        Some(ns) => ros_name(ns, "arm.namespace", fields)?,
        None => match &name {
            Some(n) => format!("{DEFAULT_NAMESPACE}/{n}"),
            None => DEFAULT_NAMESPACE.to_string(),
        },
    };
    let joint_names = match &spec.joint_names {
        None => JOINT_NAMES.map(String::from),
        Some(list) => {
            let names = list.get_ref();
            let wrong = |why: String| fields.error(list.span(), "arm.joint_names", why);
            let six: [String; 6] = names.clone().try_into().map_err(|_| {
                wrong(format!(
                    "expected the robot's six joint names in ψ's order [φ, d, θ1, δ1, θ2, δ2], got {}",
                    names.len()
                ))
            })?;
            for (k, n) in six.iter().enumerate() {
                if n.is_empty() {
                    return Err(wrong(format!("joint {k} has an empty name")));
                }
                if six[..k].contains(n) {
                    return Err(wrong(format!("\"{n}\" named twice")));
                }
            }
            six
        }
    };
    let command = match &spec.command {
        None => CommandKind::ServoJv,
        Some(c) => match c.get_ref().as_str() {
            "servo_jv" => CommandKind::ServoJv,
            "servo_jp" => CommandKind::ServoJp,
            other => {
                return Err(fields.error(
                    c.span(),
                    "arm.command",
                    format!("expected \"servo_jv\" or \"servo_jp\", got \"{other}\""),
                ));
            }
        },
    };
    let state_rate_hz = match &spec.state_rate_hz {
        None => 200.0,
        Some(v) => fields.within(v, "arm.state_rate_hz", 1.0, 10_000.0, "Hz")?,
    };
    Ok(ArmConnection {
        name,
        namespace,
        joint_names,
        command,
        enable: spec.enable.unwrap_or(false),
        state_rate_hz,
    })
}

fn camera(
    spec: &CameraSpec,
    namespace: &str,
    fields: &Fields<'_>,
) -> Result<CameraConnection, FileError> {
    let topic = |s: &Option<Spanned<String>>, field: &str, leaf: &str| match s {
        Some(t) => ros_name(t, field, fields),
        None => Ok(format!("{namespace}/camera/{leaf}")),
    };
    let image = [
        topic(&spec.left_image, "camera.left_image", camera_leaf::IMAGE[0])?,
        topic(
            &spec.right_image,
            "camera.right_image",
            camera_leaf::IMAGE[1],
        )?,
    ];
    let info = [
        topic(&spec.left_info, "camera.left_info", camera_leaf::INFO[0])?,
        topic(&spec.right_info, "camera.right_info", camera_leaf::INFO[1])?,
    ];
    let sync_slop = match &spec.sync_slop_ms {
        None => Duration::ZERO,
        Some(v) => Duration::from_secs_f64(
            fields.within(v, "camera.sync_slop_ms", 0.0, 1000.0, "ms")? * 1e-3,
        ),
    };
    let calibration = match &spec.calibration {
        None => CalibrationSource::Scenario,
        Some(c) => match c.get_ref().as_str() {
            "scenario" => CalibrationSource::Scenario,
            "camera_info" => CalibrationSource::CameraInfo,
            other => {
                return Err(fields.error(
                    c.span(),
                    "camera.calibration",
                    format!("expected \"scenario\" or \"camera_info\", got \"{other}\""),
                ));
            }
        },
    };
    let encoding = match &spec.encoding {
        None => Encoding::Mono8,
        Some(e) => Encoding::parse(e.get_ref())
            .map_err(|why| fields.error(e.span(), "camera.encoding", why.to_string()))?,
    };
    let rate_hz = spec
        .rate_hz
        .as_ref()
        .map(|v| fields.within(v, "camera.rate_hz", 0.1, 1000.0, "Hz"))
        .transpose()?;
    let lens_offset = match &spec.lens_offset_ms {
        None => Duration::ZERO,
        Some(v) => Duration::from_secs_f64(
            fields.within(v, "camera.lens_offset_ms", 0.0, 1000.0, "ms")? * 1e-3,
        ),
    };
    let lock_step = spec.lock_step.unwrap_or(true);
    let camera = CameraConnection {
        image,
        info,
        sync_slop,
        lock_step,
        calibration,
        encoding,
        rate_hz,
        lens_offset,
    };
    Ok(camera)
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

    /// The robot's topics for `scenario_arms`.
    pub fn layout(&self, scenario_arms: &[String]) -> Result<RobotLayout, crate::HilError> {
        let arms = self
            .for_arms(scenario_arms)
            .map_err(crate::HilError::Name)?;
        RobotLayout::configured(&self.namespace, scenario_arms.to_vec(), &arms, &self.camera)
    }
}

#[cfg(test)]
mod tests;
