//! The closed loop of the paper's Fig. 9 on the twin: build the twin (simulated arms, rendered
//! endoscope), build the controller's [`ControlCycle`], then per frame: expose, step the cycle
//! through the driver traits, record, advance. The runner holds no control logic of its own;
//! it only reads the twin's ground truth for the statistics and the recording.

mod build;
pub mod faults;
mod live;
pub mod robot;
pub mod serve;
mod suture;

pub use build::{arm_setups, build_twin, build_twin_on, occluder_in_frame};
pub use live::LiveControls;

use crate::record::{ArmRecord, LoopRecord, Sample, StageTimes, SutureTruth, TrackerStageTimes};
use crate::recording;
use crate::spec::{LoopSpec, Recording};
use ctwin_controller::control::{ArmGoal, ArmSetup, ControlCycle, CycleOutcome, CycleReport};
use ctwin_twin::{ArmTruth, GroundTruth, Twin};
use suture::SutureSession;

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

/// A loop in progress, one frame per [`LoopRunner::step`]: the twin on one side, the
/// controller's cycle on the other, meeting only at the driver traits.
pub struct LoopRunner {
    spec: std::sync::Arc<LoopSpec>,
    twin: Twin,
    cycle: ControlCycle,
    setups: Vec<ArmSetup>,
    recorder: Option<recording::BackgroundRecorder>,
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
    /// Each arm's true `tc_T_tip` at the last exposures' stamps (the vision error of a late
    /// frame is measured against the tip when it was exposed).
    past_truths: std::collections::VecDeque<(
        ctwin_controller::driver::Timestamp,
        Vec<ctwin_geometry::Pose>,
    )>,
}

