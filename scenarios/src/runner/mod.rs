//! The closed loop of the paper's Fig. 9 on the twin: build the twin (simulated arms, rendered
//! endoscope), build the controller's [`ControlCycle`], then per frame: expose, step the cycle
//! through the driver traits, record, advance. The runner holds no control logic of its own;
//! it only reads the twin's ground truth for the statistics and the recording.

pub mod faults;
pub mod plots;
pub mod recording;
pub mod robot;
pub mod scenario;
mod stats;
pub mod suture;

pub use faults::FaultCounts;
pub use stats::{
    following_error, following_error_max, mean_std, pose_gap, vision_error, vision_error_max,
};

use crate::twin::{GroundTruth, KeyOverMarker, Twin, TwinArm, TwinCamera, TwinTask, wm_t_tip};
use anyhow::Context;
use ctwin_assets::catalog::Catalog;
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::control::{
    ArmGoal, ArmSetup, ControlCycle, ControllerConfig, CycleCounters, CycleOutcome, Mode, ModeEvent,
};
use ctwin_controller::kinematics::Configuration;
use ctwin_controller::tracker::{LossReason, TrackerConfig};
use ctwin_render::RenderSettings;
use ctwin_sim::manipulator::ArmParameters;
use serde::Serialize;
use std::ops::Range;
use std::path::PathBuf;
use suture::{SutureFrame, SutureOutcome, SutureRecord, SutureSession, SutureSpec};

/// One arm of a run. [`ArmSpec::default`] is the documented default arm (default plant with
/// its mismatch, marker 3, no load, closed loop); set `targets` at least.
#[derive(Clone, Debug)]
pub struct ArmSpec {
    /// Name (topics, summaries), unique in the run.
    pub name: String,
    /// Tip load (kg).
    pub load_kg: f64,
    /// The simulated arm (mounting, geometry, mismatch); its geometry is also the
    /// controller's model.
    pub params: ArmParameters,
    /// Marker on the wrist.
    pub marker_id: u32,
    /// Closed loop (vision feedback) or open loop throughout.
    pub closed_loop: bool,
    /// The controller's settings (its `dt` is replaced by the run's).
    pub control: ControllerConfig,
    /// Target `tc_T_tip` per frame (the believed trocar frame); after the last, it is held.
    pub targets: Vec<Pose>,
    /// Frames (half-open ranges) in which an operation transition forces open loop (the
    /// paper's dual-arm hand-over), closed loop again after each.
    pub operation_transitions: Vec<Range<usize>>,
    /// The registration `tc_T_ll` the controller believes, when it is not the one the
    /// mountings imply (`world_T_tc⁻¹ · world_T_ll`): e.g. one `ctwin identify` estimated.
    pub believed_tc_t_ll: Option<Pose>,
}

impl Default for ArmSpec {
    fn default() -> Self {
        Self {
            name: "arm".into(),
            load_kg: 0.0,
            params: ArmParameters::default(),
            marker_id: 3,
            closed_loop: true,
            control: ControllerConfig::default(),
            targets: Vec::new(),
            operation_transitions: Vec::new(),
            believed_tc_t_ll: None,
        }
    }
}

/// A hex key over one arm's marker during `frames` (half-open); it slides in during the
/// [`OCCLUDER_TRANSIT_S`] before and out during the same time after.
#[derive(Clone, Debug, PartialEq)]
pub struct Occlusion {
    /// Which arm's marker.
    pub arm: usize,
    /// The frames it hides the marker.
    pub frames: Range<usize>,
}

/// What one run does.
#[derive(Clone, Debug)]
pub struct LoopSpec {
    /// The arms (one at least).
    pub arms: Vec<ArmSpec>,
    /// Control and camera period (s).
    pub dt: f64,
    /// The rig that renders.
    pub rig: StereoRig,
    /// The calibration the tracker uses.
    pub tracker_rig: StereoRig,
    /// The endoscope's left lens, `world_T_ll`. Each arm's controller believes the
    /// registration `tc_T_ll = world_T_tc⁻¹ · world_T_ll` with its believed mounting.
    pub world_t_ll: Pose,
    /// Sensor-noise seed.
    pub seed: u64,
    /// Render settings.
    pub render: RenderSettings,
    /// The tracker's settings.
    pub tracker: TrackerConfig,
    /// A hex key over a marker.
    pub occlusion: Option<Occlusion>,
    /// Write an MCAP file here, with images every this many frames (0: none), naming the
    /// scenario.
    pub record: Option<Recording>,
    /// The dual-arm suture: its task gives the two arms' goals (their `targets` hold only
    /// where each waits at the start).
    pub suture: Option<SutureSpec>,
    /// Injected faults (none by default).
    pub faults: scenario::Faults,
}

