//! The identical control cycle on a robot over the transport (`ctwin run --robot`): the same
//! [`ControlCycle`] and goals as an in-process run, with hil's drivers and frame source in
//! place of the twin. Statistics take the robot's ground truth from the twin-only topic when
//! the robot is the twin; a robot without one is measured against vision (then the
//! controller's own estimate), and the record says which.

use super::arm_setups;
use super::suture::SutureSession;
use crate::record::{ArmRecord, LoopRecord, Sample, StageTimes, SutureTruth, TrackerStageTimes};
use crate::recording;
use crate::spec::{ImageOptions, LoopSpec, Recording};
use anyhow::Context;
use ctwin_controller::control::{ArmGoal, ControlCycle, CycleOutcome, CycleReport};
use ctwin_controller::driver::{ManipulatorDriver, Timestamp};
use ctwin_geometry::grey::Rect;
use ctwin_hil::HilError;
use ctwin_hil::client::{RemoteManipulator, RobotClient};
use ctwin_hil::robot_config::{CalibrationSource, RobotConfig};
use ctwin_twin::{LensPixels, RenderedRegion};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

mod bring_up;
mod suture_link;

use bring_up::{client_side, suture_session, wire_rig};

/// Where the robot is.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotTarget {
    /// Its Zenoh endpoint (`tcp/127.0.0.1:7447`), or its router's in client mode.
    pub endpoint: String,
    /// Its ROS namespace (without a robot-connection file).
    pub namespace: String,
    /// Its ROS domain (without a robot-connection file).
    pub domain: u32,
    /// The robot-connection file, when one is given: it then says the namespaces, the
    /// domain, the topics, the joint names, the commands, the pairing and the calibration.
    pub config: Option<RobotConfig>,
}

/// How long a CRTK arm may take to enable, and then to home (each command is sent once, and
/// again only after [`ctwin_hil::client::RESEND_AFTER`], doubling: 1, 2, 4 and 8 s fit).
const ENABLE_TIMEOUT: Duration = Duration::from_secs(16);

/// Where the statistics' truth came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TruthSource {
    /// The twin's ground-truth topic.
    Twin,
    /// No ground truth: the tracker's estimate, else the controller's.
    Vision,
}

/// The transport's figures of a run.
#[derive(Clone, Debug, Serialize)]
pub struct LinkFigures {
    /// The endpoint.
    pub endpoint: String,
    /// The namespace.
    pub namespace: String,
    /// Where the truth came from.
    pub truth_source: TruthSource,
    /// Frames that came.
    pub frames: usize,
    /// Payload bytes received (states, frames, truth).
    pub bytes_received: u64,
    /// Image and camera-info bytes per frame (both lenses).
    pub frame_bytes_per_frame: f64,
    /// Payloads that did not decode.
    pub dropped: u64,
    /// Wall seconds from connecting to the first frame (the robot's renderer warming up).
    pub first_frame_s: f64,
    /// Complete stereo frames passed over for a newer one (free-running cameras).
    pub frames_dropped: u64,
    /// Frames refused for their pixels (an unknown encoding, sizes that disagree).
    pub frames_refused: u64,
    /// Where the tracker's rig came from: `scenario` or `camera_info`.
    pub calibration: &'static str,
    /// Whether the robot ran free (the path followed by its clock) rather than in lock-step.
    pub free_running: bool,
    /// How the wire's `camera_info` rig differs from the scenario's (empty when they agree or
    /// when the wire's was not read).
    pub calibration_disagreements: Vec<String>,
}

/// A run over the transport.
pub struct RobotRun {
    /// The record, as an in-process run's.
    pub record: LoopRecord,
    /// Why the robot was lost, when it was (the record ends there).
    pub lost: Option<String>,
    /// The transport's figures.
    pub link: LinkFigures,
}

