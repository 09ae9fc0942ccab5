//! The control cycle of DESIGN.md §1 and the paper's Fig. 9, for any number of arms seen by one
//! stereo endoscope, against the driver traits only: the same cycle closes the loop on the
//! twin, on a recording and on a robot over a transport.
//!
//! One [`ControlCycle::step`]:
//! 1. ask the frame source for the regions the trackers need: each marker's region from the
//!    last frame (§III.A.1), or, for a lost marker, the region its arm's kinematics predicts;
//! 2. take the next timestamped stereo frame; one older than the last is dropped and counted,
//!    a frame that does not come is a vision loss for every arm;
//! 3. track every arm's marker in it (§III);
//! 4. step each arm's pose controller (§IV.B) at the frame's time, so a late frame is
//!    predicted and rate-limited over the time that really passed;
//! 5. command each arm's driver (`servo_jv`).

use super::config::ControllerConfig;
use super::law::ArmController;
use super::pose_controller::ControlOutput;
use crate::Pose;
use crate::camera::StereoRig;
use crate::driver::{JointState, ManipulatorDriver, StereoFrame, StereoFrameSource, Timestamp};
use crate::error::CycleError;
use crate::kinematics::{ConfigurationRate, ManipulatorGeometry};
use crate::tracker::grey::Rect;
use crate::tracker::roi::LostMarkerRegion;
use crate::tracker::{MarkerEstimate, MarkerPoseSource, RoiHint, TrackTimings, TrackerConfig};
use ctwin_assets::catalog::MarkerDesign;

mod arm_loop;
use arm_loop::{ArmLoop, ArmStep};

/// The most frame-to-command latency the cycle passes on to a controller (s). A joint state
/// stamped further after its frame is on another clock (a robot's and a camera's clock not
/// synchronised), and its difference no latency.
pub const MAX_LATENCY_S: f64 = 0.25;

/// One arm as the cycle runs it.
#[derive(Clone, Debug)]
pub struct ArmSetup {
    /// A short name (`"left"`, `"psm1"`), unique in the cycle.
    pub name: String,
    /// The wrist marker on its tip (ids unique in the cycle).
    pub marker: MarkerDesign,
    /// The controller's kinematic model.
    pub geometry: ManipulatorGeometry,
    /// `tc_T_ll`: the endoscope's registration to this arm's trocar.
    pub tc_t_ll: Pose,
    /// `wm_T_tip`: the marker's installation on the tip.
    pub wm_t_tip: Pose,
    /// Gains, dead-zones, switching and limits; its `dt` is the nominal period.
    pub config: ControllerConfig,
    /// A controller registered by this name ([`crate::plugin::register_controller`]) in
    /// place of the built-in law of `config.law`; `None` for the built-in one.
    pub controller: Option<String>,
}

/// What an arm is asked to do this cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmGoal {
    /// The wanted `tc_T_tip`.
    pub target: Pose,
    /// Force open loop (the paper's operation transition, e.g. both grippers on the needle).
    pub operation_transition: bool,
}

/// How a cycle went.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CycleOutcome {
    /// A frame came, was tracked, and every arm was commanded.
    Stepped,
    /// No frame came this cycle: every arm was stepped without vision.
    FrameMissing,
    /// The frame was not newer than the last one: dropped, nothing commanded.
    FrameStale,
    /// No frame has come yet, so there is no time to step on: nothing commanded.
    NotStarted,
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
    /// The frame's stamp (for a missing frame: the last stamp plus the nominal period).
    pub stamp: Timestamp,
    /// The cycle's time: seconds since the first frame's stamp.
    pub time: f64,
    /// The frame's sequence number, when a frame came.
    pub sequence: Option<u64>,
    /// The regions asked of the source (left, right).
    pub regions: [Rect; 2],
    /// One per arm, in the cycle's order; empty unless stepped or missing.
    pub arms: Vec<ArmCycle>,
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
    /// Cycles without a frame.
    pub missing_frames: u64,
    /// Frames dropped for being older than (or as old as) the last.
    pub stale_frames: u64,
    /// Frames whose pixels repeat the last frame's exactly while an arm moved: a frozen camera
    /// (sensor noise makes two real exposures differ); their poses are not used.
    pub frozen_frames: u64,
    /// Driver calls that failed and were ridden out (`measured_js` held, `servo_jv` refused).
    pub driver_faults: u64,
}