/// Seconds a suture run goes on after its task ended (a dropped needle is seen falling).
pub const SUTURE_TAIL_S: f64 = 0.25;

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
        let cycle = ControlCycle::with_marker_source_named(
            spec.tracker_rig.clone(),
            setups.clone(),
            spec.tracker,
            spec.marker_source.as_deref(),
        )?;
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
            Some(r) => Some(recording::BackgroundRecorder::spawn(
                recording::Recorder::create(
                    &r.path,
                    &recording::RunSetup {
                        scenario: &r.scenario,
                        dt: spec.dt,
                        rig: &spec.rig,
                        tracker_rig: &spec.tracker_rig,
                        tracker: &spec.tracker,
                        marker_source: spec.marker_source.as_deref(),
                        arms: &setups,
                        loads: &spec.known_loads(),
                    },
                    r.images,
                    recording::flush_every(spec.dt),
                )?,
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
            arms: ArmRecord::empty_for(&spec),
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
            past_truths: std::collections::VecDeque::new(),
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
        let loads: Vec<crate::spec::KnownLoad> = self
            .twin
            .arms()
            .iter()
            .zip(&self.spec.arms)
            .map(|(arm, a)| crate::spec::KnownLoad {
                tip_mass_kg: arm.sim().load().tip_mass,
                gravity_ll: (ll_r_world * a.params.gravity).into(),
            })
            .collect();
        let spec = &*self.spec;
        self.recorder = Some(recording::BackgroundRecorder::spawn(
            recording::Recorder::create(
                &recording.path,
                &recording::RunSetup {
                    scenario: &recording.scenario,
                    dt: spec.dt,
                    rig: &spec.rig,
                    tracker_rig: &spec.tracker_rig,
                    tracker: &spec.tracker,
                    marker_source: spec.marker_source.as_deref(),
                    arms: &self.setups,
                    loads: &loads,
                },
                recording.images,
                recording::flush_every(spec.dt),
            )?,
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
        self.begin_faults(k);
        self.twin.expose(key)?;
        times.scene = clock.elapsed().as_secs_f64();
        let truths = (0..spec.arms.len())
            .map(|a| self.twin.arm_truth(a))
            .collect::<Result<Vec<_>, _>>()?;
        self.past_truths.push_back((
            self.twin.stamp_of(k as u64),
            truths.iter().map(|t| t.tc_t_tip).collect(),
        ));
        let keep = (ctwin_controller::control::timing::HISTORY_S / spec.dt).ceil() as usize + 2;
        while self.past_truths.len() > keep {
            self.past_truths.pop_front();
        }
        let clocked = self.twin.camera_clock().is_some();
        let (camera, mut drivers) = self.twin.devices();
        let (goals, jaws) = match &mut self.suture {
            Some(session) => {
                let (goals, jaws) = session.goals(spec, k, &mut drivers)?;
                if session.ended.is_some() && self.end_frame.is_none() {
                    self.end_frame = Some(k + (SUTURE_TAIL_S / spec.dt).round() as usize);
                }
                (goals, Some(jaws))
            }
            None => (spec.path_goals(k), None),
        };
        let goals = self.live.applied_to(goals);
        let dropped = camera.dropping();
        let report = match &self.faults {
            None => self.cycle.step(camera, &mut drivers, &goals)?,
            Some(f) => faults::step_through(f, &mut self.cycle, camera, &mut drivers, &goals)?,
        };
        check_stepped(&report, k, dropped || clocked, self.faults.is_some())?;
        if let (Some(jaws), Some(session)) = (jaws, &mut self.suture) {
            session.command_jaws(spec, &mut drivers, jaws, &report)?;
        }
        times.render = report.timings.frame;
        times.track = report.timings.track;
        times.tracker = TrackerStageTimes::from_timings(&report.timings.tracker, report.arms.len());
        times.control = report.timings.control;
        self.sample(&report, &truths, &goals)?;
        self.note_suture_frame(&report);
        let before_record = std::time::Instant::now();
        self.record(k, &report, &goals, &truths)?;
        times.record = before_record.elapsed().as_secs_f64();
        let before_sim = std::time::Instant::now();
        self.twin.advance()?;
        times.sim = before_sim.elapsed().as_secs_f64();

        self.stages.add(&times);
        self.frame += 1;
        self.last_report = Some(report);
        Ok(Some(&self.frame_samples))
    }

    /// The faults' cycle starts at frame `k`'s time; a drifting endoscope moves off its
    /// registration.
    fn begin_faults(&mut self, k: usize) {
        let Some(f) = &self.faults else {
            return;
        };
        let spec = &*self.spec;
        let time = k as f64 * spec.dt;
        let mut f = f.borrow_mut();
        f.begin_cycle(time);
        f.note_drift(time);
        if spec.faults.drift_m_per_s > 0.0 || spec.faults.drift_rad_per_s > 0.0 {
            self.twin.set_world_t_ll(spec.world_t_ll * f.drift(time));
        }
    }

    /// Each arm's sample of this frame, into the record and the frame's samples.
    fn sample(
        &mut self,
        report: &CycleReport,
        truths: &[ArmTruth],
        goals: &[ArmGoal],
    ) -> anyhow::Result<()> {
        let rendered = self.twin.camera().last_rendered();
        let pixels = rendered.map_or(0, |r| r.drawn);
        self.frame_samples.clear();
        for (a, ((arm, truth), goal)) in report.arms.iter().zip(truths).zip(goals).enumerate() {
            let cycle = &self.cycle;
            let sample = Sample {
                time: report.time,
                target: goal.target,
                truth: truth.tc_t_tip,
                vision: arm
                    .estimate
                    .as_ref()
                    .and_then(|e| e.ll_t_wm)
                    .and_then(|p| cycle.tip_from_vision(a, &p)),
                mode: arm.output.mode,
                loss: arm.estimate.as_ref().and_then(|e| e.loss),
                truth_at_frame: report
                    .frame_stamp
                    .filter(|f| *f != report.stamp)
                    .and_then(|f| self.truth_at(f, a)),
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
        Ok(())
    }

    /// Arm `a`'s true tip at the exposure nearest `stamp`.
    fn truth_at(
        &self,
        stamp: ctwin_controller::driver::Timestamp,
        a: usize,
    ) -> Option<ctwin_geometry::Pose> {
        self.past_truths
            .iter()
            .min_by_key(|(s, _)| s.0.abs_diff(stamp.0))
            .and_then(|(_, t)| t.get(a).copied())
    }

    /// The suture's state at this exposure (forces of the last physics step).
    fn note_suture_frame(&mut self, report: &CycleReport) {
        let (Some(session), Some(truth)) = (&mut self.suture, SutureTruth::of(&self.twin)) else {
            return;
        };
        session.note_frame(report, &truth);
    }

    /// Frame `k` into the recording, if one is written (with a whole view when its
    /// options ask for one this frame): handed to the recording's thread, which encodes,
    /// draws the view with its own renderer and writes.
    fn record(
        &mut self,
        k: usize,
        report: &CycleReport,
        goals: &[ArmGoal],
        truths: &[ArmTruth],
    ) -> anyhow::Result<()> {
        let Some(r) = &mut self.recorder else {
            return Ok(());
        };
        let view = match &self.spec.record {
            Some(options) if options.images.view_at(k) => self
                .twin
                .camera()
                .whole_view_request(options.images.scale)?,
            _ => None,
        };
        r.frame(recording::OwnedFrame {
            k,
            report: report.clone(),
            goals: goals.to_vec(),
            samples: self.frame_samples.clone(),
            truths: truths.to_vec(),
            world_t_ll: *self.twin.world_t_ll(),
            scene: Some(self.twin.scene().clone()),
            rendered: self.twin.camera().last_rendered().cloned(),
            view,
            suture: self.suture.as_ref().and_then(|s| s.frames.last()).cloned(),
        })
    }

    /// Close the recording and hand over the record.
    pub fn finish(self) -> anyhow::Result<LoopRecord> {
        if let Some(r) = self.recorder {
            r.close()?;
        }
        let n = self.frame.max(1) as f64;
        let suture = match (&self.suture, &self.spec.suture) {
            (Some(session), Some(spec)) => {
                SutureTruth::of(&self.twin).map(|last| session.record(spec, &last))
            }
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
            camera_timing: self.cycle.camera_timing(),
            frames_superseded: self.twin.camera().superseded(),
        })
    }
}

/// Without faults a lock-step camera gives every frame (unless told to drop some); a camera
/// on its own clock gives frames when they arrive, and its first may be older than every
/// joint state; with faults, missing and stale frames are what the faults are for.
fn check_stepped(
    report: &CycleReport,
    k: usize,
    dropped: bool,
    faults: bool,
) -> anyhow::Result<()> {
    anyhow::ensure!(
        report.outcome == CycleOutcome::Stepped
            || ((dropped || faults)
                && matches!(
                    report.outcome,
                    CycleOutcome::FrameMissing
                        | CycleOutcome::NotStarted
                        | CycleOutcome::FrameTooOld
                ))
            || (faults && report.outcome == CycleOutcome::FrameStale),
        "the twin's frame {k} was not stepped: {:?}",
        report.outcome
    );
    Ok(())
}
