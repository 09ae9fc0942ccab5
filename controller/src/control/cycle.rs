//! The control cycle of docs/design.md §1 and the paper's Fig. 9, for any number of arms seen by one
//! stereo endoscope, against the driver traits only: the same cycle closes the loop on the
//! twin, on a recording and on a robot over a transport.
//!
//! One [`ControlCycle::step`]:
//! 1. ask the frame source for the regions the trackers need: each marker's region from the
//!    last frame (§III.A.1), or, for a lost marker, the region its arm's kinematics predicts;
//! 2. take the newest stereo frame that has arrived, if any, and read every arm's joint state:
//!    the cycle's time is now, the joint states' stamp, whatever the camera's clock;
//! 3. track every arm's marker in the frame (§III); a frame not newer than the last, or older
//!    than every joint state kept, is dropped and counted, never waited on;
//! 4. step each arm's pose controller (§IV.B) at now, with the frame's pose and the
//!    configuration at the frame's mid-exposure stamp (from a stamped history of joint states
//!    and commands), so that a frame one or two periods old is judged against what the arm
//!    was doing then and its correction carried to now;
//! 5. command each arm's driver (`servo_jv`).
//!
//! The cycle also measures the camera's timing (period, latency and its spread) from the
//! frames' stamps and arrivals, and hands it to the controllers, whose gains may follow it.

use super::law::ArmController;
use super::law::{ArmGoal, ArmSetup, ControlOutput};
use crate::driver::{JointState, ManipulatorDriver, StereoFrame, StereoFrameSource, Timestamp};
use crate::error::CycleError;
use crate::kinematics::ConfigurationRate;
use ctwin_assets::catalog::MarkerDesign;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::Rect;
use ctwin_tracker::roi::LostMarkerRegion;
use ctwin_tracker::{MarkerEstimate, MarkerPoseSource, RoiHint, TrackTimings, TrackerConfig};

mod arm_loop;
mod history;
use super::timing::{CameraTiming, TimingMonitor};
use arm_loop::{ArmLoop, ArmStep, Reading};

/// How a cycle went.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CycleOutcome {
    /// A frame came, was tracked, and every arm was commanded.
    Stepped,
    /// No new frame came this cycle: every arm was stepped without vision.
    FrameMissing,
    /// The frame was not newer than the last: dropped, every arm stepped without it.
    FrameStale,
    /// The frame was older than every joint state kept (it cannot be judged): dropped, every
    /// arm stepped without it.
    FrameTooOld,
    /// No frame has come yet: the joint states are kept, every arm told to hold.
    NotStarted,
    /// No joint state newer than the last cycle's has come for longer than the cycle may
    /// carry the joints by its commands (a free-running robot whose states lag or stopped):
    /// nothing is commanded (the robot keeps the last command, and its watchdog holds it when
    /// this lasts), the cycle's clock does not run ahead of the robot's, and a frame that
    /// came is kept for the next cycle.
    StatesStalled,
}

/// One arm's share of a cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmCycle {
    /// The tracker's result for its marker (`None` when no frame came).
    pub estimate: Option<MarkerEstimate>,
    /// The configuration the controller started from.
    pub measured: JointState,
    /// What the controller decided and commanded.
    pub output: ControlOutput,
    /// A driver call of this arm that failed this cycle (the cycle rode it out).
    pub driver_fault: Option<String>,
}

/// A cycle's record.
#[derive(Clone, Debug, PartialEq)]
pub struct CycleReport {
    /// What happened.
    pub outcome: CycleOutcome,
    /// The cycle's stamp: now, the newest joint state's (on the arms' clock).
    pub stamp: Timestamp,
    /// The frame's mid-exposure stamp, when a frame was tracked.
    pub frame_stamp: Option<Timestamp>,
    /// The cycle's time: seconds since the first joint state the cycle heard.
    pub time: f64,
    /// The frame's sequence number, when a frame came.
    pub sequence: Option<u64>,
    /// The regions asked of the source (left, right).
    pub regions: [Rect; 2],
    /// One per arm, in the cycle's order; empty unless stepped or missing.
    pub arms: Vec<ArmCycle>,
    /// Every arm's joint state the cycle read (held at the last one where a read failed), in
    /// every outcome: a recording of the cycles that commanded nothing (before the first
    /// frame) keeps the states a replay's history needs to judge the first frame by.
    pub measured: Vec<JointState>,
    /// Wall time of the cycle's stages.
    pub timings: CycleTimings,
}

