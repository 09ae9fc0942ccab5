use crate::error::DriverError;
use crate::kinematics::{Configuration, ConfigurationRate};
use crate::pose::Pose;
use image::RgbImage;
use serde::{Deserialize, Serialize};

/// A time stamp on the driver's clock (ns since an arbitrary epoch), as MCAP stores it.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub struct Timestamp(pub u64);

impl Timestamp {
    /// From seconds; `None` for negative, non-finite or out-of-range values.
    pub fn from_secs_f64(secs: f64) -> Option<Self> {
        let ns = (secs * 1e9).round();
        (secs.is_finite() && secs >= 0.0 && ns < u64::MAX as f64).then_some(Self(ns as u64))
    }

    /// In seconds.
    pub fn as_secs_f64(&self) -> f64 {
        self.0 as f64 * 1e-9
    }
}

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

    /// CRTK `servo_jp`: move to configuration `goal` as fast as the device allows.
    fn servo_jp(&mut self, goal: &Configuration) -> Result<(), DriverError>;

    /// CRTK `servo_jv`: move at configuration rate `rate` until the next command.
    fn servo_jv(&mut self, rate: &ConfigurationRate) -> Result<(), DriverError>;

    /// CRTK `measured_cp`: `tc_T_tip` from a sensor of the device itself, if it has one (a
    /// simulator can give its ground truth here; most hardware gives `None`).
    fn measured_cp(&mut self) -> Result<Option<Pose>, DriverError> {
        Ok(None)
    }
}

/// One synchronised exposure of both lenses of the stereo endoscope.
#[derive(Clone, Debug, PartialEq)]
pub struct StereoFrame {
    /// Mid-exposure time.
    pub stamp: Timestamp,
    /// Frame counter of the source; gaps mean dropped frames.
    pub sequence: u64,
    /// Left-lens image (sRGB, 8 bit).
    pub left: RgbImage,
    /// Right-lens image (sRGB, 8 bit).
    pub right: RgbImage,
}

/// A source of stereo frames: a renderer, a capture card, a recording.
pub trait StereoFrameSource {
    /// The next frame; [`DriverError::EndOfStream`] when there is none.
    fn next_stereo_frame(&mut self) -> Result<StereoFrame, DriverError>;
}
