//! One arm's share of a control cycle: steps 4–5 (joint state, controller, command) and the
//! lost marker's predicted region for the next frame's step 1.

use super::history::{ArmHistory, NotInHistory};
use super::{ArmCycle, ArmGoal, CycleCounters};
use crate::control::law::ControlOutput;
use crate::control::law::{ArmController, ControlInput, VisionPose};
use crate::driver::{JointState, ManipulatorDriver, Timestamp};
use crate::error::{CycleError, DriverError};
use crate::kinematics::ConfigurationRate;
use ctwin_geometry::Pose;
use ctwin_tracker::roi::LostMarkerRegion;
use ctwin_tracker::{MarkerEstimate, MarkerPoseSource, RoiHint};

/// One arm of the cycle: its controller, registration and what it remembers between frames.
pub(super) struct ArmLoop {
    pub(super) name: String,
    pub(super) marker_id: u32,
    pub(super) controller: Box<dyn ArmController>,
    /// `tc_T_ll`, the endoscope's registration (eq. 7).
    pub(super) tc_t_ll: Pose,
    /// `wm_T_tip`, the marker's installation (eq. 7).
    pub(super) wm_t_tip: Pose,
    pub(super) region: LostMarkerRegion,
    /// The lost marker's predicted region for the next frame.
    pub(super) hint: Option<RoiHint>,
    /// The last joint state read (what a failed read is held at).
    pub(super) last_measured: Option<JointState>,
    /// The rate the device runs: the last command it accepted.
    pub(super) running: ConfigurationRate,
    /// The stamped joint states heard and the commands sent.
    pub(super) history: ArmHistory,
}

/// This cycle's joint state of one arm.
#[derive(Clone, Copy, Debug)]
pub(super) enum Reading {
    /// Read now.
    Fresh(JointState),
    /// The read failed (transiently): held at the last one.
    Held(JointState),
}

/// What one arm's share of a cycle starts from.
pub(super) struct ArmStep<'a> {
    pub(super) goal: &'a ArmGoal,
    /// The tracker's result for its marker (`None` when no frame came).
    pub(super) estimate: Option<MarkerEstimate>,
    /// The frame repeats the last one (a frozen camera if the arm moved).
    pub(super) repeated: bool,
    /// A failed read of this cycle, for the record.
    pub(super) fault: Option<String>,
    /// The cycle's time (s): now, on the arms' clock.
    pub(super) time: f64,
    /// The new frame's stamp, when one came.
    pub(super) stamp: Option<Timestamp>,
    /// This arm's joint state of the cycle.
    pub(super) reading: Reading,
    /// The camera's measured period (s).
    pub(super) frame_period: f64,
}

impl ArmLoop {
    /// Read this arm's joint state (after any its driver heard since the last cycle, into
    /// the history). A failed read holds at the last one; with none ever read there is
    /// nothing to hold from.
    pub(super) fn read(
        &mut self,
        counters: &mut CycleCounters,
        driver: &mut dyn ManipulatorDriver,
    ) -> Result<(Reading, Option<String>), CycleError> {
        for js in driver.joint_states_heard() {
            self.history.push_state(&js);
        }
        match driver.measured_js() {
            Ok(measured) => {
                self.history.push_state(&measured);
                Ok((Reading::Fresh(measured), None))
            }
            Err(error @ DriverError::Transient(_)) => match self.last_measured {
                Some(last) => {
                    counters.driver_faults += 1;
                    Ok((Reading::Held(last), Some(format!("measured_js: {error}"))))
                }
                None => Err(CycleError::Driver {
                    arm: self.name.clone(),
                    error,
                }),
            },
            Err(error) => Err(CycleError::Driver {
                arm: self.name.clone(),
                error,
            }),
        }
    }

    /// Whether a frame stamped `stamp` is older than everything this arm's history holds.
    pub(super) fn too_old(&self, stamp: Timestamp) -> bool {
        self.history.oldest().is_none_or(|oldest| stamp < oldest)
    }

    /// Steps 4–5 for this arm: step the controller on the joint state read, command the
    /// driver, and predict the lost marker's region for the next frame.
    pub(super) fn step(
        &mut self,
        source: &dyn MarkerPoseSource,
        counters: &mut CycleCounters,
        driver: &mut dyn ManipulatorDriver,
        step: ArmStep<'_>,
    ) -> Result<ArmCycle, CycleError> {
        let mut step = step;
        let (measured, output) = self.control(counters, &mut step)?;
        let mut driver_fault = step.fault.take();
        self.command(counters, driver, &output, measured.stamp, &mut driver_fault)?;
        self.predict_region(source, &step.estimate, &output, step.time);
        Ok(ArmCycle {
            estimate: step.estimate,
            measured,
            output,
            driver_fault,
        })
    }

