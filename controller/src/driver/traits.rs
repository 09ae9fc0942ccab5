use crate::error::DriverError;
use crate::kinematics::{Configuration, ConfigurationRate};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
pub use ctwin_geometry::frame::{StereoFrame, Timestamp};
use ctwin_geometry::grey::Rect;
use serde::{Deserialize, Serialize};

/// CRTK `measured_js`: the configuration `ψ` as the robot measures it (its encoders), with
/// its rate when the device reports one.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// When it was measured.
    pub stamp: Timestamp,
    /// Measured configuration (rad, m).
    pub position: Configuration,
    /// Measured configuration rate, if known (rad/s, m/s).
    pub velocity: Option<ConfigurationRate>,
}

/// CRTK `jaw/measured_js`: the gripper's opening as the instrument measures it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JawState {
    /// When it was measured.
    pub stamp: Timestamp,
    /// Opening angle between the jaws (rad; 0 closed).
    pub position: f64,
    /// Its rate, if known (rad/s).
    pub velocity: Option<f64>,
    /// The torque its actuator closes the jaws with, if known (N m; `sensor_msgs/JointState`'s
    /// effort): what a gripper reports while it squeezes something.
    pub effort: Option<f64>,
}

/// A continuum manipulator as the controller sees it.
///
/// Commands are set-points for the device's own low-level loop; they return once accepted,
/// not once reached. A driver must refuse non-finite commands and positions outside its
/// joint limits with a [`DriverError`] rather than clamp silently.
pub trait ManipulatorDriver {
    /// A short name for logs (`"psm1"`, `"sim-left"`).
    fn name(&self) -> &str;

    /// CRTK `measured_js`: the current measured configuration.
    fn measured_js(&mut self) -> Result<JointState, DriverError>;

    /// The joint states the driver heard since the last call, oldest first, for the cycle's
    /// stamped history: a robot that streams its states faster than the cycle reads them (or
    /// before the first cycle, while it was brought up) hands them over here, so that a frame
    /// exposed back then can still be judged. A driver that keeps none returns none.
    fn joint_states_heard(&mut self) -> Vec<JointState> {
        Vec::new()
    }

    /// CRTK `servo_jp`: move to configuration `goal` as fast as the device allows.
    fn servo_jp(&mut self, goal: &Configuration) -> Result<(), DriverError>;

    /// CRTK `servo_jv`: move at configuration rate `rate` until the next command.
    fn servo_jv(&mut self, rate: &ConfigurationRate) -> Result<(), DriverError>;

    /// CRTK `measured_cp`: `tc_T_tip` from a sensor of the device itself, if it has one (a
    /// simulator can give its ground truth here; most hardware gives `None`).
    fn measured_cp(&mut self) -> Result<Option<Pose>, DriverError> {
        Ok(None)
    }

    /// CRTK `jaw/measured_js`: the gripper's opening; `None` for an instrument without a jaw
    /// (the default).
    fn jaw_measured_js(&mut self) -> Result<Option<JawState>, DriverError> {
        Ok(None)
    }

    /// CRTK `jaw/servo_jp`: open the gripper to `angle` (rad; 0 closed), as fast as it goes.
    /// A non-finite or out-of-range angle is refused; an instrument without a jaw refuses
    /// every command ([`DriverError::Unsupported`], the default).
    fn jaw_servo_jp(&mut self, angle: f64) -> Result<(), DriverError> {
        let _ = angle;
        Err(DriverError::Unsupported("jaw/servo_jp"))
    }
}

/// A source of stereo frames: a renderer, a capture card, a recording, a robot over a
/// transport.
pub trait StereoFrameSource {
    /// The calibration the images are to be read with (the tracker's rig). It may differ from
    /// the optics that made them (a twin can give the tracker a deliberately wrong one).
    fn rig(&self) -> &StereoRig;

    /// Ask for only `regions` (full-frame pixels, left and right) of the next frame. A source
    /// may honour it (a region read-out, a renderer that draws only those pixels) or ignore it
    /// and send whole frames, as most cameras do; the tracker reads whatever it gets. The
    /// default ignores it.
    fn request_regions(&mut self, regions: &[Rect; 2]) {
        let _ = regions;
    }

    /// The same request as the rectangles it is made of (per lens, one per marker, say), for
    /// a source that can read several out: what lies between them may then be anything (the
    /// tracker does not read it). The default asks for their bounding boxes.
    fn request_region_parts(&mut self, parts: &[Vec<Rect>; 2]) {
        let bounds = parts.each_ref().map(|p| Rect::bounding(p));
        self.request_regions(&bounds);
    }

    /// The next frame. `Ok(None)` when this cycle's frame did not come (a dropped or late
    /// frame: the cycle runs without vision); [`DriverError::EndOfStream`] when no more will.
    fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError>;
}
