//! Tiny in-memory implementations of the driver traits, for tests and examples.

use super::{JointState, ManipulatorDriver, StereoFrame, StereoFrameSource, Timestamp};
use crate::error::DriverError;
use crate::kinematics::{Configuration, ConfigurationRate, JointLimits};
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::Rect;
use std::collections::VecDeque;

/// An ideal manipulator: positions are reached at once, velocities are integrated exactly by
/// [`advance`](Self::advance), and both stay inside the joint limits.
#[derive(Clone, Debug)]
pub struct InMemoryManipulator {
    name: String,
    limits: JointLimits,
    position: Configuration,
    velocity: ConfigurationRate,
    /// Seconds passed: the clock is this to the nearest ns.
    elapsed: f64,
    clock: Timestamp,
}

impl InMemoryManipulator {
    /// A manipulator at `start` (which must lie within `limits`).
    pub fn new(name: &str, limits: JointLimits, start: Configuration) -> Result<Self, DriverError> {
        check_position_command(&limits, &start)?;
        Ok(Self {
            name: name.to_string(),
            limits,
            position: start,
            velocity: ConfigurationRate::default(),
            elapsed: 0.0,
            clock: Timestamp(0),
        })
    }

    /// Let `dt` seconds pass: integrate the commanded rate, stopping at the limits. Time never
    /// runs backwards: a negative or non-finite `dt` does nothing.
    pub fn advance(&mut self, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let next = *self.position.as_vector() + self.velocity.0 * dt;
        self.position = self.limits.clamp(&Configuration::from_vector(next));
        self.elapsed += dt;
        self.clock = Timestamp((self.elapsed * 1e9).round() as u64);
    }
}

/// The check every driver owes a position command: finite and within the joint limits.
pub fn check_position_command(limits: &JointLimits, q: &Configuration) -> Result<(), DriverError> {
    if !q.is_finite() {
        return Err(DriverError::NonFinite { what: "servo_jp" });
    }
    if !limits.contains(q) {
        return Err(DriverError::OutOfLimits(format!(
            "{q:?} outside {limits:?}"
        )));
    }
    Ok(())
}

impl ManipulatorDriver for InMemoryManipulator {
    fn name(&self) -> &str {
        &self.name
    }

    fn measured_js(&mut self) -> Result<JointState, DriverError> {
        Ok(JointState {
            stamp: self.clock,
            position: self.position,
            velocity: Some(self.velocity),
        })
    }

    fn servo_jp(&mut self, goal: &Configuration) -> Result<(), DriverError> {
        check_position_command(&self.limits, goal)?;
        self.position = *goal;
        self.velocity = ConfigurationRate::default();
        Ok(())
    }

    fn servo_jv(&mut self, rate: &ConfigurationRate) -> Result<(), DriverError> {
        if !rate.0.iter().all(|v| v.is_finite()) {
            return Err(DriverError::NonFinite { what: "servo_jv" });
        }
        self.velocity = *rate;
        Ok(())
    }
}

/// A queue of prepared stereo frames (`None`: a frame that does not come), seen through `rig`.
#[derive(Clone, Debug)]
pub struct InMemoryStereoSource {
    rig: StereoRig,
    frames: VecDeque<Option<StereoFrame>>,
    /// The regions asked for before each frame, oldest first.
    pub requests: Vec<[Rect; 2]>,
}

impl InMemoryStereoSource {
    /// A source that plays `frames` in order, then ends.
    pub fn new(rig: StereoRig, frames: impl IntoIterator<Item = Option<StereoFrame>>) -> Self {
        Self {
            rig,
            frames: frames.into_iter().collect(),
            requests: Vec::new(),
        }
    }
}

impl StereoFrameSource for InMemoryStereoSource {
    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    fn request_regions(&mut self, regions: &[Rect; 2]) {
        self.requests.push(*regions);
    }

    fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError> {
        self.frames.pop_front().ok_or(DriverError::EndOfStream)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctwin_geometry::grey::GreyImage;
    use nalgebra::Vector6;

    /// One cycle of a toy joint-space loop that talks only through the trait, as the
    /// controller will.
    fn control_cycle(robot: &mut dyn ManipulatorDriver, goal: &Configuration, gain: f64) {
        let js = robot.measured_js().unwrap();
        let rate = (goal.as_vector() - js.position.as_vector()) * gain;
        robot.servo_jv(&ConfigurationRate(rate)).unwrap();
    }

    #[test]
    fn a_loop_through_the_traits_converges() {
        let start = Configuration::new(0.0, 0.05, 0.0, 0.0, 0.0, 0.0);
        let goal = Configuration::new(0.3, 0.06, 0.5, 1.0, -0.4, 0.2);
        let mut robot = InMemoryManipulator::new("mem", JointLimits::default(), start).unwrap();
        for _ in 0..200 {
            control_cycle(&mut robot, &goal, 10.0);
            robot.advance(0.01);
        }
        let reached = robot.measured_js().unwrap();
        assert!((reached.position.as_vector() - goal.as_vector()).norm() < 1e-6);
        assert_eq!(reached.stamp, Timestamp(2_000_000_000));
        assert_eq!(robot.measured_cp().unwrap(), None);
    }

    #[test]
    fn bad_commands_are_refused() {
        let limits = JointLimits::default();
        let mut robot = InMemoryManipulator::new(
            "mem",
            limits,
            Configuration::new(0.0, 0.05, 0.0, 0.0, 0.0, 0.0),
        )
        .unwrap();
        let outside = Configuration::new(0.0, 0.5, 0.0, 0.0, 0.0, 0.0);
        assert!(matches!(
            robot.servo_jp(&outside),
            Err(DriverError::OutOfLimits(_))
        ));
        let mut nan = Vector6::zeros();
        nan[2] = f64::NAN;
        assert!(robot.servo_jv(&ConfigurationRate(nan)).is_err());
        // Integration stops at the limit.
        robot
            .servo_jv(&ConfigurationRate(Vector6::new(
                0.0, 1.0, 0.0, 0.0, 0.0, 0.0,
            )))
            .unwrap();
        robot.advance(1.0);
        assert_eq!(robot.measured_js().unwrap().position.feed(), limits.feed[1]);
        // Time does not run backwards.
        let before = robot.measured_js().unwrap();
        robot.advance(-1.0);
        robot.advance(f64::NAN);
        assert_eq!(robot.measured_js().unwrap(), before);
    }

    #[test]
    fn timestamps_refuse_what_is_not_a_time() {
        assert_eq!(
            Timestamp::from_secs_f64(1.5),
            Some(Timestamp(1_500_000_000))
        );
        assert_eq!(Timestamp::from_secs_f64(-1e-3), None);
        assert_eq!(Timestamp::from_secs_f64(f64::NAN), None);
        assert_eq!(Timestamp::from_secs_f64(1e30), None);
        assert!((Timestamp(2_500_000_000).as_secs_f64() - 2.5).abs() < 1e-15);
    }

    #[test]
    fn stereo_source_plays_its_frames_then_ends() {
        let frame = |i: u64| {
            StereoFrame::new(
                Timestamp(i * 16_666_667),
                i,
                GreyImage::blank(4, 2),
                GreyImage::blank(4, 2),
            )
            .ok()
        };
        let mut source =
            InMemoryStereoSource::new(StereoRig::default_endoscope(), (0..3).map(frame));
        for i in 0..3 {
            assert_eq!(source.next_stereo_frame().unwrap().unwrap().sequence(), i);
        }
        assert_eq!(source.next_stereo_frame(), Err(DriverError::EndOfStream));
        // Images of frames of different sizes are not one stereo frame.
        assert!(
            StereoFrame::new(
                Timestamp(0),
                0,
                GreyImage::blank(4, 2),
                GreyImage::blank(4, 3)
            )
            .is_err()
        );
    }
}
