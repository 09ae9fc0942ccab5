//! Where a robot's topics live, the one table both sides read.
//!
//! Under the robot's namespace `/<ns>`: each arm's CRTK topics (directly under `/<ns>` for a
//! one-arm robot, as the dVRK's `/PSM1/measured_js`; under `/<ns>/<arm>` when there are
//! several), the endoscope's under `/<ns>/camera`, and the twin's ground truth under
//! `/<ns>/twin` — a twin-only topic that a hardware robot does not have and that the control
//! cycle never reads.

use crate::HilError;
use crate::keys::NodeName;
use crate::msgs::{
    CameraInfo, Image, JointState, OperatingState, PoseStamped, RegionRequest, RosMessage,
};

/// The robot process's node name (in its namespace).
pub const ROBOT_NODE: &str = "ctwin_robot";
/// The controller's node name.
pub const CONTROLLER_NODE: &str = "ctwin_controller";

/// Topic leaves of one arm.
pub mod arm {
    /// `sensor_msgs/JointState`, robot → controller: `ψ` measured (rad, m) and its rate.
    pub const MEASURED_JS: &str = "measured_js";
    /// `geometry_msgs/PoseStamped`, robot → controller: `tc_T_tip` from the robot's own
    /// sensing, when it has any (the twin: its true tip).
    pub const MEASURED_CP: &str = "measured_cp";
    /// `crtk_msgs/OperatingState`, robot → controller.
    pub const OPERATING_STATE: &str = "operating_state";
    /// `sensor_msgs/JointState`, controller → robot: position set-point.
    pub const SERVO_JP: &str = "servo_jp";
    /// `sensor_msgs/JointState`, controller → robot: velocity set-point (in `velocity`).
    pub const SERVO_JV: &str = "servo_jv";
    /// `sensor_msgs/JointState`, robot → controller: the jaw's opening (rad).
    pub const JAW_MEASURED_JS: &str = "jaw/measured_js";
    /// `sensor_msgs/JointState`, controller → robot: the jaw's set-point.
    pub const JAW_SERVO_JP: &str = "jaw/servo_jp";
}

/// Topic leaves of the endoscope.
pub mod camera {
    /// `sensor_msgs/Image` (`mono8`), robot → controller.
    pub const IMAGE: [&str; 2] = ["left/image_raw", "right/image_raw"];
    /// `sensor_msgs/CameraInfo`, robot → controller, one per image, its `roi` the image's
    /// place in the frame.
    pub const INFO: [&str; 2] = ["left/camera_info", "right/camera_info"];
    /// `ctwin_msgs/RegionRequest`, controller → robot.
    pub const REGION_REQUEST: &str = "region_request";
}

/// The twin-only leaf: `geometry_msgs/PoseStamped`, the true `tc_T_tip` in the trocar frame
/// the controller believes, for statistics only.
pub const TRUTH_CP: &str = "truth_cp";

/// The names of one robot's topics.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RobotLayout {
    namespace: String,
    arms: Vec<String>,
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
        && !s.as_bytes()[0].is_ascii_digit()
}

impl RobotLayout {
    /// The robot in namespace `namespace` (`PSM1` or `/PSM1`; ROS name rules: letters, digits,
    /// `_`, `/` between parts) with `arms` (names by the same rules, unique).
    pub fn new(namespace: &str, arms: Vec<String>) -> Result<Self, HilError> {
        let trimmed = namespace.trim_matches('/');
        if !trimmed.split('/').all(valid_name) {
            return Err(HilError::Name(format!(
                "namespace \"{namespace}\" is not a ROS namespace (letters, digits, '_', parts split by '/')"
            )));
        }
        if arms.is_empty() {
            return Err(HilError::Name("a robot needs at least one arm".into()));
        }
        for (k, a) in arms.iter().enumerate() {
            if !valid_name(a) {
                return Err(HilError::Name(format!(
                    "arm name \"{a}\" is not a ROS name (letters, digits, '_')"
                )));
            }
            if arms[..k].contains(a) {
                return Err(HilError::Name(format!("arm \"{a}\" named twice")));
            }
        }
        Ok(Self {
            namespace: format!("/{trimmed}"),
            arms,
        })
    }

    /// The namespace, with its leading `/`.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// The arms' names.
    pub fn arms(&self) -> &[String] {
        &self.arms
    }

    /// The robot process's node.
    pub fn robot_node(&self) -> NodeName {
        NodeName {
            namespace: self.namespace.clone(),
            name: ROBOT_NODE.into(),
        }
    }