/// Wall time of one cycle's stages (s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CycleTimings {
    /// Waiting for the frame source (a renderer renders in here).
    pub frame: f64,
    /// Tracking every marker.
    pub track: f64,
    /// The tracker's own stages of that (per lens; zero when no frame was tracked).
    pub tracker: TrackTimings,
    /// Every arm's controller and command.
    pub control: f64,
}

/// Counts over the cycle's life.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CycleCounters {
    /// Cycles that commanded the arms.
    pub stepped: u64,
    /// Frames tracked.
    pub frames: u64,
    /// Cycles without a new frame (a camera slower than the loop has many).
    pub missing_frames: u64,
    /// Frames dropped for being older than (or as old as) the last.
    pub stale_frames: u64,
    /// Frames dropped for being older than every joint state kept (a camera later than the
    /// history reaches, or a first frame exposed before the first state was heard).
    pub too_old_frames: u64,
    /// Frames whose pixels repeat the last frame's exactly while an arm moved: a frozen camera
    /// (sensor noise makes two real exposures differ); their poses are not used.
    pub frozen_frames: u64,
    /// Driver calls that failed and were ridden out (`measured_js` held, `servo_jv` refused).
    pub driver_faults: u64,
    /// Cycles skipped because no joint state newer than the last had come for too long
    /// ([`CycleOutcome::StatesStalled`]).
    pub states_stalled: u64,
}

/// What step 3 made of the source's answer.
struct Tracked {
    outcome: CycleOutcome,
    /// The frame's stamp and sequence number, when it was tracked.
    frame: Option<(Timestamp, u64)>,
    /// Every marker's estimate (`None`: no frame tracked).
    estimates: Option<Vec<MarkerEstimate>>,
    /// The frame's pixels repeat the last frame's exactly.
    repeated: bool,
}

/// Wall-clock laps of a cycle's stages.
struct Laps(std::time::Instant);

impl Laps {
    fn start() -> Self {
        Self(std::time::Instant::now())
    }

    /// Seconds since the last lap (or the start).
    fn lap(&mut self) -> f64 {
        let now = std::time::Instant::now();
        let s = (now - self.0).as_secs_f64();
        self.0 = now;
        s
    }
}

/// The control cycle of every arm under one endoscope.
pub struct ControlCycle {
    source: Box<dyn MarkerPoseSource>,
    arms: Vec<ArmLoop>,
    nominal_dt: f64,
    /// The first joint state's stamp: the cycle's time is counted from it.
    first_stamp: Option<Timestamp>,
    /// The last cycle's stamp (now, then).
    last_stamp: Option<Timestamp>,
    /// A frame that came in a cycle whose joint states had stalled, for the next cycle.
    held_frame: Option<StereoFrame>,
    /// The last tracked frame's stamp.
    last_frame_stamp: Option<Timestamp>,
    /// A digest of the last tracked frame's pixels (frozen-camera check).
    last_frame_digest: Option<u64>,
    counters: CycleCounters,
    /// The camera's timing as measured.
    timing: TimingMonitor,
}

impl ControlCycle {
    /// A cycle for `arms` seen through `rig` (the frame source's calibration) by ctwin's
    /// tracker. Names and marker ids must be unique and every arm's nominal period the same;
    /// each arm's controller is built by [`crate::plugin::build_controller`].
    pub fn new(
        rig: StereoRig,
        arms: Vec<ArmSetup>,
        tracker_config: TrackerConfig,
    ) -> Result<Self, CycleError> {
        Self::with_marker_source_named(rig, arms, tracker_config, None)
    }

    /// [`new`](Self::new) with the marker source registered as `name` (`None` or `"ctwin"`:
    /// ctwin's tracker).
    pub fn with_marker_source_named(
        rig: StereoRig,
        arms: Vec<ArmSetup>,
        tracker_config: TrackerConfig,
        name: Option<&str>,
    ) -> Result<Self, CycleError> {
        arms.first().ok_or(CycleError::NoArms)?;
        let designs: Vec<MarkerDesign> = arms.iter().map(|a| a.marker.clone()).collect();
        let source =
            ctwin_tracker::registry::build_marker_source(name, rig, &designs, tracker_config)?;
        Self::with_marker_source(arms, source)
    }