/// Where and what to record.
#[derive(Clone, Debug)]
pub struct Recording {
    /// The MCAP file (must not exist).
    pub path: PathBuf,
    /// The images it keeps (whole views, tracker regions).
    pub images: recording::ImageOptions,
    /// The scenario's name, recorded with the setup.
    pub scenario: String,
}

impl LoopSpec {
    /// One arm seen by the documented default endoscope (DESIGN.md §5) placed at the default
    /// registration [`scenario::default_tc_t_ll`] from its believed trocar; 60 Hz, seed 0,
    /// default rendering, nothing recorded.
    pub fn single_arm(arm: ArmSpec) -> Self {
        let world_t_ll = arm.params.world_t_tc * scenario::default_tc_t_ll();
        Self {
            arms: vec![arm],
            dt: 1.0 / 60.0,
            rig: StereoRig::default_endoscope(),
            tracker_rig: StereoRig::default_endoscope(),
            world_t_ll,
            seed: 0,
            render: RenderSettings::default(),
            tracker: TrackerConfig::default(),
            occlusion: None,
            record: None,
            suture: None,
            faults: scenario::Faults::default(),
        }
    }

    /// Frames in the run: the longest arm's targets, or at most the suture's duration.
    pub fn frames(&self) -> usize {
        match &self.suture {
            Some(s) => (s.duration / self.dt).round() as usize,
            None => self.arms.iter().map(|a| a.targets.len()).max().unwrap_or(0),
        }
    }

    /// Each arm's goal in frame `k` of a run without a task: its target then (the last one
    /// held after the path), open loop where the arm runs open loop or an operation transition
    /// covers the frame.
    pub fn path_goals(&self, k: usize) -> Vec<ArmGoal> {
        self.arms
            .iter()
            .map(|a| ArmGoal {
                target: a.targets[k.min(a.targets.len().saturating_sub(1))],
                operation_transition: !a.closed_loop
                    || a.operation_transitions.iter().any(|w| w.contains(&k)),
            })
            .collect()
    }

    /// An empty record per arm, with room for the run's frames.
    pub fn empty_records(&self) -> Vec<ArmRecord> {
        self.arms
            .iter()
            .map(|a| ArmRecord {
                name: a.name.clone(),
                samples: Vec::with_capacity(self.frames()),
                events: Vec::new(),
            })
            .collect()
    }

    /// `tc_T_ll` that arm `k`'s controller believes: its own when given, else the one its
    /// believed mounting implies.
    pub fn registration(&self, k: usize) -> Option<Pose> {
        let arm = self.arms.get(k)?;
        Some(
            arm.believed_tc_t_ll
                .unwrap_or_else(|| arm.params.world_t_tc.inverse() * self.world_t_ll),
        )
    }

    /// Each arm's load as an experimenter knows it: the tip mass and gravity in the left lens.
    pub fn known_loads(&self) -> Vec<recording::KnownLoad> {
        let ll_r_world = self.world_t_ll.rotation.inverse();
        self.arms
            .iter()
            .map(|a| recording::KnownLoad {
                tip_mass_kg: a.load_kg,
                gravity_ll: (ll_r_world * a.params.gravity).into(),
            })
            .collect()
    }
}

/// Seconds the occluding key takes to slide over the marker (and away again).
pub const OCCLUDER_TRANSIT_S: f64 = 0.25;

/// One arm in one frame of the record.
#[derive(Clone, Debug, Serialize)]
pub struct Sample {
    /// Time (s).
    pub time: f64,
    /// Target `tc_T_tip`.
    pub target: Pose,
    /// True `tc_T_tip` (in the believed trocar frame, where the target is given).
    pub truth: Pose,
    /// `tc_T_tip` from vision (eq. 7), when the tracker reported the marker.
    pub vision: Option<Pose>,
    /// Mode of the cycle.
    pub mode: Mode,
    /// Pixels rendered (both lenses) in the frame.
    pub pixels: u64,
    /// The measured configuration the cycle started from.
    pub configuration: Configuration,
    /// The configuration rate it commanded.
    pub rate: [f64; 6],
    /// Why the tracker did not report the marker, when it did not.
    pub loss: Option<LossReason>,
}

