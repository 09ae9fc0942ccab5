//! The identical control cycle on a robot over the transport (`ctwin run --robot`): the same
//! [`ControlCycle`] and goals as an in-process run, with hil's drivers and frame source in
//! place of the twin. Statistics take the robot's ground truth from the twin-only topic when
//! the robot is the twin; a robot without one is measured against vision (then the
//! controller's own estimate), and the record says which.

use super::{
    ArmRecord, LoopRecord, LoopSpec, Recording, Sample, StageTimes, TrackerStageTimes, arm_setups,
    recording,
};
use crate::twin::{LensPixels, RenderedRegion};
use anyhow::Context;
use ctwin_controller::control::{ArmGoal, ControlCycle, CycleOutcome};
use ctwin_controller::driver::ManipulatorDriver;
use ctwin_controller::tracker::grey::Rect;
use ctwin_hil::HilError;
use ctwin_hil::client::{ClientConfig, RemoteManipulator, RobotClient};
use ctwin_hil::layout::RobotLayout;
use serde::Serialize;
use std::time::Instant;

/// Where the robot is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RobotTarget {
    /// Its Zenoh endpoint (`tcp/127.0.0.1:7447`).
    pub endpoint: String,
    /// Its ROS namespace.
    pub namespace: String,
    /// Its ROS domain.
    pub domain: u32,
}