    /// A cycle for `arms` whose markers `source` tracks (its rig is the frame source's
    /// calibration; it must track every arm's marker).
    pub fn with_marker_source(
        arms: Vec<ArmSetup>,
        source: Box<dyn MarkerPoseSource>,
    ) -> Result<Self, CycleError> {
        let first = arms.first().ok_or(CycleError::NoArms)?;
        let nominal_dt = first.config.dt;
        for (k, a) in arms.iter().enumerate() {
            if arms[..k].iter().any(|o| o.name == a.name) {
                return Err(CycleError::DuplicateArm(a.name.clone()));
            }
            if a.config.dt != nominal_dt {
                return Err(CycleError::Periods {
                    arm: a.name.clone(),
                    dt: a.config.dt,
                    first: nominal_dt,
                });
            }
        }
        for (k, a) in arms.iter().enumerate() {
            if arms[..k].iter().any(|o| o.marker.id == a.marker.id) {
                return Err(CycleError::Tracker(
                    ctwin_tracker::TrackerError::DuplicateMarker(a.marker.id),
                ));
            }
        }
        let arms = arms
            .into_iter()
            .map(|a| {
                Ok(ArmLoop {
                    marker_id: a.marker.id,
                    controller: crate::plugin::build_controller(&a).map_err(|e| {
                        CycleError::Controller {
                            arm: a.name.clone(),
                            error: e,
                        }
                    })?,
                    tc_t_ll: a.tc_t_ll,
                    wm_t_tip: a.wm_t_tip,
                    name: a.name,
                    region: LostMarkerRegion::default(),
                    hint: None,
                    last_measured: None,
                    running: ConfigurationRate(nalgebra::Vector6::zeros()),
                    history: Default::default(),
                })
            })
            .collect::<Result<_, CycleError>>()?;
        Ok(Self {
            source,
            arms,
            nominal_dt,
            first_stamp: None,
            last_stamp: None,
            held_frame: None,
            last_frame_stamp: None,
            last_frame_digest: None,
            counters: CycleCounters::default(),
            timing: TimingMonitor::default(),
        })
    }

    /// The arms' names, in order.
    pub fn arm_names(&self) -> impl Iterator<Item = &str> {
        self.arms.iter().map(|a| a.name.as_str())
    }

    /// Arm `k`'s controller (its law, mode, anchor).
    pub fn controller(&self, k: usize) -> Option<&dyn ArmController> {
        self.arms.get(k).map(|a| a.controller.as_ref())
    }

    /// Eq. (7) for arm `k`: `tc_T_tip` from the tracker's `ll_T_wm`, with its registration.
    pub fn tip_from_vision(&self, k: usize, ll_t_wm: &Pose) -> Option<Pose> {
        self.arms.get(k).map(|a| a.tip_from_vision(ll_t_wm))
    }

    /// The marker-pose source.
    pub fn marker_source(&self) -> &dyn MarkerPoseSource {
        self.source.as_ref()
    }

    /// Counts so far.
    pub fn counters(&self) -> CycleCounters {
        self.counters
    }

    /// The camera's timing as measured so far (once two frames have come).
    pub fn camera_timing(&self) -> Option<CameraTiming> {
        self.timing.timing()
    }