fn region_pixels(rect: &Rect, bytes: &[u8]) -> Option<LensPixels> {
    let (w, h) = (rect.width() as u32, rect.height() as u32);
    let img = image::GrayImage::from_raw(w, h, bytes.get(..(w * h) as usize)?.to_vec())?;
    Some(LensPixels {
        roi: ctwin_render::Roi {
            x: rect.x0.max(0) as u32,
            y: rect.y0.max(0) as u32,
            width: w,
            height: h,
        },
        image: image::DynamicImage::ImageLuma8(img),
    })
}

/// Run `spec`'s arms on the robot at `target`. No robot there is an error that downcasts to
/// [`HilError::NoRobot`]; a robot lost mid-run ends the record and says why in
/// [`RobotRun::lost`].
pub fn run_robot(
    spec: &LoopSpec,
    target: &RobotTarget,
    on_frame: &mut dyn FnMut(usize, &[Sample]),
) -> anyhow::Result<RobotRun> {
    if let Some(a) = spec.arms.iter().find(|a| a.targets.is_empty()) {
        anyhow::bail!("arm \"{}\" needs at least one target", a.name);
    }
    let mut run = RobotLoop::connect(spec, target)?;
    let mut lost = None;
    let mut frame = 0;
    // Lock-step, frame k is the path's k-th; free-running, the path is followed by the
    // robot's clock: each frame takes the goal of the time of the last frame's stamp.
    while let Some(k) = run.goal_index(frame) {
        frame += 1;
        match run.step(k)? {
            RobotStep::Lost(why) => {
                eprintln!(
                    "robot lost at frame {k}: {why}; stopped commanding, writing the outputs"
                );
                lost = Some(why);
                break;
            }
            RobotStep::NotStepped => {}
            RobotStep::Stepped(samples) => on_frame(k, &samples),
        }
    }
    run.finish(target, lost)
}

/// A run on a robot in progress: the transport's client and drivers, the cycle, the record.
struct RobotLoop<'a> {
    spec: &'a LoopSpec,
    client: RobotClient,
    cycle: ControlCycle,
    source: ctwin_hil::client::RemoteStereoSource,
    arms: Vec<RemoteManipulator>,
    recorder: Option<recording::BackgroundRecorder>,
    records: Vec<ArmRecord>,
    stages: StageTimes,
    connected: Instant,
    started: Instant,
    first_frame_s: Option<f64>,
    truth_source: TruthSource,
    /// Frames that came.
    frames: usize,
    calibration: &'static str,
    calibration_disagreements: Vec<String>,
    /// Free-running: the path by the robot's clock.
    free_running: bool,
    /// The first and the last frame's stamps.
    stamps: Option<(Timestamp, Timestamp)>,
    /// A suture: its task on this side (the controller's); the needle, the grape and the
    /// grasps stay on the robot's.
    suture: Option<SutureSession>,
    /// The frame after which the run stops (a suture that has ended).
    end_frame: Option<usize>,
    /// The twin's last task state received (a suture's truth, for the record).
    last_truth: Option<SutureTruth>,
    /// Free-running: when the next cycle is due (the controller's own period).
    next_tick: Option<Instant>,
}

/// How one frame on the robot went.
enum RobotStep {
    /// The robot is gone: why.
    Lost(String),
    /// Nothing commanded (a stale frame, or none yet).
    NotStepped,
    /// Each arm's sample.
    Stepped(Vec<Sample>),
}

