//! Where a robot's topics live, the one table both sides read.
//!
//! Under the robot's namespace `/<ns>`: each arm's CRTK topics (directly under `/<ns>` for a
//! one-arm robot, as the dVRK's `/PSM1/measured_js`; under `/<ns>/<arm>` when there are
//! several), the endoscope's under `/<ns>/camera`, and the twin's ground truth under
//! `/<ns>/twin` — a twin-only topic that a hardware robot does not have and that the control
//! cycle never reads.

use crate::HilError;
use crate::convert::JOINT_NAMES;
use crate::keys::NodeName;
use crate::msgs::{
    CameraInfo, CompressedImage, Image, JointState, OperatingState, PoseStamped,
    PoseWithCovarianceStamped, RegionRequest, RosMessage, StringStamped,
};
use crate::robot_config::{ArmConnection, CameraConnection, RobotConfig};

/// The twin-only truth topics: `/<ns>/twin/truth_cp` for one arm, `/<ns>/twin/<arm>/truth_cp`
/// for several.
fn truth_topics(namespace: &str, arms: &[String]) -> Vec<String> {
    if arms.len() == 1 {
        vec![format!("{namespace}/twin/{TRUTH_CP}")]
    } else {
        arms.iter()
            .map(|a| format!("{namespace}/twin/{a}/{TRUTH_CP}"))
            .collect()
    }
}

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
    /// `crtk_msgs/StringStamped`, controller → robot: `enable`, `disable`, `home`, `unhome`.
    pub const STATE_COMMAND: &str = "state_command";
    /// `geometry_msgs/PoseStamped`, robot → controller (`ctwin serve --tracker`): the arm's
    /// wrist marker `ll_T_wm` as the robot-side tracker saw it in the period's frame, frame
    /// `ll`; sent only when tracked, just before the period's `measured_js`.
    pub const TRACKER_POSE: &str = "tracker/marker_pose";
    /// `geometry_msgs/PoseWithCovarianceStamped`, the same pose with the tracker's covariance.
    pub const TRACKER_POSE_COVARIANCE: &str = "tracker/marker_pose_covariance";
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

/// The twin-only task leaf, `/<ns>/twin/task_state`: `crtk_msgs/StringStamped`, the task
/// world's truth at the stamp (a suture's needle, grasps, forces and damage, as JSON), for
/// the record only.
pub const TASK_STATE: &str = "task_state";

/// The twin-only reset leaf, `/<ns>/twin/reset`: `crtk_msgs/StringStamped`, controller →
/// twin, its `string` a JSON request (`{"seed": 7}`; see `RobotProcess::reset`).
pub const RESET: &str = "reset";

/// The twin's answer to a reset, `/<ns>/twin/reset_done`: `crtk_msgs/StringStamped`, JSON
/// (the scenario's start as the twin now stands at it, or `{"error": …}`).
pub const RESET_DONE: &str = "reset_done";

/// The twin-only leaf `/<ns>/twin/no_frame`: `crtk_msgs/StringStamped`, robot → controller.
/// A lock-step twin whose camera runs on its own clock answers a period's region request with
/// it, stamped with the period, when no frame has arrived by then (the camera's next one is
/// still exposing or on its way), so that the controller goes on without one instead of
/// waiting for a frame that is not coming. A free-running robot never sends it.
pub const NO_FRAME: &str = "no_frame";

/// The names of one robot's topics.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RobotLayout {
    namespace: String,
    arms: Vec<String>,
    arm_prefixes: Vec<String>,
    truth_topics: Vec<String>,
    joint_names: Vec<[String; 6]>,
    image: [String; 2],
    info: [String; 2],
    region_request: String,
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
        && !s.as_bytes()[0].is_ascii_digit()
}

fn check_arm_names(arms: &[String]) -> Result<(), HilError> {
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
    Ok(())
}

impl RobotLayout {
    /// The robot in namespace `namespace` (`PSM1` or `/PSM1`; ROS name rules: letters, digits,
    /// `_`, `/` between parts) with `arms` (names by the same rules, unique), as `ctwin serve`
    /// lays it out: ctwin's joint names, the arms' topics at the namespace (one arm) or under
    /// `/<ns>/<arm>`, the endoscope's under `/<ns>/camera`.
    pub fn new(namespace: &str, arms: Vec<String>) -> Result<Self, HilError> {
        let trimmed = namespace.trim_matches('/');
        if !trimmed.split('/').all(valid_name) {
            return Err(HilError::Name(format!(
                "namespace \"{namespace}\" is not a ROS namespace (letters, digits, '_', parts split by '/')"
            )));
        }
        check_arm_names(&arms)?;
        let namespace = format!("/{trimmed}");
        let one = arms.len() == 1;
        let arm_prefixes = arms
            .iter()
            .map(|a| {
                if one {
                    namespace.clone()
                } else {
                    format!("{namespace}/{a}")
                }
            })
            .collect();
        let truth_topics = truth_topics(&namespace, &arms);
        let cam = |leaf: &str| format!("{namespace}/camera/{leaf}");
        Ok(Self {
            image: [cam(camera::IMAGE[0]), cam(camera::IMAGE[1])],
            info: [cam(camera::INFO[0]), cam(camera::INFO[1])],
            region_request: cam(camera::REGION_REQUEST),
            joint_names: vec![JOINT_NAMES.map(String::from); arms.len()],
            namespace,
            arms,
            arm_prefixes,
            truth_topics,
        })
    }