impl Sample {
    /// The following error: target against the true tip (m, rad).
    pub fn following_gap(&self) -> (f64, f64) {
        pose_gap(&self.target, &self.truth)
    }

    /// The vision error: the tracker's tip against the true tip (m, rad), when it saw one.
    pub fn vision_gap(&self) -> Option<(f64, f64)> {
        self.vision.map(|v| pose_gap(&v, &self.truth))
    }
}

/// Wall time of one frame's stages (s).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct StageTimes {
    /// Reading the arms' shapes and building the scene.
    pub scene: f64,
    /// Rendering the regions the tracker reads (and reading them back).
    pub render: f64,
    /// Tracking.
    pub track: f64,
    /// The tracker's stages inside `track`, per lens (the lenses run at the same time).
    pub tracker: TrackerStageTimes,
    /// The controllers and the commands.
    pub control: f64,
    /// Recording (MCAP).
    pub record: f64,
    /// Advancing the simulated arms by one period.
    pub sim: f64,
}

/// The tracker's stages of one frame (s), from [`ctwin_controller::tracker::TrackTimings`].
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct TrackerStageTimes {
    /// Following the markers reported a moment ago from their predicted poses.
    pub follow: f64,
    /// Share of markers the follow settled without a search (mean over frames).
    pub followed_share: f64,
    /// Eq. (1)–(2) maps, left and right lens.
    pub corner_maps: [f64; 2],
    /// §III.A.2–B detection, left and right lens.
    pub detect: [f64; 2],
    /// Eq. (3) and the next frame's regions.
    pub fuse: f64,
}

impl TrackerStageTimes {
    fn from_timings(t: &ctwin_controller::tracker::TrackTimings, markers: usize) -> Self {
        Self {
            follow: t.follow,
            followed_share: t.followed as f64 / markers.max(1) as f64,
            corner_maps: t.lens.map(|l| l.corner_maps),
            detect: t.lens.map(|l| l.detect),
            fuse: t.fuse,
        }
    }

    fn add(&mut self, o: &TrackerStageTimes) {
        self.follow += o.follow;
        self.followed_share += o.followed_share;
        for lens in 0..2 {
            self.corner_maps[lens] += o.corner_maps[lens];
            self.detect[lens] += o.detect[lens];
        }
        self.fuse += o.fuse;
    }

    fn scaled(&self, s: f64) -> TrackerStageTimes {
        TrackerStageTimes {
            follow: self.follow * s,
            followed_share: self.followed_share * s,
            corner_maps: self.corner_maps.map(|t| t * s),
            detect: self.detect.map(|t| t * s),
            fuse: self.fuse * s,
        }
    }
}

impl StageTimes {
    fn add(&mut self, o: &StageTimes) {
        self.scene += o.scene;
        self.render += o.render;
        self.track += o.track;
        self.tracker.add(&o.tracker);
        self.control += o.control;
        self.record += o.record;
        self.sim += o.sim;
    }

    fn scaled(&self, s: f64) -> StageTimes {
        StageTimes {
            scene: self.scene * s,
            render: self.render * s,
            track: self.track * s,
            tracker: self.tracker.scaled(s),
            control: self.control * s,
            record: self.record * s,
            sim: self.sim * s,
        }
    }
}

/// One arm's record.
#[derive(Clone, Debug, Serialize)]
pub struct ArmRecord {
    /// The arm's name.
    pub name: String,
    /// Every frame.
    pub samples: Vec<Sample>,
    /// Mode changes and rejected measurements.
    pub events: Vec<ModeEvent>,
}

/// A finished run.
#[derive(Clone, Debug, Serialize)]
pub struct LoopRecord {
    /// One per arm, in the spec's order.
    pub arms: Vec<ArmRecord>,
    /// Wall time per frame (s), mean.
    pub wall_per_frame: f64,
    /// Wall time per frame and stage (s), mean.
    pub stages: StageTimes,
    /// The cycle's counts (stepped, missing and stale frames).
    #[serde(skip)]
    pub counters: CycleCounters,
    /// The suture's record, for a suture run.
    pub suture: Option<SutureRecord>,
    /// What the injected faults did and what the limit checks found (with faults).
    pub faults: Option<faults::FaultCounts>,
}

