//! Replaying a recording through the identical control cycle (`ctwin replay`): the recorded
//! images are the frame source, each arm's recorded joint states its driver, the recorded
//! targets its goals; the tracker and the controllers run again, and their poses and
//! commands are compared with what was recorded. This is how a lab re-runs a hardware session
//! offline; a run recorded with an image every frame replays to the same numbers on the same
//! machine.

mod devices;
pub mod reader;

pub use devices::{RecordedArm, RecordedFrames};
pub use reader::{ReplayError, read_recording, read_recording_bytes};

use ctwin_controller::CycleError;
use ctwin_controller::control::{ArmGoal, ControlCycle, CycleOutcome};
use ctwin_controller::driver::{JointState, ManipulatorDriver, Timestamp};
use ctwin_controller::kinematics::{Configuration, ConfigurationRate};
use nalgebra::Vector6;
use serde::Serialize;
use std::path::Path;

/// Largest and mean of a set of non-negative differences.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Spread {
    /// Largest.
    pub max: f64,
    /// Mean (0 for none).
    pub mean: f64,
}

#[derive(Default)]
struct Accumulator {
    max: f64,
    sum: f64,
    n: usize,
}

impl Accumulator {
    fn add(&mut self, v: f64) {
        self.max = self.max.max(v);
        self.sum += v;
        self.n += 1;
    }

    fn spread(&self) -> Spread {
        Spread {
            max: self.max,
            mean: if self.n == 0 {
                0.0
            } else {
                self.sum / self.n as f64
            },
        }
    }
}

/// How one arm's replay compares with its recording.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ArmReplay {
    /// The arm.
    pub name: String,
    /// Cycles compared.
    pub frames_compared: usize,
    /// Cycles where one run saw the marker and the other did not.
    pub vision_presence_differs: usize,
    /// Cycles in another mode than recorded.
    pub mode_differs: usize,
    /// Position difference of `tc_T_tip` from vision, where both saw it (mm).
    pub vision_position_mm: Spread,
    /// Orientation difference of the same (deg).
    pub vision_orientation_deg: Spread,
    /// Largest component of the commanded rate's difference (rad/s and m/s, as `ψ̇`).
    pub rate: Spread,
}

/// A replay's outcome.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplayReport {
    /// The scenario recorded.
    pub scenario: String,
    /// Frames in the recording.
    pub frames: usize,
    /// Of these, frames with images (the rest ran without vision).
    pub frames_with_images: usize,
    /// Per arm.
    pub arms: Vec<ArmReplay>,
}

fn array6(v: &Vector6<f64>) -> [f64; 6] {
    (*v).into()
}

/// Replay the recording at `path`.
pub fn replay(path: &Path) -> Result<ReplayReport, ReplayError> {
    let recorded = read_recording(path)?;
    let rig = recorded.setup.tracker_rig.rig()?;
    let setups = recorded.setup.arm_setups()?;
    let mut cycle = ControlCycle::with_marker_source_named(
        rig.clone(),
        setups,
        recorded.setup.tracker,
        recorded.setup.marker_source.as_deref(),
    )?;
    let frames_with_images = recorded
        .frames
        .iter()
        .filter(|f| f.images.is_some())
        .count();
    let stamps: Vec<u64> = recorded.frames.iter().map(|f| f.info.stamp_ns).collect();
    let mut source = RecordedFrames::new(rig, recorded.frames);
    let mut arms: Vec<RecordedArm> = recorded
        .setup
        .arms
        .iter()
        .map(|a| RecordedArm::new(&a.name))
        .collect();
    let n = arms.len();
    let mut acc: Vec<[Accumulator; 3]> = (0..n).map(|_| Default::default()).collect();
    let mut compared = vec![0usize; n];
    let mut presence = vec![0usize; n];
    let mut modes = vec![0usize; n];
    for stamp in stamps {
        // Every arm's record of this cycle; a cycle an arm has no record of is not replayed.
        let records: Option<Vec<_>> = recorded.cycles.iter().map(|c| c.get(&stamp)).collect();
        let Some(records) = records else {
            source.skip();
            continue;
        };
        let mut goals = Vec::with_capacity(n);
        for (arm, r) in arms.iter_mut().zip(&records) {
            arm.play(JointState {
                stamp: Timestamp(r.measured_stamp_ns),
                position: Configuration::from_vector(Vector6::from(r.measured)),
                velocity: r.measured_rate.map(|v| ConfigurationRate(Vector6::from(v))),
            });
            goals.push(ArmGoal {
                target: r.target,
                operation_transition: r.operation_transition,
            });
        }
        let mut drivers: Vec<&mut dyn ManipulatorDriver> = arms
            .iter_mut()
            .map(|a| a as &mut dyn ManipulatorDriver)
            .collect();
        let report = match cycle.step(&mut source, &mut drivers, &goals) {
            Ok(r) => r,
            Err(CycleError::Source(ctwin_controller::DriverError::EndOfStream)) => break,
            Err(e) => return Err(e.into()),
        };
        if !matches!(
            report.outcome,
            CycleOutcome::Stepped | CycleOutcome::FrameMissing
        ) {
            continue;
        }
        for (k, (out, r)) in report.arms.iter().zip(&records).enumerate() {
            if !r.commanded {
                // The recorded cycle commanded nothing where this one did.
                modes[k] += 1;
                continue;
            }
            compared[k] += 1;
            if out.output.mode != r.mode {
                modes[k] += 1;
            }
            match (&out.output.vision, &r.vision) {
                (Some(a), Some(b)) => {
                    let (dp, dr) = crate::stats::pose_gap(a, b);
                    acc[k][0].add(dp * 1e3);
                    acc[k][1].add(dr.to_degrees());
                }
                (None, None) => {}
                _ => presence[k] += 1,
            }
            let rate = array6(&out.output.rate);
            let worst = rate
                .iter()
                .zip(&r.rate)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            acc[k][2].add(worst);
        }
    }
    Ok(ReplayReport {
        scenario: recorded.setup.scenario.clone(),
        frames: recorded.cycles.first().map_or(0, |c| c.len()),
        frames_with_images,
        arms: recorded
            .setup
            .arms
            .iter()
            .enumerate()
            .map(|(k, a)| ArmReplay {
                name: a.name.clone(),
                frames_compared: compared[k],
                vision_presence_differs: presence[k],
                mode_differs: modes[k],
                vision_position_mm: acc[k][0].spread(),
                vision_orientation_deg: acc[k][1].spread(),
                rate: acc[k][2].spread(),
            })
            .collect(),
    })
}