    /// The controller's node.
    pub fn controller_node(&self) -> NodeName {
        NodeName {
            namespace: self.namespace.clone(),
            name: CONTROLLER_NODE.into(),
        }
    }

    fn arm_prefix(&self, k: usize) -> String {
        if self.arms.len() == 1 {
            self.namespace.clone()
        } else {
            format!("{}/{}", self.namespace, self.arms[k])
        }
    }

    /// Arm `k`'s topic `leaf` ([`arm`]).
    pub fn arm_topic(&self, k: usize, leaf: &str) -> String {
        format!("{}/{leaf}", self.arm_prefix(k))
    }

    /// The endoscope's topic `leaf` ([`camera`]).
    pub fn camera_topic(&self, leaf: &str) -> String {
        format!("{}/camera/{leaf}", self.namespace)
    }

    /// Arm `k`'s twin-only truth topic.
    pub fn truth_topic(&self, k: usize) -> String {
        if self.arms.len() == 1 {
            format!("{}/twin/{TRUTH_CP}", self.namespace)
        } else {
            format!("{}/twin/{}/{TRUTH_CP}", self.namespace, self.arms[k])
        }
    }

    /// Every topic: (name, ROS type, RIHS01 hash, who publishes it).
    pub fn table(&self) -> Vec<(String, &'static str, &'static str, &'static str)> {
        fn row<M: RosMessage>(
            name: String,
            from: &'static str,
        ) -> (String, &'static str, &'static str, &'static str) {
            (name, M::TYPE, M::HASH, from)
        }
        let mut rows = Vec::new();
        for k in 0..self.arms.len() {
            rows.push(row::<JointState>(
                self.arm_topic(k, arm::MEASURED_JS),
                "robot",
            ));
            rows.push(row::<PoseStamped>(
                self.arm_topic(k, arm::MEASURED_CP),
                "robot",
            ));
            rows.push(row::<OperatingState>(
                self.arm_topic(k, arm::OPERATING_STATE),
                "robot",
            ));
            rows.push(row::<JointState>(
                self.arm_topic(k, arm::JAW_MEASURED_JS),
                "robot",
            ));
            rows.push(row::<JointState>(
                self.arm_topic(k, arm::SERVO_JP),
                "controller",
            ));
            rows.push(row::<JointState>(
                self.arm_topic(k, arm::SERVO_JV),
                "controller",
            ));
            rows.push(row::<JointState>(
                self.arm_topic(k, arm::JAW_SERVO_JP),
                "controller",
            ));
            rows.push(row::<PoseStamped>(self.truth_topic(k), "twin only"));
        }
        for lens in 0..2 {
            rows.push(row::<Image>(
                self.camera_topic(camera::IMAGE[lens]),
                "robot",
            ));
            rows.push(row::<CameraInfo>(
                self.camera_topic(camera::INFO[lens]),
                "robot",
            ));
        }
        rows.push(row::<RegionRequest>(
            self.camera_topic(camera::REGION_REQUEST),
            "controller",
        ));
        rows
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_arm_sits_at_the_namespace_as_the_dvrk_does() {
        let l = RobotLayout::new("PSM1", vec!["arm".into()]).unwrap();
        assert_eq!(l.arm_topic(0, arm::MEASURED_JS), "/PSM1/measured_js");
        assert_eq!(l.arm_topic(0, arm::JAW_SERVO_JP), "/PSM1/jaw/servo_jp");
        assert_eq!(
            l.camera_topic(camera::IMAGE[1]),
            "/PSM1/camera/right/image_raw"
        );
        assert_eq!(l.truth_topic(0), "/PSM1/twin/truth_cp");
        let two = RobotLayout::new("/ctwin/", vec!["left".into(), "right".into()]).unwrap();
        assert_eq!(two.arm_topic(1, arm::SERVO_JV), "/ctwin/right/servo_jv");
        assert_eq!(two.truth_topic(0), "/ctwin/twin/left/truth_cp");
    }

    #[test]
    fn bad_names_are_refused() {
        assert!(RobotLayout::new("PSM 1", vec!["a".into()]).is_err());
        assert!(RobotLayout::new("PSM1", vec![]).is_err());
        assert!(RobotLayout::new("PSM1", vec!["a".into(), "a".into()]).is_err());
        assert!(RobotLayout::new("PSM1", vec!["1a".into()]).is_err());
        assert!(RobotLayout::new("a//b", vec!["x".into()]).is_err());
    }
}
