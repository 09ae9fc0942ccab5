//! The devices of a replay: the recorded frames as a [`StereoFrameSource`] (a camera that
//! sends what it sent then, whatever it is asked), and each arm's recorded joint states as a
//! [`ManipulatorDriver`] that plays them back and keeps what it is commanded.

use super::reader::RecordedFrame;
use ctwin_controller::DriverError;
use ctwin_controller::driver::{
    JointState, ManipulatorDriver, StereoFrame, StereoFrameSource, Timestamp,
};
use ctwin_controller::kinematics::{Configuration, ConfigurationRate};
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::{GreyImage, Rect};
use std::collections::VecDeque;

/// Recorded frames played in order; a frame recorded without images does not come (the
/// cycle runs without vision, as it would have if the camera had dropped it).
pub struct RecordedFrames {
    rig: StereoRig,
    frames: VecDeque<RecordedFrame>,
}

impl RecordedFrames {
    /// `frames` read with the recorded calibration `rig`.
    pub fn new(rig: StereoRig, frames: Vec<RecordedFrame>) -> Self {
        Self {
            rig,
            frames: frames.into(),
        }
    }
}

impl RecordedFrames {
    /// Drop the next frame unread.
    pub fn skip(&mut self) {
        self.frames.pop_front();
    }
}

impl StereoFrameSource for RecordedFrames {
    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError> {
        let frame = self.frames.pop_front().ok_or(DriverError::EndOfStream)?;
        // A cycle that read no frame (a camera on its own clock between its frames), or one
        // whose images were not recorded: no frame comes.
        let (Some(stamp), Some((left, right))) = (frame.info.frame_stamp(), &frame.images) else {
            return Ok(None);
        };
        let [w, h] = frame.info.frame_size;
        let grey = |img: &image::DynamicImage, r: [i32; 4]| {
            let rect = Rect {
                x0: r[0],
                y0: r[1],
                x1: r[2],
                y1: r[3],
            };
            if (rect.width() as u32, rect.height() as u32) != (img.width(), img.height())
                || r[0] < 0
                || r[1] < 0
            {
                return Err(DriverError::Device(format!(
                    "recorded image {}×{} does not fill its region {r:?}",
                    img.width(),
                    img.height()
                )));
            }
            // Grey as the camera sent it (8 bit), or a colour recording converted as the
            // twin's colour path does.
            let (x, y) = (r[0] as u32, r[1] as u32);
            match img {
                image::DynamicImage::ImageLuma8(g) => GreyImage::region_from_luma(g, w, h, x, y),
                other => GreyImage::region_from_rgb(&other.to_rgb8(), w, h, x, y),
            }
            .ok_or_else(|| {
                DriverError::Device(format!(
                    "recorded region {r:?} is outside the {w}×{h} frame"
                ))
            })
        };
        let [rl, rr] = frame.info.regions;
        StereoFrame::new(
            Timestamp(stamp),
            frame.info.sequence,
            grey(left, rl)?,
            grey(right, rr)?,
        )
        .map(Some)
        .map_err(DriverError::from)
    }
}

/// An arm that reports the joint state recorded for the current cycle and keeps the last
/// command it was given.
pub struct RecordedArm {
    name: String,
    state: Option<JointState>,
    /// The last `servo_jv` rate.
    pub commanded: Option<ConfigurationRate>,
}

impl RecordedArm {
    /// Arm `name`, with no state until [`play`](Self::play).
    pub fn new(name: &str) -> Self {
        Self {
            name: name.to_string(),
            state: None,
            commanded: None,
        }
    }

    /// The joint state to report for the next cycle.
    pub fn play(&mut self, state: JointState) {
        self.state = Some(state);
        self.commanded = None;
    }
}

impl ManipulatorDriver for RecordedArm {
    fn name(&self) -> &str {
        &self.name
    }

    fn measured_js(&mut self) -> Result<JointState, DriverError> {
        self.state.ok_or_else(|| {
            DriverError::Device(format!("no recorded joint state for {}", self.name))
        })
    }

    fn servo_jp(&mut self, goal: &Configuration) -> Result<(), DriverError> {
        // A recording cannot move; a position command is accepted and compared with nothing.
        if !goal.is_finite() {
            return Err(DriverError::NonFinite { what: "servo_jp" });
        }
        Ok(())
    }

    fn servo_jv(&mut self, rate: &ConfigurationRate) -> Result<(), DriverError> {
        if !rate.0.iter().all(|v| v.is_finite()) {
            return Err(DriverError::NonFinite { what: "servo_jv" });
        }
        self.commanded = Some(*rate);
        Ok(())
    }
}