impl LoopRecord {
    /// The first arm's frames (the whole record of a single-arm run).
    pub fn samples(&self) -> &[Sample] {
        self.arms.first().map_or(&[], |a| a.samples.as_slice())
    }

    /// The first arm's events.
    pub fn events(&self) -> &[ModeEvent] {
        self.arms.first().map_or(&[], |a| a.events.as_slice())
    }
}

/// Lateral offset (m) of the occluding key in frame `k`: 0 over the window, sliding from (and
/// back to) 20 mm to the side during `transit` frames before and after; `None` when it is out
/// of view.
fn occluder_offset(window: &Range<usize>, transit: usize, k: usize) -> Option<f64> {
    const SPAN: f64 = 0.02;
    let t = transit.max(1) as f64;
    if window.contains(&k) {
        Some(0.0)
    } else if k < window.start && window.start - k <= transit {
        Some(-SPAN * (window.start - k) as f64 / t)
    } else if k >= window.end && k - window.end < transit {
        Some(SPAN * (k - window.end + 1) as f64 / t)
    } else {
        None
    }
}

/// Run a loop.
pub fn run(spec: &LoopSpec) -> anyhow::Result<LoopRecord> {
    run_with(spec, &mut |_, _| {})
}

/// Run a loop, calling `on_frame(k, samples)` after every frame with each arm's sample
/// (progress display).
pub fn run_with(
    spec: &LoopSpec,
    on_frame: &mut dyn FnMut(usize, &[Sample]),
) -> anyhow::Result<LoopRecord> {
    let mut runner = LoopRunner::new(spec)?;
    let mut k = 0;
    while let Some(samples) = runner.step()? {
        on_frame(k, samples);
        k += 1;
    }
    runner.finish()
}

/// The controller's view of each arm of `spec`: marker, model, registration, settings (its
/// period the run's).
pub fn arm_setups(spec: &LoopSpec) -> anyhow::Result<Vec<ArmSetup>> {
    let catalog = Catalog::committed()?;
    spec.arms
        .iter()
        .enumerate()
        .map(|(k, a)| {
            Ok(ArmSetup {
                name: a.name.clone(),
                marker: catalog.marker(a.marker_id)?,
                geometry: a.params.geometry,
                tc_t_ll: spec.registration(k).context("arm index")?,
                wm_t_tip: wm_t_tip(&a.params),
                config: ControllerConfig {
                    dt: spec.dt,
                    ..a.control
                },
            })
        })
        .collect()
}

/// The twin of `spec` (each arm settled at the IK of its first target, the suture's task
/// world when there is one) and the controller's setups of its arms.
pub fn build_twin(spec: &LoopSpec) -> anyhow::Result<(Twin, Vec<ArmSetup>)> {
    build_twin_on(spec, None)
}

/// [`build_twin`], its camera rendering on `gpu` when given (a window's device).
pub fn build_twin_on(
    spec: &LoopSpec,
    gpu: Option<ctwin_render::GpuContext>,
) -> anyhow::Result<(Twin, Vec<ArmSetup>)> {
    anyhow::ensure!(!spec.arms.is_empty(), "a run needs at least one arm");
    let mut twin_arms = Vec::with_capacity(spec.arms.len());
    for a in &spec.arms {
        let first = a
            .targets
            .first()
            .with_context(|| format!("arm \"{}\" needs at least one target", a.name))?;
        let arm = TwinArm::new(&a.name, &a.params, a.marker_id, a.load_kg, first)?;
        twin_arms.push(if spec.suture.is_some() {
            arm.with_gripper()
        } else {
            arm
        });
    }
    let setups = arm_setups(spec)?;
    let camera = match gpu {
        Some(gpu) => {
            TwinCamera::with_gpu(gpu, spec.rig.clone(), spec.tracker_rig.clone(), spec.render)?
        }
        None => TwinCamera::new(spec.rig.clone(), spec.tracker_rig.clone(), spec.render)?,
    };
    let mut twin = Twin::new(twin_arms, camera, spec.world_t_ll, spec.dt, spec.seed);
    if let Some(s) = &spec.suture {
        anyhow::ensure!(spec.arms.len() == 2, "a suture needs two arms");
        let world =
            ctwin_sim::task::TaskWorld::new(s.physics, &s.world_t_nd_start(), 2)?.with_stand();
        twin = twin.with_task(TwinTask::new(world, s.load_lag));
    }
    Ok((twin, setups))
}