    /// Run one cycle: `drivers[k]` and `goals[k]` belong to arm `k`.
    pub fn step(
        &mut self,
        source: &mut dyn StereoFrameSource,
        drivers: &mut [&mut dyn ManipulatorDriver],
        goals: &[ArmGoal],
    ) -> Result<CycleReport, CycleError> {
        let n = self.arms.len();
        if drivers.len() != n || goals.len() != n {
            return Err(CycleError::ArmCount {
                arms: n,
                drivers: drivers.len(),
                goals: goals.len(),
            });
        }
        let mut laps = Laps::start();
        let mut timings = CycleTimings::default();
        // 1. The regions the trackers need.
        let hints: Vec<RoiHint> = self.arms.iter().filter_map(|a| a.hint).collect();
        let parts = self.source.regions_wanted(&hints);
        let regions = parts.each_ref().map(|p| Rect::bounding(p));
        source.request_region_parts(&parts);
        // 2. The newest frame, and every arm's joint state: now.
        let frame = self.newest_frame(source)?;
        timings.frame = laps.lap();
        let readings = self.read_arms(drivers)?;
        let measured: Vec<JointState> = readings
            .iter()
            .map(|(r, _)| match r {
                Reading::Fresh(js) | Reading::Held(js) => *js,
            })
            .collect();
        let stamp = match self.now(&readings, frame.as_ref()) {
            Ok(stamp) => stamp,
            Err(last) => {
                // The states stalled: the frame is kept for the cycle they come back in.
                self.held_frame = frame.or(self.held_frame.take());
                self.counters.states_stalled += 1;
                return Ok(CycleReport {
                    outcome: CycleOutcome::StatesStalled,
                    stamp: last,
                    frame_stamp: None,
                    time: self.seconds(last),
                    sequence: None,
                    regions,
                    arms: Vec::new(),
                    measured,
                    timings,
                });
            }
        };
        self.first_stamp.get_or_insert(stamp);
        // 3. Track every marker in it.
        let tracked = self.track_frame(frame, stamp, &hints, &mut timings)?;
        timings.track = laps.lap();
        let time = self.seconds(stamp);
        let report = |outcome, arms, timings| CycleReport {
            outcome,
            stamp,
            frame_stamp: tracked.frame.map(|(s, _)| s),
            time,
            sequence: tracked.frame.map(|(_, q)| q),
            regions,
            arms,
            measured: measured.clone(),
            timings,
        };
        if self.last_frame_stamp.is_none() {
            let outcome = self.hold_before_the_first_frame(drivers, tracked.outcome);
            return Ok(report(outcome, Vec::new(), timings));
        }
        self.last_stamp = Some(stamp);
        // 4–5. Each arm's controller and command.
        let arms = self.step_arms(drivers, goals, readings, &tracked, time)?;
        self.counters.stepped += 1;
        timings.control = laps.lap();
        Ok(report(tracked.outcome, arms, timings))
    }

    /// Step 2's frame: the source's newest, or a frame kept from a stalled cycle unless a
    /// newer one came since.
    fn newest_frame(
        &mut self,
        source: &mut dyn StereoFrameSource,
    ) -> Result<Option<StereoFrame>, CycleError> {
        let frame = source.next_stereo_frame().map_err(CycleError::Source)?;
        Ok(match self.held_frame.take() {
            Some(held) => Some(frame.filter(|f| f.stamp() > held.stamp()).unwrap_or(held)),
            None => frame,
        })
    }

    /// Step 2's joint states: every arm's reading and the fault it met, if any.
    fn read_arms(
        &mut self,
        drivers: &mut [&mut dyn ManipulatorDriver],
    ) -> Result<Vec<(Reading, Option<String>)>, CycleError> {
        let mut readings = Vec::with_capacity(self.arms.len());
        for (arm, driver) in self.arms.iter_mut().zip(drivers.iter_mut()) {
            readings.push(arm.read(&mut self.counters, &mut **driver)?);
        }
        Ok(readings)
    }

    /// Now: the newest joint state; a nominal period on when no state is newer than the last
    /// cycle's (a read held, a robot whose states come more rarely than the cycle), as far as
    /// the joints can be carried past the newest state by the commands. `Err(last)`: the
    /// states stalled for longer than that, at the last cycle's stamp.
    fn now(
        &self,
        readings: &[(Reading, Option<String>)],
        frame: Option<&StereoFrame>,
    ) -> Result<Timestamp, Timestamp> {
        let newest = readings
            .iter()
            .filter_map(|(r, _)| match r {
                Reading::Fresh(js) => Some(js.stamp),
                Reading::Held(_) => None,
            })
            .max();
        let period_ns = (self.nominal_dt * 1e9).round() as u64;
        match (newest, self.last_stamp) {
            (Some(s), last) if last.is_none_or(|l| s > l) => Ok(s),
            (Some(s), Some(last))
                if (last.0 + period_ns).saturating_sub(s.0) as f64 * 1e-9
                    > history::EXTRAPOLATE_S =>
            {
                Err(last)
            }
            (_, Some(last)) => Ok(Timestamp(last.0 + period_ns)),
            (_, None) => Ok(frame.map_or(Timestamp(0), |f| f.stamp())),
        }
    }

    /// No frame yet: nothing to close the loop on (the states are kept). Every arm is told to
    /// hold, as an arm not yet commanded does: a lock-step robot goes on to its next period on
    /// its controller's commands, and a rig's watchdog hears one.
    fn hold_before_the_first_frame(
        &mut self,
        drivers: &mut [&mut dyn ManipulatorDriver],
        tracked: CycleOutcome,
    ) -> CycleOutcome {
        for driver in drivers.iter_mut() {
            if driver.servo_jv(&ConfigurationRate::default()).is_err() {
                self.counters.driver_faults += 1;
            }
        }
        match tracked {
            CycleOutcome::FrameMissing => CycleOutcome::NotStarted,
            dropped => dropped,
        }
    }