impl<'a> RobotLoop<'a> {
    /// Connect to the robot at `target` and build the cycle and the recording for `spec`.
    fn connect(spec: &'a LoopSpec, target: &RobotTarget) -> anyhow::Result<Self> {
        let lock_step = target.config.as_ref().is_none_or(|c| c.camera.lock_step);
        let (layout, client_config, enable) = client_side(spec, target)?;
        let setups = arm_setups(spec)?;
        let connected = Instant::now();
        let first_frame_timeout = client_config.first_frame_timeout;
        let client = RobotClient::connect(&target.endpoint, layout, client_config)?;
        for (k, enable) in enable.iter().enumerate() {
            if *enable {
                client.enable_and_home(k, ENABLE_TIMEOUT)?;
            }
        }
        let wire_calibration = target
            .config
            .as_ref()
            .is_some_and(|c| c.camera.calibration == CalibrationSource::CameraInfo);
        let (rig, calibration_disagreements) = if wire_calibration {
            wire_rig(spec, &client, first_frame_timeout)?
        } else {
            (spec.tracker_rig.clone(), Vec::new())
        };
        let cycle = ControlCycle::with_marker_source_named(
            rig.clone(),
            setups.clone(),
            spec.tracker,
            spec.marker_source.as_deref(),
        )?;
        let source = client.stereo_source(rig);
        let arms: Vec<RemoteManipulator> = (0..spec.arms.len())
            .map(|k| {
                client
                    .manipulator(k, Some(spec.arms[k].params.geometry.limits))
                    .context("arm index")
            })
            .collect::<anyhow::Result<_>>()?;
        let recorder = match &spec.record {
            Some(r) => Some(recording::BackgroundRecorder::spawn(robot_recorder(
                spec, r, &setups,
            )?)?),
            None => None,
        };
        let suture = spec
            .suture
            .as_ref()
            .map(|s| suture_session(spec, s))
            .transpose()?;
        Ok(Self {
            spec,
            client,
            cycle,
            source,
            arms,
            recorder,
            records: ArmRecord::empty_for(spec),
            stages: StageTimes::default(),
            connected,
            started: Instant::now(),
            first_frame_s: None,
            truth_source: TruthSource::Twin,
            frames: 0,
            calibration: if wire_calibration {
                "camera_info"
            } else {
                "scenario"
            },
            calibration_disagreements,
            free_running: !lock_step,
            stamps: None,
            suture,
            end_frame: None,
            last_truth: None,
            next_tick: None,
        })
    }

    /// Free-running, wait for the cycle's next period on the wall clock, as a real-time
    /// controller does: the robot's states and frames come on their own clocks, and the cycle
    /// takes what has come. Behind by more than a period (a slow render, a busy machine), it
    /// starts its periods afresh instead of bunching the ones it missed.
    fn pace(&mut self) {
        if !self.free_running {
            return;
        }
        let period = Duration::from_secs_f64(self.spec.dt);
        let now = Instant::now();
        let due = *self.next_tick.get_or_insert(now);
        if due > now {
            std::thread::sleep(due - now);
        }
        let base = if now > due + period { now } else { due };
        self.next_tick = Some(base + period);
    }

    /// The path's frame that the `frame`-th frame follows, `None` past the path's end.
    fn goal_index(&self, frame: usize) -> Option<usize> {
        let k = match (self.free_running, self.stamps) {
            (false, _) | (true, None) => frame,
            (true, Some((first, last))) => {
                ((last.0 - first.0) as f64 * 1e-9 / self.spec.dt).round() as usize + 1
            }
        };
        let ended = self.end_frame.is_some_and(|e| k > e);
        (k < self.spec.frames() && !ended).then_some(k)
    }