/// The hex key over a marker in frame `k` of `spec`, if any.
pub fn occluder_in_frame(spec: &LoopSpec, k: usize) -> Option<KeyOverMarker> {
    let transit = (OCCLUDER_TRANSIT_S / spec.dt).round() as usize;
    spec.occlusion.as_ref().and_then(|o| {
        occluder_offset(&o.frames, transit, k).map(|offset| KeyOverMarker { arm: o.arm, offset })
    })
}

/// A loop in progress, one frame per [`LoopRunner::step`]: the twin on one side, the
/// controller's cycle on the other, meeting only at the driver traits.
pub struct LoopRunner {
    spec: std::sync::Arc<LoopSpec>,
    twin: Twin,
    cycle: ControlCycle,
    setups: Vec<ArmSetup>,
    recorder: Option<recording::Recorder>,
    arms: Vec<ArmRecord>,
    frame_samples: Vec<Sample>,
    frame: usize,
    stages: StageTimes,
    started: std::time::Instant,
    suture: Option<SutureSession>,
    /// The frame after which the run stops (a suture that has ended).
    end_frame: Option<usize>,
    live: LiveControls,
    last_report: Option<ctwin_controller::control::CycleReport>,
    /// The injected faults, when the spec has any.
    faults: Option<std::cell::RefCell<faults::FaultInjector>>,
}

/// What an interactive session changes while the loop runs (the sandbox); the defaults
/// leave the scenario as it is written.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LiveControls {
    /// Run on after the path (the last target held) instead of ending.
    pub endless: bool,
    /// Per arm: a target that replaces the scenario's (`tc_T_tip`, believed trocar frame).
    pub targets: Vec<Option<Pose>>,
    /// Per arm: open loop (`Some(true)`) or closed loop (`Some(false)`) over the scenario's.
    pub open_loop: Vec<Option<bool>>,
    /// The hex key: `Some` replaces the scenario's occlusion by this one (`Some(None)`: none).
    pub key: Option<Option<KeyOverMarker>>,
}

/// Seconds a suture run goes on after its task ended (a dropped needle is seen falling).
pub const SUTURE_TAIL_S: f64 = 0.25;

impl LiveControls {
    /// `goals` with the targets and loop modes these controls replace.
    pub fn applied_to(&self, mut goals: Vec<ArmGoal>) -> Vec<ArmGoal> {
        for (a, goal) in goals.iter_mut().enumerate() {
            if let Some(Some(target)) = self.targets.get(a) {
                goal.target = *target;
            }
            match self.open_loop.get(a) {
                Some(Some(true)) => goal.operation_transition = true,
                Some(Some(false)) => goal.operation_transition = false,
                _ => {}
            }
        }
        goals
    }
}

impl LoopRunner {
    /// Build the twin and the cycle for `spec`, each arm settled at the IK of its first target.
    pub fn new(spec: &LoopSpec) -> anyhow::Result<Self> {
        Self::shared(std::sync::Arc::new(spec.clone()))
    }

    /// [`new`](Self::new) for a spec the caller shares (an interactive session keeps it).
    pub fn shared(spec: std::sync::Arc<LoopSpec>) -> anyhow::Result<Self> {
        Self::shared_on(spec, None)
    }

    /// [`shared`](Self::shared), rendering on `gpu` when given.
    pub fn shared_on(
        spec: std::sync::Arc<LoopSpec>,
        gpu: Option<ctwin_render::GpuContext>,
    ) -> anyhow::Result<Self> {
        let (twin, setups) = build_twin_on(&spec, gpu)?;
        let cycle = ControlCycle::new(spec.tracker_rig.clone(), setups.clone(), spec.tracker)?;
        let mut suture = None;
        if let Some(s) = &spec.suture {
            suture = Some(SutureSession::new(
                s,
                [
                    spec.arms[0].params.world_t_tc,
                    spec.arms[1].params.world_t_tc,
                ],
                [spec.arms[0].params.geometry, spec.arms[1].params.geometry],
            )?);
        }
        let recorder = match &spec.record {
            Some(r) => Some(recording::Recorder::create(
                &r.path,
                &recording::RunSetup {
                    scenario: &r.scenario,
                    dt: spec.dt,
                    rig: &spec.rig,
                    tracker_rig: &spec.tracker_rig,
                    tracker: &spec.tracker,
                    arms: &setups,
                    loads: &spec.known_loads(),
                },
                r.images,
                recording::flush_every(spec.dt),
            )?),
            None => None,
        };
        let faults = spec.faults.any().then(|| {
            let arms: Vec<_> = setups
                .iter()
                .map(|a| (a.config.limits, a.geometry))
                .collect();
            std::cell::RefCell::new(faults::FaultInjector::new(&spec.faults, spec.dt, &arms))
        });
        Ok(Self {
            arms: spec.empty_records(),
            spec,
            twin,
            cycle,
            setups,
            recorder,
            frame_samples: Vec::new(),
            frame: 0,
            stages: StageTimes::default(),
            started: std::time::Instant::now(),
            suture,
            end_frame: None,
            live: LiveControls::default(),
            last_report: None,
            faults,
        })
    }