    /// Step 4: the controller's step on the joint state read. A frame that repeats the last
    /// one while the arm moved is a frozen camera, and its pose is not used. The frame's pose
    /// comes with the configuration at its stamp, from the history.
    fn control(
        &mut self,
        counters: &mut CycleCounters,
        step: &mut ArmStep<'_>,
    ) -> Result<(JointState, ControlOutput), CycleError> {
        let time = step.time;
        let controller_error = |error| CycleError::Controller {
            arm: self.name.clone(),
            error,
        };
        let measured = match step.reading {
            Reading::Held(last) => {
                step.estimate = None;
                return Ok((last, self.controller.hold(time).map_err(controller_error)?));
            }
            Reading::Fresh(measured) => measured,
        };
        let estimate = &mut step.estimate;
        // The same pixels again while this arm moved: the camera is frozen.
        let moved = self
            .last_measured
            .is_some_and(|m| m.position != measured.position);
        if step.repeated && moved {
            if estimate.as_ref().is_some_and(|e| e.ll_t_wm.is_some()) {
                counters.frozen_frames += 1;
            }
            *estimate = None;
        }
        self.last_measured = Some(measured);
        // Where the arm was at the frame's stamp: interpolated in the history; a stamp past
        // the newest state further than the command may carry it is on another clock, and
        // read as now.
        let (then, latency) = match step.stamp {
            Some(stamp) => match self.history.at(stamp) {
                Ok(q) => (
                    Some(q),
                    measured.stamp.0.saturating_sub(stamp.0) as f64 * 1e-9,
                ),
                Err(NotInHistory::TooNew) => (Some(measured.position), 0.0),
                Err(NotInHistory::TooOld | NotInHistory::Empty) => (None, 0.0),
            },
            None => (None, 0.0),
        };
        let vision = estimate.as_ref().zip(then).and_then(|(e, then)| {
            e.ll_t_wm.map(|ll_t_wm| VisionPose {
                stamp: step.stamp.expect("a frame"),
                ll_t_wm,
                tc_t_tip: self.tip_from_vision(&ll_t_wm),
                std: e.std,
                configuration_at_stamp: then,
            })
        });
        let input = ControlInput {
            time,
            latency: if vision.is_some() { latency } else { 0.0 },
            measured: &measured,
            vision,
            goal: step.goal,
            frame_arrived: step.stamp.is_some() && then.is_some(),
            frame_period: step.frame_period,
        };
        let output = self.controller.step(&input).map_err(controller_error)?;
        Ok((measured, output))
    }

    /// Step 5: command the rate. A refused command leaves the device at its last rate; the
    /// controller is told, and the next command is bounded from that one. Any other failure (a
    /// device gone, a command refused as non-finite) still ends the cycle.
    fn command(
        &mut self,
        counters: &mut CycleCounters,
        driver: &mut dyn ManipulatorDriver,
        output: &ControlOutput,
        stamp: Timestamp,
        driver_fault: &mut Option<String>,
    ) -> Result<(), CycleError> {
        match driver.servo_jv(&ConfigurationRate(output.rate)) {
            Ok(()) => {
                self.running = ConfigurationRate(output.rate);
                self.history.push_command(stamp, output.rate);
            }
            Err(error @ DriverError::Transient(_)) => {
                counters.driver_faults += 1;
                *driver_fault = Some(format!("servo_jv: {error}"));
                self.controller.command_refused(self.running.0);
            }
            Err(error) => {
                return Err(CycleError::Driver {
                    arm: self.name.clone(),
                    error,
                });
            }
        }
        Ok(())
    }

    /// The lost marker's region for the next frame (step 1 of the next cycle), from the
    /// vision-anchored pose, or from the nominal kinematics once vision vouches for none.
    fn predict_region(
        &mut self,
        source: &dyn MarkerPoseSource,
        estimate: &Option<MarkerEstimate>,
        output: &ControlOutput,
        time: f64,
    ) {
        let seen = estimate.as_ref().is_some_and(|e| e.ll_t_wm.is_some());
        self.region.update(seen, time);
        let (tip, anchored) = match self.controller.anchor() {
            Some(tip) => (tip, true),
            None => (output.current, false),
        };
        self.hint = self.region.hint(
            source,
            self.marker_id,
            &self.marker_from_tip(&tip),
            self.region.margin(time, anchored),
        );
    }

    /// Eq. (7): `tc_T_tip` from the tracker's `ll_T_wm`.
    pub(super) fn tip_from_vision(&self, ll_t_wm: &Pose) -> Pose {
        self.tc_t_ll * *ll_t_wm * self.wm_t_tip
    }

    /// The inverse of eq. (7): `ll_T_wm` of the tip at `tc_t_tip`.
    fn marker_from_tip(&self, tc_t_tip: &Pose) -> Pose {
        self.tc_t_ll.inverse() * *tc_t_tip * self.wm_t_tip.inverse()
    }
}