    /// Frame `k`: step the cycle on the robot's drivers, take the samples, record.
    fn step(&mut self, k: usize) -> anyhow::Result<RobotStep> {
        let goals = match self.suture_goals(k) {
            Ok(Some(goals)) => goals,
            Ok(None) => self.spec.path_goals(k),
            Err(e) => match self.client.lost() {
                Some(why) => return Ok(RobotStep::Lost(why)),
                None => return Err(e),
            },
        };
        self.pace();
        let mut drivers: Vec<&mut dyn ManipulatorDriver> = self
            .arms
            .iter_mut()
            .map(|a| a as &mut dyn ManipulatorDriver)
            .collect();
        let report = match self.cycle.step(&mut self.source, &mut drivers, &goals) {
            Ok(r) => r,
            Err(e) => match self.client.lost() {
                Some(why) => return Ok(RobotStep::Lost(why)),
                None => return Err(e.into()),
            },
        };
        let connected = self.connected;
        self.first_frame_s
            .get_or_insert_with(|| connected.elapsed().as_secs_f64());
        // Free-running, the path goes by the robot's clock from the first frame on, through
        // the cycles between frames too.
        if report.outcome == CycleOutcome::Stepped
            || (self.stamps.is_some() && report.outcome == CycleOutcome::FrameMissing)
        {
            let first = self.stamps.map_or(report.stamp, |(f, _)| f);
            self.stamps = Some((first, report.stamp));
        }
        if !matches!(
            report.outcome,
            CycleOutcome::Stepped | CycleOutcome::FrameMissing
        ) {
            return Ok(RobotStep::NotStepped);
        }
        let mut times = StageTimes {
            render: report.timings.frame,
            track: report.timings.track,
            tracker: TrackerStageTimes::from_timings(&report.timings.tracker, report.arms.len()),
            control: report.timings.control,
            ..StageTimes::default()
        };
        let drawn = self.source.last_pixels().map_or(0, |p| {
            p.iter().map(|(r, _)| (r.width() * r.height()) as u64).sum()
        });
        if report.outcome == CycleOutcome::Stepped {
            self.frames += 1;
        }
        self.note_suture(&report)?;
        let samples = self.samples(k, &report, &goals, drawn)?;
        let before_record = Instant::now();
        self.record(k, &report, &goals, &samples, drawn)?;
        times.record = before_record.elapsed().as_secs_f64();
        self.stages.add(&times);
        Ok(RobotStep::Stepped(samples))
    }

    /// Each arm's sample of frame `k`, the truth from the twin's topic when the robot sends
    /// one, else vision (then the controller's estimate).
    fn samples(
        &mut self,
        k: usize,
        report: &CycleReport,
        goals: &[ArmGoal],
        drawn: u64,
    ) -> anyhow::Result<Vec<Sample>> {
        let mut samples = Vec::with_capacity(report.arms.len());
        for (a, (arm, goal)) in report.arms.iter().zip(goals).enumerate() {
            let cycle = &self.cycle;
            let vision = arm
                .estimate
                .as_ref()
                .and_then(|e| e.ll_t_wm)
                .and_then(|p| cycle.tip_from_vision(a, &p));
            let truth = match self.client.truth_at(a, report.stamp).or_else(|| {
                // Free-running, the cycle's clock runs on between states.
                self.free_running
                    .then(|| self.client.truth_at_or_before(a, report.stamp))
                    .flatten()
            }) {
                Some(t) => t,
                None if self.client.has_truth() => {
                    anyhow::bail!("the twin sent no truth for frame {k} of arm {a}")
                }
                None => {
                    self.truth_source = TruthSource::Vision;
                    vision.unwrap_or(arm.output.current)
                }
            };
            let sample = Sample {
                time: report.time,
                target: goal.target,
                truth,
                vision,
                mode: arm.output.mode,
                loss: arm.estimate.as_ref().and_then(|e| e.loss),
                truth_at_frame: report
                    .frame_stamp
                    .filter(|f| *f != report.stamp)
                    .and_then(|f| self.client.truth_at(a, f)),
                pixels: drawn,
                configuration: arm.measured.position,
                rate: arm.output.rate.into(),
            };
            self.records[a]
                .events
                .extend(arm.output.events.iter().cloned());
            self.records[a].samples.push(sample.clone());
            samples.push(sample);
        }
        Ok(samples)
    }