/// Where the statistics' truth came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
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
    anyhow::ensure!(
        spec.suture.is_none(),
        "the suture runs in process only for now: its task world (needle, grasps, grape) lives in the twin"
    );
    if let Some(a) = spec.arms.iter().find(|a| a.targets.is_empty()) {
        anyhow::bail!("arm \"{}\" needs at least one target", a.name);
    }
    let layout = RobotLayout::new(
        &target.namespace,
        spec.arms.iter().map(|a| a.name.clone()).collect(),
    )?;
    let setups = arm_setups(spec)?;
    let connected = Instant::now();
    let client = RobotClient::connect(
        &target.endpoint,
        layout,
        ClientConfig {
            domain: target.domain,
            ..ClientConfig::default()
        },
    )?;
    let mut cycle = ControlCycle::new(spec.tracker_rig.clone(), setups.clone(), spec.tracker)?;
    let mut source = client.stereo_source(spec.tracker_rig.clone());
    let mut arms: Vec<RemoteManipulator> = (0..spec.arms.len())
        .map(|k| {
            client
                .manipulator(k, Some(spec.arms[k].params.geometry.limits))
                .context("arm index")
        })
        .collect::<anyhow::Result<_>>()?;
    let mut recorder = match &spec.record {
        Some(Recording {
            path,
            images,
            scenario,
        }) => Some(recording::Recorder::create(
            path,
            &recording::RunSetup {
                scenario,
                dt: spec.dt,
                rig: &spec.tracker_rig,
                tracker_rig: &spec.tracker_rig,
                tracker: &spec.tracker,
                arms: &setups,
                // The load the scenario hangs on the robot, as the experimenter knows it.
                loads: &spec.known_loads(),
            },
            // No whole views come over the transport (the robot renders only what the tracker
            // asks for): the frames the scenario would show whole carry the regions received.
            recording::ImageOptions {
                regions_every: if images.regions_every == 0 {
                    images.every
                } else {
                    images.regions_every
                },
                ..*images
            },
            recording::flush_every(spec.dt),
        )?),
        None => None,
    };
    let mut records: Vec<ArmRecord> = spec.empty_records();
    let mut stages = StageTimes::default();
    let started = Instant::now();
    let mut first_frame_s = None;
    let mut lost = None;
    let mut truth_source = TruthSource::Twin;
    let mut frames = 0usize;
    for k in 0..spec.frames() {
        let goals: Vec<ArmGoal> = spec.path_goals(k);
        let mut drivers: Vec<&mut dyn ManipulatorDriver> = arms
            .iter_mut()
            .map(|a| a as &mut dyn ManipulatorDriver)
            .collect();
        let report = match cycle.step(&mut source, &mut drivers, &goals) {
            Ok(r) => r,
            Err(e) => match client.lost() {
                Some(why) => {
                    eprintln!(
                        "robot lost at frame {k}: {why}; stopped commanding, writing the outputs"
                    );
                    lost = Some(why);
                    break;
                }
                None => return Err(e.into()),
            },
        };
        first_frame_s.get_or_insert_with(|| connected.elapsed().as_secs_f64());
        if !matches!(
            report.outcome,
            CycleOutcome::Stepped | CycleOutcome::FrameMissing
        ) {
            continue;
        }
        let mut times = StageTimes {
            render: report.timings.frame,
            track: report.timings.track,
            tracker: TrackerStageTimes::from_timings(&report.timings.tracker, report.arms.len()),
            control: report.timings.control,
            ..StageTimes::default()
        };
        let drawn = source.last_pixels().map_or(0, |p| {
            p.iter().map(|(r, _)| (r.width() * r.height()) as u64).sum()
        });
        if report.outcome == CycleOutcome::Stepped {
            frames += 1;
        }
        let mut samples = Vec::with_capacity(report.arms.len());
        for (a, (arm, goal)) in report.arms.iter().zip(&goals).enumerate() {
            let controller = cycle.controller(a).context("arm index")?;
            let vision = arm
                .estimate
                .as_ref()
                .and_then(|e| e.ll_t_wm)
                .map(|p| controller.tip_from_vision(&p));
            let truth = match client.truth_at(a, report.stamp) {
                Some(t) => t,
                None if client.has_truth() => {
                    anyhow::bail!("the twin sent no truth for frame {k} of arm {a}")
                }
                None => {
                    truth_source = TruthSource::Vision;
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
                pixels: drawn,
                configuration: arm.measured.position,
                rate: arm.output.rate.into(),
            };
            records[a].events.extend(arm.output.events.iter().cloned());
            records[a].samples.push(sample.clone());
            samples.push(sample);
        }
        let before_record = Instant::now();
        if let Some(r) = &mut recorder {
            // The received pixels as images only for a recording.
            let rendered = source.last_pixels().and_then(|[(lr, lb), (rr, rb)]| {
                Some(RenderedRegion {
                    left: region_pixels(lr, lb)?,
                    right: region_pixels(rr, rb)?,
                    drawn,
                })
            });
            r.frame(
                k,
                &recording::FrameRecord {
                    report: &report,
                    goals: &goals,
                    samples: &samples,
                    truths: &[],
                    world_t_ll: &spec.world_t_ll,
                    scene: None,
                    rendered: rendered.as_ref(),
                    view: None,
                    suture: None,
                },
            )?;
        }
        times.record = before_record.elapsed().as_secs_f64();
        stages.add(&times);
        on_frame(k, &samples);
    }
    if let Some(r) = recorder {
        r.close()?;
    }
    let n = records.first().map_or(0, |a| a.samples.len()).max(1) as f64;
    let link = LinkFigures {
        endpoint: target.endpoint.clone(),
        namespace: client.layout().namespace().to_string(),
        truth_source,
        frames,
        bytes_received: client.bytes_received(),
        frame_bytes_per_frame: client.frame_bytes_received() as f64 / frames.max(1) as f64,
        dropped: client.dropped(),
        first_frame_s: first_frame_s.unwrap_or(f64::NAN),
    };
    Ok(RobotRun {
        record: LoopRecord {
            wall_per_frame: started.elapsed().as_secs_f64() / n,
            stages: stages.scaled(1.0 / n),
            arms: records,
            counters: cycle.counters(),
            faults: None,
            suture: None,
        },
        lost,
        link,
    })
}

/// Whether `e` is "no robot there".
pub fn is_no_robot(e: &anyhow::Error) -> bool {
    matches!(e.downcast_ref::<HilError>(), Some(HilError::NoRobot { .. }))
}