/// What steps 2–3 made of the source's answer.
enum Tracked {
    /// Nothing to command on: a stale frame, or none yet.
    NotStepped {
        outcome: CycleOutcome,
        stamp: Timestamp,
        time: f64,
        sequence: Option<u64>,
    },
    /// A frame was tracked, or is missing with time running on: the arms are stepped.
    Frame {
        outcome: CycleOutcome,
        stamp: Timestamp,
        sequence: Option<u64>,
        /// Every marker's estimate (`None`: no frame came).
        estimates: Option<Vec<MarkerEstimate>>,
        /// The frame's pixels repeat the last frame's exactly.
        repeated: bool,
    },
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
    first_stamp: Option<Timestamp>,
    last_stamp: Option<Timestamp>,
    /// A digest of the last tracked frame's pixels (frozen-camera check).
    last_frame_digest: Option<u64>,
    counters: CycleCounters,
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
        let source = crate::plugin::build_marker_source(name, rig, &designs, tracker_config)?;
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
                    crate::tracker::TrackerError::DuplicateMarker(a.marker.id),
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
                })
            })
            .collect::<Result<_, CycleError>>()?;
        Ok(Self {
            source,
            arms,
            nominal_dt,
            first_stamp: None,
            last_stamp: None,
            last_frame_digest: None,
            counters: CycleCounters::default(),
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
        // 2. The frame.
        let frame = source.next_stereo_frame().map_err(CycleError::Source)?;
        timings.frame = laps.lap();
        // 3. Track every marker in it.
        let tracked = self.track_frame(frame, &hints, &mut timings)?;
        let report = |outcome, stamp, time, sequence, arms, timings| CycleReport {
            outcome,
            stamp,
            time,
            sequence,
            regions,
            arms,
            timings,
        };
        let (outcome, stamp, sequence, estimates, repeated) = match tracked {
            Tracked::Frame {
                outcome,
                stamp,
                sequence,
                estimates,
                repeated,
            } => (outcome, stamp, sequence, estimates, repeated),
            Tracked::NotStepped {
                outcome,
                stamp,
                time,
                sequence,
            } => return Ok(report(outcome, stamp, time, sequence, Vec::new(), timings)),
        };
        timings.track = laps.lap();
        self.first_stamp.get_or_insert(stamp);
        self.last_stamp = Some(stamp);
        let time = self.seconds(stamp);
        // 4–5. Each arm's controller and command.
        let mut arms = Vec::with_capacity(n);
        for (k, (arm, driver)) in self.arms.iter_mut().zip(drivers.iter_mut()).enumerate() {
            let estimate = estimates
                .as_ref()
                .and_then(|e| e.iter().find(|e| e.id == arm.marker_id).cloned());
            let step = ArmStep {
                goal: &goals[k],
                estimate,
                repeated,
                time,
                stamp,
            };
            arms.push(arm.step(
                self.source.as_ref(),
                &mut self.counters,
                &mut **driver,
                step,
            )?);
        }
        self.counters.stepped += 1;
        timings.control = laps.lap();
        Ok(report(outcome, stamp, time, sequence, arms, timings))
    }

    /// Steps 2–3 on what the source gave: a stale frame is dropped and counted, a new one
    /// tracked (and checked for a frozen camera), a missing one stamped a nominal period on.
    fn track_frame(
        &mut self,
        frame: Option<StereoFrame>,
        hints: &[RoiHint],
        timings: &mut CycleTimings,
    ) -> Result<Tracked, CycleError> {
        Ok(match frame {
            Some(f) if self.last_stamp.is_some_and(|last| f.stamp() <= last) => {
                self.counters.stale_frames += 1;
                Tracked::NotStepped {
                    outcome: CycleOutcome::FrameStale,
                    stamp: f.stamp(),
                    time: self.seconds(f.stamp()),
                    sequence: Some(f.sequence()),
                }
            }
            Some(f) => {
                let digest = frame_digest(&f);
                let repeated = self.last_frame_digest == Some(digest);
                self.last_frame_digest = Some(digest);
                let poses = self.source.track(&f, hints)?;
                timings.tracker = poses.timings;
                let estimates = poses.estimates;
                Tracked::Frame {
                    outcome: CycleOutcome::Stepped,
                    stamp: f.stamp(),
                    sequence: Some(f.sequence()),
                    estimates: Some(estimates),
                    repeated,
                }
            }
            None => match self.last_stamp {
                Some(last) => {
                    self.counters.missing_frames += 1;
                    Tracked::Frame {
                        outcome: CycleOutcome::FrameMissing,
                        stamp: Timestamp(last.0 + (self.nominal_dt * 1e9).round() as u64),
                        sequence: None,
                        estimates: None,
                        repeated: false,
                    }
                }
                None => Tracked::NotStepped {
                    outcome: CycleOutcome::NotStarted,
                    stamp: Timestamp(0),
                    time: 0.0,
                    sequence: None,
                },
            },
        })
    }

    /// Seconds from the first frame's stamp to `stamp` (negative before it).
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