    /// Frame `k` into the recording, if one is written, with the pixels received.
    fn record(
        &mut self,
        k: usize,
        report: &CycleReport,
        goals: &[ArmGoal],
        samples: &[Sample],
        drawn: u64,
    ) -> anyhow::Result<()> {
        let Some(r) = &mut self.recorder else {
            return Ok(());
        };
        // The received pixels as images only for a recording.
        let rendered = self.source.last_pixels().and_then(|[(lr, lb), (rr, rb)]| {
            Some(RenderedRegion {
                left: region_pixels(lr, lb)?,
                right: region_pixels(rr, rb)?,
                drawn,
            })
        });
        r.frame(recording::OwnedFrame {
            k,
            report: report.clone(),
            goals: goals.to_vec(),
            samples: samples.to_vec(),
            truths: Vec::new(),
            world_t_ll: self.spec.world_t_ll,
            scene: None,
            rendered,
            view: None,
            suture: self.suture.as_ref().and_then(|s| s.frames.last()).cloned(),
        })
    }

    /// Close the recording; the record and the transport's figures.
    fn finish(mut self, target: &RobotTarget, lost: Option<String>) -> anyhow::Result<RobotRun> {
        if let Some(r) = self.recorder.take() {
            r.close()?;
        }
        let suture = self.suture_record(lost.is_some());
        let n = self.records.first().map_or(0, |a| a.samples.len()).max(1) as f64;
        let link = LinkFigures {
            endpoint: target.endpoint.clone(),
            namespace: self.client.layout().namespace().to_string(),
            truth_source: self.truth_source,
            frames: self.frames,
            bytes_received: self.client.bytes_received(),
            frame_bytes_per_frame: self.client.frame_bytes_received() as f64
                / self.frames.max(1) as f64,
            dropped: self.client.dropped(),
            first_frame_s: self.first_frame_s.unwrap_or(f64::NAN),
            frames_dropped: self.client.frames_dropped(),
            frames_refused: self.client.frames_refused(),
            calibration: self.calibration,
            free_running: self.free_running,
            calibration_disagreements: self.calibration_disagreements,
        };
        Ok(RobotRun {
            record: LoopRecord {
                wall_per_frame: self.started.elapsed().as_secs_f64() / n,
                stages: self.stages.scaled(1.0 / n),
                arms: self.records,
                counters: self.cycle.counters(),
                faults: None,
                suture,
                camera_timing: self.cycle.camera_timing(),
                frames_superseded: 0,
            },
            lost,
            link,
        })
    }
}

/// The recording of a robot run. No whole views come over the transport (the robot renders
/// only what the tracker asks for): the frames the scenario would show whole carry the
/// regions received.
fn robot_recorder(
    spec: &LoopSpec,
    r: &Recording,
    setups: &[ctwin_controller::control::ArmSetup],
) -> anyhow::Result<recording::Recorder> {
    let images = &r.images;
    recording::Recorder::create(
        &r.path,
        &recording::RunSetup {
            scenario: &r.scenario,
            dt: spec.dt,
            rig: &spec.tracker_rig,
            tracker_rig: &spec.tracker_rig,
            tracker: &spec.tracker,
            marker_source: spec.marker_source.as_deref(),
            arms: setups,
            // The load the scenario hangs on the robot, as the experimenter knows it.
            loads: &spec.known_loads(),
        },
        ImageOptions {
            regions_every: if images.regions_every == 0 {
                images.every
            } else {
                images.regions_every
            },
            ..*images
        },
        recording::flush_every(spec.dt),
    )
}

/// Whether `e` is "no robot there", or a robot that would not come up as its
/// robot-connection file says (joint names, enable and home): exit 3 either way.
pub fn is_no_robot(e: &anyhow::Error) -> bool {
    matches!(
        e.downcast_ref::<HilError>(),
        Some(HilError::NoRobot { .. } | HilError::Refused(_))
    )
}

/// Whether `e` is the transport refusing its settings (an endpoint or a TLS file): bad input,
/// found before any robot is looked for.
pub fn is_transport_config_error(e: &anyhow::Error) -> bool {
    matches!(e.downcast_ref::<HilError>(), Some(HilError::Config(_)))
}
