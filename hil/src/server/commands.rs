//! What the robot does with what its controllers send: motion commands (decoded, checked
//! against the limits and the allow-list, applied or refused) and CRTK state commands.

use super::{Command, CrtkState, RobotProcess, RobotServer, refuse};
use crate::HilError;
use crate::convert;
use crate::layout::arm;
use crate::msgs::{JointState, RosMessage, StringStamped};
use ctwin_controller::driver::{ManipulatorDriver, Timestamp};
use ctwin_controller::kinematics::ConfigurationRate;

/// An arm's joint names and the robot's rate limits (rad/s, m/s), which every commanded rate
/// must keep.
struct RateLimits<'a> {
    names: &'a [String; 6],
    max_rate: &'a [f64; 6],
}

impl RateLimits<'_> {
    fn check(&self, rate: &ConfigurationRate) -> Result<(), String> {
        match (0..6).find(|&i| rate.0[i].abs() > self.max_rate[i]) {
            Some(i) => Err(format!(
                "{} rate {:.4} beyond the robot's limit {:.4}",
                self.names[i], rate.0[i], self.max_rate[i]
            )),
            None => Ok(()),
        }
    }
}

/// Apply a decoded command to an arm that is enabled and homed; why not, if it is refused.
fn apply(
    driver: &mut dyn ManipulatorDriver,
    command: Command,
    message: &JointState,
    limits: &RateLimits<'_>,
) -> Result<(), String> {
    let names = limits.names;
    match command {
        Command::ServoJv => convert::configuration_rate_as(names, message)
            .map_err(|e| e.to_string())
            .and_then(|rate| {
                limits.check(&rate)?;
                driver.servo_jv(&rate).map_err(|e| e.to_string())
            }),
        // A position, and with velocities the rate to move on at from there (CRTK's
        // feed-forward).
        Command::ServoJp => convert::configuration_as(names, message)
            .and_then(|q| Ok((q, convert::optional_rate_as(names, message)?)))
            .map_err(|e| e.to_string())
            .and_then(|(q, rate)| {
                if let Some(rate) = &rate {
                    limits.check(rate)?;
                }
                driver.servo_jp(&q).map_err(|e| e.to_string())?;
                match rate {
                    Some(rate) => driver.servo_jv(&rate).map_err(|e| e.to_string()),
                    None => Ok(()),
                }
            }),
        Command::JawServoJp => convert::jaw_opening(message)
            .map_err(|e| e.to_string())
            .and_then(|(angle, _)| driver.jaw_servo_jp(angle).map_err(|e| e.to_string())),
    }
}

impl RobotServer {
    /// Decode, check and apply one command; the stamp it answers when it was a command at all
    /// (applied or refused), `None` when it did not decode.
    pub(super) fn handle_command(
        &mut self,
        robot: &mut dyn RobotProcess,
        k: usize,
        command: Command,
        payload: &[u8],
    ) -> Option<Timestamp> {
        let leaf = command.leaf();
        let decoded =
            JointState::decode(payload).and_then(|m| Ok((convert::timestamp(&m.header)?, m)));
        let (stamp, message) = match decoded {
            Ok(d) => d,
            Err(e) => {
                self.drops
                    .drop_payload("robot", &self.layout.arm_topic(k, leaf), &e);
                return None;
            }
        };
        let limits = RateLimits {
            names: self.layout.joint_names(k),
            max_rate: &self.config.max_rate,
        };
        let applied = match self.crtk[k] {
            CrtkState {
                enabled: true,
                homed: true,
            } => apply(robot.arm(k), command, &message, &limits),
            CrtkState { enabled, .. } => Err(format!(
                "the arm is {} (send state_command \"enable\" and \"home\" first)",
                if enabled {
                    "enabled but not homed"
                } else {
                    "DISABLED"
                }
            )),
        };
        match applied {
            Ok(()) => self.report.commands += 1,
            Err(why) => {
                if command != Command::JawServoJp {
                    let _ = robot.arm(k).servo_jv(&ConfigurationRate::default());
                }
                refuse(self, k, leaf, &why);
            }
        }
        Some(stamp)
    }

    /// Whether a command from the publisher `gid` may be applied: anyone's when there is no
    /// allow-list, else only its zids'. A refusal is counted and logged; the arm holds.
    pub(super) fn admit(&mut self, k: usize, command: Command, gid: Option<[u8; 16]>) -> bool {
        if self.config.allow.is_empty() {
            return true;
        }
        let zid = gid.and_then(|g| self.senders.zid_of(&g));
        if zid.as_ref().is_some_and(|z| self.config.allow.contains(z)) {
            return true;
        }
        self.report.unauthorized += 1;
        let leaf = command.leaf();
        let who = zid.unwrap_or_else(|| "an unknown sender".into());
        self.report.refused += 1;
        let n = self.report.unauthorized;
        if n <= 10 || n.is_multiple_of(100) {
            eprintln!(
                "robot: refused {leaf} for {} from {who}: not on the allow-list ({n} so far); not applied",
                self.layout.arms()[k]
            );
        }
        false
    }

    /// A CRTK `state_command`: `enable`, `disable`, `home`, `unhome` (others are logged and
    /// ignored). The new state is published at once.
    pub(super) fn handle_state_command(
        &mut self,
        k: usize,
        payload: &[u8],
        stamp: Timestamp,
    ) -> Result<(), HilError> {
        let command = match StringStamped::decode(payload) {
            Ok(m) => m.string,
            Err(e) => {
                self.drops
                    .drop_payload("robot", &self.layout.arm_topic(k, arm::STATE_COMMAND), &e);
                return Ok(());
            }
        };
        let state = &mut self.crtk[k];
        match command.as_str() {
            "enable" => state.enabled = true,
            "disable" => *state = CrtkState::default(),
            // Homing the twin is instant: its encoders are absolute.
            "home" if state.enabled => state.homed = true,
            "home" => eprintln!(
                "robot: state_command \"home\" for {} while DISABLED: ignored (enable first)",
                self.layout.arms()[k]
            ),
            "unhome" => state.homed = false,
            other => eprintln!(
                "robot: state_command \"{other}\" for {}: not one ctwin plays (enable, disable, home, unhome)",
                self.layout.arms()[k]
            ),
        }
        self.publish_operating_state(k, stamp)
    }
}