    /// The spec it runs.
    pub fn spec(&self) -> &LoopSpec {
        &self.spec
    }

    /// The twin (ground truth, and what an interactive session changes: loads, the camera).
    pub fn twin(&self) -> &Twin {
        &self.twin
    }

    /// The twin, to change it between frames.
    pub fn twin_mut(&mut self) -> &mut Twin {
        &mut self.twin
    }

    /// The control cycle (each arm's controller and mode, the tracker).
    pub fn cycle(&self) -> &ControlCycle {
        &self.cycle
    }

    /// What the last frame's cycle reported.
    pub fn last_report(&self) -> Option<&ctwin_controller::control::CycleReport> {
        self.last_report.as_ref()
    }

    /// The live controls in force.
    pub fn live(&self) -> &LiveControls {
        &self.live
    }

    /// Change the live controls from the next frame on.
    pub fn set_live(&mut self, live: LiveControls) {
        self.live = live;
    }

    /// The record so far, per arm.
    pub fn records(&self) -> &[ArmRecord] {
        &self.arms
    }

    /// Whether a recording is being written.
    pub fn recording(&self) -> bool {
        self.recorder.is_some()
    }

    /// Start writing `recording` from the next frame on (after closing any other), each arm's
    /// load as the twin carries it now.
    pub fn start_recording(&mut self, recording: &Recording) -> anyhow::Result<()> {
        self.stop_recording()?;
        let ll_r_world = self.twin.world_t_ll().rotation.inverse();
        let loads: Vec<recording::KnownLoad> = self
            .twin
            .arms()
            .iter()
            .zip(&self.spec.arms)
            .map(|(arm, a)| recording::KnownLoad {
                tip_mass_kg: arm.sim().load().tip_mass,
                gravity_ll: (ll_r_world * a.params.gravity).into(),
            })
            .collect();
        let spec = &*self.spec;
        self.recorder = Some(recording::Recorder::create(
            &recording.path,
            &recording::RunSetup {
                scenario: &recording.scenario,
                dt: spec.dt,
                rig: &spec.rig,
                tracker_rig: &spec.tracker_rig,
                tracker: &spec.tracker,
                arms: &self.setups,
                loads: &loads,
            },
            recording.images,
            recording::flush_every(spec.dt),
        )?);
        Ok(())
    }

    /// Close the recording being written, if any.
    pub fn stop_recording(&mut self) -> anyhow::Result<()> {
        if let Some(r) = self.recorder.take() {
            r.close()?;
        }
        Ok(())
    }

    /// Frames run so far.
    pub fn frame(&self) -> usize {
        self.frame
    }