    /// The robot of a robot-connection file for `scenario_arms`: the file's namespace is its
    /// own (node, truth topics), each `[arm]` gives an arm's namespace and joint names, and
    /// `[camera]` the endoscope's topics (the region requests, which only a lock-step robot
    /// reads, at `/<namespace>/camera/region_request`).
    pub fn configured(config: &RobotConfig, scenario_arms: &[String]) -> Result<Self, HilError> {
        let connections = config.for_arms(scenario_arms).map_err(HilError::Name)?;
        Self::connected(
            &config.namespace,
            scenario_arms.to_vec(),
            &connections,
            &config.camera,
        )
    }

    fn connected(
        namespace: &str,
        arms: Vec<String>,
        connections: &[ArmConnection],
        camera: &CameraConnection,
    ) -> Result<Self, HilError> {
        check_arm_names(&arms)?;
        if connections.len() != arms.len() {
            return Err(HilError::Name(format!(
                "{} arm connections for {} arms",
                connections.len(),
                arms.len()
            )));
        }
        Ok(Self {
            truth_topics: truth_topics(namespace, &arms),
            namespace: namespace.to_string(),
            arm_prefixes: connections.iter().map(|c| c.namespace.clone()).collect(),
            joint_names: connections.iter().map(|c| c.joint_names.clone()).collect(),
            arms,
            image: camera.image.clone(),
            info: camera.info.clone(),
            region_request: format!("{namespace}/camera/{}", camera::REGION_REQUEST),
        })
    }

    /// The same robot sending `CompressedImage`s on `<image topic>/compressed`, as
    /// `image_transport`'s compressed plugin names them.
    pub fn with_compressed_images(mut self) -> Self {
        for topic in &mut self.image {
            if !topic.ends_with("/compressed") {
                topic.push_str("/compressed");
            }
        }
        self
    }

    /// The namespace, with its leading `/`.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// The arms' names.
    pub fn arms(&self) -> &[String] {
        &self.arms
    }

    /// Arm `k`'s joint names, in `ψ`'s order.
    pub fn joint_names(&self, k: usize) -> &[String; 6] {
        &self.joint_names[k]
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

    /// Arm `k`'s topic `leaf` ([`arm`]).
    pub fn arm_topic(&self, k: usize, leaf: &str) -> String {
        format!("{}/{leaf}", self.arm_prefixes[k])
    }

    /// Lens `lens`'s image topic (0 left, 1 right).
    pub fn image_topic(&self, lens: usize) -> &str {
        &self.image[lens]
    }

    /// Whether lens `lens`'s images come as `sensor_msgs/CompressedImage`.
    pub fn image_compressed(&self, lens: usize) -> bool {
        self.image[lens].ends_with("/compressed")
    }

    /// Lens `lens`'s `camera_info` topic.
    pub fn info_topic(&self, lens: usize) -> &str {
        &self.info[lens]
    }

    /// The region requests' topic.
    pub fn region_request_topic(&self) -> &str {
        &self.region_request
    }

    /// Arm `k`'s twin-only truth topic.
    pub fn truth_topic(&self, k: usize) -> String {
        self.truth_topics[k].clone()
    }

    /// The twin-only task-state topic ([`TASK_STATE`]).
    pub fn task_topic(&self) -> String {
        format!("{}/twin/{TASK_STATE}", self.namespace)
    }

    /// The twin-only reset request topic ([`RESET`]).
    pub fn reset_topic(&self) -> String {
        format!("{}/twin/{RESET}", self.namespace)
    }

    /// The twin-only reset answer topic ([`RESET_DONE`]).
    pub fn reset_done_topic(&self) -> String {
        format!("{}/twin/{RESET_DONE}", self.namespace)
    }

    /// The twin-only no-frame topic ([`NO_FRAME`]).
    pub fn no_frame_topic(&self) -> String {
        format!("{}/twin/{NO_FRAME}", self.namespace)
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
            rows.push(row::<StringStamped>(
                self.arm_topic(k, arm::STATE_COMMAND),
                "controller",
            ));
            rows.push(row::<PoseStamped>(
                self.arm_topic(k, arm::TRACKER_POSE),
                "robot (--tracker)",
            ));
            rows.push(row::<PoseWithCovarianceStamped>(
                self.arm_topic(k, arm::TRACKER_POSE_COVARIANCE),
                "robot (--tracker)",
            ));
            rows.push(row::<PoseStamped>(self.truth_topic(k), "twin only"));
        }
        rows.push(row::<StringStamped>(self.task_topic(), "twin only"));
        rows.push(row::<StringStamped>(self.reset_topic(), "controller"));
        rows.push(row::<StringStamped>(self.reset_done_topic(), "twin only"));
        rows.push(row::<StringStamped>(self.no_frame_topic(), "twin only"));
        for lens in 0..2 {
            let image = self.image[lens].clone();
            rows.push(if self.image_compressed(lens) {
                row::<CompressedImage>(image, "robot")
            } else {
                row::<Image>(image, "robot")
            });
            rows.push(row::<CameraInfo>(self.info[lens].clone(), "robot"));
        }
        rows.push(row::<RegionRequest>(
            self.region_request.clone(),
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
        assert_eq!(l.image_topic(1), "/PSM1/camera/right/image_raw");
        assert_eq!(l.region_request_topic(), "/PSM1/camera/region_request");
        assert_eq!(l.truth_topic(0), "/PSM1/twin/truth_cp");
        assert_eq!(l.task_topic(), "/PSM1/twin/task_state");
        assert_eq!(l.reset_topic(), "/PSM1/twin/reset");
        assert_eq!(
            l.arm_topic(0, arm::TRACKER_POSE),
            "/PSM1/tracker/marker_pose"
        );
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
