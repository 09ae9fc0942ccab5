//! Reading a robot-connection file: the TOML as written (every key optional, spans kept for
//! errors at a line and field), checked value by value into a [`RobotConfig`].

use super::{
    ArmConnection, CalibrationSource, CameraConnection, CommandKind, ControlOverrides,
    DEFAULT_NAMESPACE, RobotConfig, RobotSide, TlsFiles, TransportConfig, TransportMode,
};
use crate::convert::JOINT_NAMES;
use crate::encoding::Encoding;
use crate::layout::camera as camera_leaf;
use ctwin_controller::control::GainMode;
use ctwin_geometry::toml_location::{Fields, FileError, read_file};
use serde::Deserialize;
use std::path::Path;
use std::time::Duration;
use toml::Spanned;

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
    #[serde(default)]
    control: ControlSpec,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ControlSpec {
    gains: Option<Spanned<String>>,
    p_position_per_s: Option<Spanned<f64>>,
    p_orientation_per_s: Option<Spanned<f64>>,
    d_position: Option<Spanned<f64>>,
    d_orientation: Option<Spanned<f64>>,
    delay_compensation: Option<bool>,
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
    latency_ms: Option<Spanned<f64>>,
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
    let control = control(&spec.control, &fields)?;
    Ok(RobotConfig {
        transport,
        namespace,
        arms,
        named_arms,
        camera,
        robot: RobotSide { allow },
        control,
    })
}

/// `[control]`: the same keys, ranges and words as a scenario's `[control]`.
fn control(spec: &ControlSpec, fields: &Fields<'_>) -> Result<ControlOverrides, FileError> {
    let gains = one_of(
        &spec.gains,
        "control.gains",
        None,
        &[
            ("derived", Some(GainMode::Derived)),
            ("fixed", Some(GainMode::Fixed)),
        ],
        fields,
    )?;
    let within = |v: &Option<Spanned<f64>>, field: &str, max: f64, unit: &str| {
        v.as_ref()
            .map(|v| fields.within(v, field, 0.0, max, unit))
            .transpose()
    };
    let overrides = ControlOverrides {
        gains,
        p_position_per_s: within(
            &spec.p_position_per_s,
            "control.p_position_per_s",
            1000.0,
            " /s",
        )?,
        p_orientation_per_s: within(
            &spec.p_orientation_per_s,
            "control.p_orientation_per_s",
            1000.0,
            " /s",
        )?,
        d_position: within(&spec.d_position, "control.d_position", 100.0, "")?,
        d_orientation: within(&spec.d_orientation, "control.d_orientation", 100.0, "")?,
        delay_compensation: spec.delay_compensation,
    };
    Ok(overrides)
}

/// A Zenoh id as it prints: up to 16 bytes in lowercase hex.
fn is_zenoh_id(s: &str) -> bool {
    (1..=32).contains(&s.len())
        && s.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

/// A key whose value is one of a few words: `default` when the key is missing.
fn one_of<T: Copy>(
    value: &Option<Spanned<String>>,
    field: &str,
    default: T,
    words: &[(&str, T)],
    fields: &Fields<'_>,
) -> Result<T, FileError> {
    let Some(v) = value else {
        return Ok(default);
    };
    words
        .iter()
        .find(|(w, _)| w == v.get_ref())
        .map(|(_, t)| *t)
        .ok_or_else(|| {
            let expected: Vec<String> = words.iter().map(|(w, _)| format!("\"{w}\"")).collect();
            fields.error(
                v.span(),
                field,
                format!(
                    "expected {}, got \"{}\"",
                    expected.join(" or "),
                    v.get_ref()
                ),
            )
        })
}

fn transport(spec: &TransportSpec, fields: &Fields<'_>) -> Result<TransportConfig, FileError> {
    let mode = one_of(
        &spec.mode,
        "transport.mode",
        TransportMode::Peer,
        &[
            ("peer", TransportMode::Peer),
            ("client", TransportMode::Client),
        ],
        fields,
    )?;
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
            ca: fields.beside_file(ca.get_ref()),
            cert: fields.beside_file(cert.get_ref()),
            key: fields.beside_file(key.get_ref()),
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
    let command = one_of(
        &spec.command,
        "arm.command",
        CommandKind::ServoJv,
        &[
            ("servo_jv", CommandKind::ServoJv),
            ("servo_jp", CommandKind::ServoJp),
        ],
        fields,
    )?;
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
    let calibration = one_of(
        &spec.calibration,
        "camera.calibration",
        CalibrationSource::Scenario,
        &[
            ("scenario", CalibrationSource::Scenario),
            ("camera_info", CalibrationSource::CameraInfo),
        ],
        fields,
    )?;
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
    let latency = spec
        .latency_ms
        .as_ref()
        .map(|v| {
            fields
                .within(v, "camera.latency_ms", 0.0, 2000.0, "ms")
                .map(|ms| Duration::from_secs_f64(ms * 1e-3))
        })
        .transpose()?;
    if let (Some(v), None) = (&spec.latency_ms, rate_hz) {
        return Err(fields.error(
            v.span(),
            "camera.latency_ms",
            "the camera's latency is declared with its rate: give camera.rate_hz too",
        ));
    }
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
        latency,
        lens_offset,
    };
    Ok(camera)
}