    /// Run the next frame; each arm's sample, or `None` once every target has had its frame.
    pub fn step(&mut self) -> anyhow::Result<Option<&[Sample]>> {
        let k = self.frame;
        let spec = std::sync::Arc::clone(&self.spec);
        let spec = &*spec;
        let path_over = k >= spec.frames() && !(self.live.endless && spec.suture.is_none());
        if path_over || self.end_frame.is_some_and(|e| k > e) {
            return Ok(None);
        }
        let mut times = StageTimes::default();
        let clock = std::time::Instant::now();
        let key = match self.live.key {
            Some(key) => key,
            None => occluder_in_frame(spec, k),
        };
        if let Some(f) = &self.faults {
            let time = k as f64 * spec.dt;
            let mut f = f.borrow_mut();
            f.begin_cycle(time);
            f.note_drift(time);
            if spec.faults.drift_m_per_s > 0.0 || spec.faults.drift_rad_per_s > 0.0 {
                self.twin.set_world_t_ll(spec.world_t_ll * f.drift(time));
            }
        }
        self.twin.expose(key)?;
        times.scene = clock.elapsed().as_secs_f64();
        let truths = (0..spec.arms.len())
            .map(|a| self.twin.arm_truth(a))
            .collect::<Result<Vec<_>, _>>()?;
        let (camera, mut drivers) = self.twin.devices();
        let mut jaws = None;
        let goals: Vec<ArmGoal> = match &mut self.suture {
            Some(session) => {
                let mut openings = [(0.0, 0.0); 2];
                let mut measured =
                    [ctwin_controller::kinematics::Configuration::default_start(); 2];
                for (a, d) in drivers.iter_mut().enumerate().take(2) {
                    openings[a] = d
                        .jaw_measured_js()?
                        .map_or((0.0, 0.0), |j| (j.position, j.velocity.unwrap_or(0.0)));
                    measured[a] = d.measured_js()?.position;
                }
                let first = [spec.arms[0].targets[0], spec.arms[1].targets[0]];
                let time = k as f64 * spec.dt;
                let (targets, open_loop, jaw) =
                    session.command(time, openings, [&measured[0], &measured[1]], first);
                jaws = Some(jaw);
                if session.ended.is_some() && self.end_frame.is_none() {
                    self.end_frame = Some(k + (SUTURE_TAIL_S / spec.dt).round() as usize);
                }
                (0..2)
                    .map(|a| ArmGoal {
                        target: targets[a],
                        operation_transition: open_loop[a] || !spec.arms[a].closed_loop,
                    })
                    .collect()
            }
            None => spec.path_goals(k),
        };
        let goals = self.live.applied_to(goals);
        let dropped = camera.dropping();
        let report = match &self.faults {
            None => self.cycle.step(camera, &mut drivers, &goals)?,
            Some(f) => {
                let mut faulty_camera = faults::FaultInjector::camera(f, camera);
                let mut faulty: Vec<faults::FaultyDriver<'_>> = drivers
                    .iter_mut()
                    .enumerate()
                    .map(|(a, d)| faults::FaultInjector::driver(f, a, &mut **d))
                    .collect();
                let mut faulty_dyn: Vec<&mut dyn ctwin_controller::driver::ManipulatorDriver> =
                    faulty
                        .iter_mut()
                        .map(|d| d as &mut dyn ctwin_controller::driver::ManipulatorDriver)
                        .collect();
                self.cycle
                    .step(&mut faulty_camera, &mut faulty_dyn, &goals)?
            }
        };
        // Without faults the twin's camera gives every frame (unless told to drop some);
        // with them, missing and stale frames are what the faults are for.
        anyhow::ensure!(
            report.outcome == CycleOutcome::Stepped
                || ((dropped || self.faults.is_some())
                    && matches!(
                        report.outcome,
                        CycleOutcome::FrameMissing | CycleOutcome::NotStarted
                    ))
                || (self.faults.is_some() && report.outcome == CycleOutcome::FrameStale),
            "the twin's frame {k} was not stepped: {:?}",
            report.outcome
        );
        if let (Some(jaw), Some(session)) = (jaws, &mut self.suture) {
            for (a, d) in drivers.iter_mut().enumerate().take(2) {
                d.jaw_servo_jp(jaw[a])?;
                // Vision whenever the tracker has it (a forced open loop still sees the
                // marker), else what the controller fed back; an arm run open loop has no
                // vision feedback at all, only its kinematics.
                let out = &report.arms[a].output;
                let seen = out.vision.filter(|_| spec.arms[a].closed_loop);
                session.fed_back(a, seen.unwrap_or(out.current));
            }
        }
        times.render = report.timings.frame;
        times.track = report.timings.track;
        times.tracker = TrackerStageTimes::from_timings(&report.timings.tracker, report.arms.len());
        times.control = report.timings.control;
        let rendered = self.twin.camera().last_rendered();
        let pixels = rendered.map_or(0, |r| r.drawn);
        self.frame_samples.clear();
        for (a, ((arm, truth), goal)) in report.arms.iter().zip(&truths).zip(&goals).enumerate() {
            let controller = self.cycle.controller(a).context("arm index")?;
            let sample = Sample {
                time: report.time,
                target: goal.target,
                truth: truth.tc_t_tip,
                vision: arm
                    .estimate
                    .as_ref()
                    .and_then(|e| e.ll_t_wm)
                    .map(|p| controller.tip_from_vision(&p)),
                mode: arm.output.mode,
                loss: arm.estimate.as_ref().and_then(|e| e.loss),
                pixels,
                configuration: arm.measured.position,
                rate: arm.output.rate.into(),
            };
            self.arms[a]
                .events
                .extend(arm.output.events.iter().cloned());
            self.arms[a].samples.push(sample.clone());
            self.frame_samples.push(sample);
        }
        // The suture's state at this exposure (forces of the last physics step).
        if let (Some(session), Some(task)) = (&mut self.suture, self.twin.task()) {
            let world = task.world();
            let force = |a: usize| task.grasp_wrench(a).map_or(0.0, |w| w.force.norm());
            let both = world.held_at(0).is_some() && world.held_at(1).is_some();
            let handoff = (0..2)
                .find(|&a| both && world.holds_compliantly(a))
                .map(force);
            session.frames.push(SutureFrame {
                time: report.time,
                phase: session.task().phase(),
                modes: [report.arms[0].output.mode, report.arms[1].output.mode],
                jaw: [0, 1].map(|a| self.twin.arms()[a].sim().jaw().map_or(0.0, |j| j.opening)),
                grasp_force: [force(0), force(1)],
                handoff_force: handoff,
                world_t_nd: world.needle_pose(),
                tear: world.tissue().tear(),
            });
        }
        let before_record = std::time::Instant::now();
        let view = match &spec.record {
            Some(r) if r.images.view_at(k) => self
                .twin
                .camera_mut()
                .whole_view(r.images.scale)?
                .map(|(left, right, rig)| (left, right, rig.clone())),
            _ => None,
        };
        let rendered = self.twin.camera().last_rendered();
        if let Some(r) = &mut self.recorder {
            r.frame(
                k,
                &recording::FrameRecord {
                    report: &report,
                    goals: &goals,
                    samples: &self.frame_samples,
                    truths: &truths,
                    world_t_ll: self.twin.world_t_ll(),
                    scene: Some(self.twin.scene()),
                    rendered,
                    view: view
                        .as_ref()
                        .map(|(left, right, rig)| recording::WholeView { left, right, rig }),
                    suture: self.suture.as_ref().and_then(|s| s.frames.last()),
                },
            )?;
        }
        times.record = before_record.elapsed().as_secs_f64();
        let before_sim = std::time::Instant::now();
        self.twin.advance()?;
        times.sim = before_sim.elapsed().as_secs_f64();

        self.stages.add(&times);
        self.frame += 1;
        self.last_report = Some(report);
        Ok(Some(&self.frame_samples))
    }