    /// Steps 4–5: each arm's controller on its marker's estimate, and its command.
    fn step_arms(
        &mut self,
        drivers: &mut [&mut dyn ManipulatorDriver],
        goals: &[ArmGoal],
        readings: Vec<(Reading, Option<String>)>,
        tracked: &Tracked,
        time: f64,
    ) -> Result<Vec<ArmCycle>, CycleError> {
        let frame_period = self.timing.timing().map_or(self.nominal_dt, |t| t.period);
        let mut arms = Vec::with_capacity(self.arms.len());
        for (k, ((arm, driver), (reading, fault))) in self
            .arms
            .iter_mut()
            .zip(drivers.iter_mut())
            .zip(readings)
            .enumerate()
        {
            let estimate = tracked
                .estimates
                .as_ref()
                .and_then(|e| e.iter().find(|e| e.id == arm.marker_id).cloned());
            let step = ArmStep {
                goal: &goals[k],
                estimate,
                repeated: tracked.repeated,
                fault,
                time,
                stamp: tracked.frame.map(|(s, _)| s),
                reading,
                frame_period,
            };
            arms.push(arm.step(
                self.source.as_ref(),
                &mut self.counters,
                &mut **driver,
                step,
            )?);
        }
        Ok(arms)
    }

    /// Step 3 on what the source gave at `now`: a stale frame or one older than every joint
    /// state kept is dropped and counted, a new one tracked (and checked for a frozen camera)
    /// and its timing measured.
    fn track_frame(
        &mut self,
        frame: Option<StereoFrame>,
        now: Timestamp,
        hints: &[RoiHint],
        timings: &mut CycleTimings,
    ) -> Result<Tracked, CycleError> {
        let dropped = |outcome| Tracked {
            outcome,
            frame: None,
            estimates: None,
            repeated: false,
        };
        let Some(f) = frame else {
            if self.last_frame_stamp.is_some() {
                self.counters.missing_frames += 1;
            }
            return Ok(dropped(CycleOutcome::FrameMissing));
        };
        if self.last_frame_stamp.is_some_and(|last| f.stamp() <= last) {
            self.counters.stale_frames += 1;
            return Ok(dropped(CycleOutcome::FrameStale));
        }
        if self.arms.iter().all(|a| a.too_old(f.stamp())) {
            self.counters.too_old_frames += 1;
            return Ok(dropped(CycleOutcome::FrameTooOld));
        }
        let digest = frame_digest(&f);
        let repeated = self.last_frame_digest == Some(digest);
        self.last_frame_digest = Some(digest);
        self.last_frame_stamp = Some(f.stamp());
        let age = now.0.saturating_sub(f.stamp().0) as f64 * 1e-9;
        if self.timing.frame(f.stamp().as_secs_f64(), age)
            && let Some(timing) = self.timing.timing()
        {
            for arm in &mut self.arms {
                arm.controller.camera_timing(&timing);
            }
        }
        let poses = self.source.track(&f, hints)?;
        timings.tracker = poses.timings;
        self.counters.frames += 1;
        Ok(Tracked {
            outcome: CycleOutcome::Stepped,
            frame: Some((f.stamp(), f.sequence())),
            estimates: Some(poses.estimates),
            repeated,
        })
    }

    /// Seconds from the first joint state's stamp to `stamp` (negative before it).
    fn seconds(&self, stamp: Timestamp) -> f64 {
        let first = self.first_stamp.unwrap_or(stamp);
        (stamp.0 as i128 - first.0 as i128) as f64 * 1e-9
    }
}

/// A 64-bit digest of a frame's pixels and regions (FNV-1a over the samples' bits): equal for
/// a repeated frame, different for two real exposures, whose sensor noise differs.
fn frame_digest(frame: &crate::driver::StereoFrame) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |v: u64| {
        h ^= v;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    };
    for img in [frame.left(), frame.right()] {
        let r = img.rect();
        for v in [r.x0, r.y0, r.x1, r.y1] {
            eat(v as u64);
        }
        for v in img.data() {
            eat(v.to_bits() as u64);
        }
    }
    h
}