    /// Close the recording and hand over the record.
    pub fn finish(self) -> anyhow::Result<LoopRecord> {
        if let Some(r) = self.recorder {
            r.close()?;
        }
        let n = self.frame.max(1) as f64;
        let suture = match (&self.suture, &self.spec.suture, self.twin.task()) {
            (Some(session), Some(spec), Some(task)) => Some(SutureRecord {
                outcome: SutureOutcome::new(
                    spec,
                    session.ended,
                    task.events(),
                    task.world().tissue().tear(),
                    &session.frames,
                    session.task().timeline(),
                ),
                frames: session.frames.clone(),
            }),
            _ => None,
        };
        let closed: Vec<bool> = self.spec.arms.iter().map(|a| a.closed_loop).collect();
        let counters = self.cycle.counters();
        let faults = self
            .faults
            .map(|f| f.into_inner().finish(&counters, &self.arms, &closed));
        Ok(LoopRecord {
            faults,
            suture,
            wall_per_frame: self.started.elapsed().as_secs_f64() / n,
            stages: self.stages.scaled(1.0 / n),
            arms: self.arms,
            counters: self.cycle.counters(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_key_slides_in_covers_the_window_and_slides_out() {
        let window = 100..160;
        assert_eq!(occluder_offset(&window, 15, 84), None);
        assert_eq!(occluder_offset(&window, 15, 85), Some(-0.02));
        assert!((occluder_offset(&window, 15, 92).unwrap() + 0.02 * 8.0 / 15.0).abs() < 1e-15);
        assert!(
            window
                .clone()
                .all(|k| occluder_offset(&window, 15, k) == Some(0.0))
        );
        assert!((occluder_offset(&window, 15, 160).unwrap() - 0.02 / 15.0).abs() < 1e-15);
        assert_eq!(occluder_offset(&window, 15, 174), Some(0.02));
        assert_eq!(occluder_offset(&window, 15, 175), None);
    }
}
