//! The record and figures of a suture run.

use crate::spec::SutureSpec;
use ctwin_controller::control::Mode;
use ctwin_controller::task::{SutureFailure, SuturePhase};
use ctwin_geometry::Pose;
use ctwin_sim::task::{JawContacts, TaskEvent, TissueEvent};
use ctwin_twin::{CouplingStats, Twin};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// The task world's truth at one instant: what the twin knows of the needle, the grasps and
/// the grape that no robot reports. The suture's record is made of it, in process and over
/// the transport alike (where the twin sends it on its twin-only task topic, as JSON).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SutureTruth {
    /// Each arm's jaw opening (rad).
    pub jaw: [f64; 2],
    /// Magnitude of each grasp's force (N), 0 when the jaw holds nothing.
    pub grasp_force: [f64; 2],
    /// The force between the two grips while both hold (N): the later grasp's.
    pub handoff_force: Option<f64>,
    /// `world_T_nd`.
    pub world_t_nd: Pose,
    /// The grape's damage so far (m): the needle's tear and a jaw's bruise.
    pub tear: f64,
    /// Of it, the jaws' bruise (m).
    pub bruise: f64,
    /// The force each jaw's blades press the grape with (N).
    pub jaw_on_grape: [f64; 2],
    /// Where the needle first punctured the skin, and where its tip first came out
    /// (`{world}`, m).
    pub entry: Option<[f64; 3]>,
    /// See [`entry`](Self::entry).
    pub exit: Option<[f64; 3]>,
    /// Times the needle was lost so far: slips out of a jaw, and falls not from a slip.
    pub drops: usize,
    /// How the rods and the task world were solved together so far.
    pub coupling: CouplingStats,
    /// Every event of the task physics so far, timed (as the summary writes them).
    pub events: serde_json::Value,
}

impl SutureTruth {
    /// The truth of `twin`'s task world now, if it has one (and two arms).
    pub fn of(twin: &Twin) -> Option<Self> {
        let task = twin.task()?;
        let arms = twin.arms();
        if arms.len() < 2 {
            return None;
        }
        let world = task.world();
        let force = |a: usize| task.grasp_wrench(a).map_or(0.0, |w| w.force.norm());
        let both = world.held_at(0).is_some() && world.held_at(1).is_some();
        let handoff_force = (0..2)
            .find(|&a| both && world.holds_compliantly(a))
            .map(force);
        let events = task.events();
        let first =
            |f: &dyn Fn(&TaskEvent) -> Option<[f64; 3]>| events.iter().find_map(|e| f(&e.event));
        let slipped_at: Vec<f64> = events
            .iter()
            .filter(|e| matches!(e.event, TaskEvent::Slipped { .. }))
            .map(|e| e.time)
            .collect();
        let falls_not_from_slips = events
            .iter()
            .filter(|e| matches!(e.event, TaskEvent::Dropped) && !slipped_at.contains(&e.time))
            .count();
        Some(Self {
            jaw: [0, 1].map(|a| arms[a].sim().jaw().map_or(0.0, |j| j.opening)),
            grasp_force: [force(0), force(1)],
            handoff_force,
            world_t_nd: world.needle_pose(),
            tear: world.tissue_damage(),
            bruise: world.bruise(),
            jaw_on_grape: [0, 1]
                .map(|a| world.jaw_contacts(a).map_or(0.0, JawContacts::grape_force)),
            entry: first(&|e| match e {
                TaskEvent::Tissue(TissueEvent::Punctured { at, .. }) => Some(*at),
                _ => None,
            }),
            exit: first(&|e| match e {
                TaskEvent::Tissue(TissueEvent::Exited { at }) => Some(*at),
                _ => None,
            }),
            drops: slipped_at.len() + falls_not_from_slips,
            coupling: *task.coupling_stats(),
            events: serde_json::to_value(events).unwrap_or_default(),
        })
    }
}

/// One frame of a suture run.
#[derive(Clone, Debug, Serialize)]
pub struct SutureFrame {
    /// Time (s).
    pub time: f64,
    /// The task's phase.
    pub phase: SuturePhase,
    /// Each arm's mode.
    pub modes: [Mode; 2],
    /// Each arm's jaw opening (rad).
    pub jaw: [f64; 2],
    /// Magnitude of each grasp's force (N), 0 when the jaw holds nothing.
    pub grasp_force: [f64; 2],
    /// The force between the two grips while both hold (N): the later grasp's.
    pub handoff_force: Option<f64>,
    /// `world_T_nd`.
    pub world_t_nd: Pose,
    /// The grape's damage so far (m): the needle's tear and a jaw's bruise.
    pub tear: f64,
    /// The force each jaw's blades press the grape with (N).
    pub jaw_on_grape: [f64; 2],
    /// The torque each jaw closes with as its driver reports it (N m; `jaw/measured_js`'s
    /// effort, 0 when it reports none).
    pub jaw_effort: [f64; 2],
}

impl SutureFrame {
    /// The frame at `time`: the task's phase, the arms' modes, and the task world's truth.
    /// `jaw_effort` is what the jaws' drivers reported (N m).
    pub fn new(
        time: f64,
        phase: SuturePhase,
        modes: [Mode; 2],
        jaw_effort: [f64; 2],
        truth: &SutureTruth,
    ) -> Self {
        Self {
            time,
            phase,
            modes,
            jaw: truth.jaw,
            grasp_force: truth.grasp_force,
            handoff_force: truth.handoff_force,
            world_t_nd: truth.world_t_nd,
            tear: truth.tear,
            jaw_on_grape: truth.jaw_on_grape,
            jaw_effort,
        }
    }
}

/// The frames as CSV (SI; one row per frame): time, phase, each arm's mode, jaw opening and
/// grasp force, the hand-off force, the tear and the needle's centre.
pub fn frames_csv(frames: &[SutureFrame]) -> String {
    let mut out = String::from(
        "time_s,phase,mode_1,mode_2,jaw_1_rad,jaw_2_rad,grasp_force_1_n,grasp_force_2_n,handoff_force_n,tear_m,jaw_on_grape_1_n,jaw_on_grape_2_n,jaw_effort_1_nm,jaw_effort_2_nm,needle_x_m,needle_y_m,needle_z_m\n",
    );
    for f in frames {
        let mode = |m: &Mode| format!("{m:?}");
        let phase = serde_json::to_value(f.phase)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        let p = f.world_t_nd.translation;
        out.push_str(&format!(
            "{:.4},{phase},{},{},{:.4},{:.4},{:.6},{:.6},{},{:.6e},{:.6},{:.6},{:.4},{:.4},{:.6},{:.6},{:.6}\n",
            f.time,
            mode(&f.modes[0]),
            mode(&f.modes[1]),
            f.jaw[0],
            f.jaw[1],
            f.grasp_force[0],
            f.grasp_force[1],
            f.handoff_force.map_or(String::new(), |v| format!("{v:.6}")),
            f.tear,
            f.jaw_on_grape[0],
            f.jaw_on_grape[1],
            f.jaw_effort[0],
            f.jaw_effort[1],
            p.x,
            p.y,
            p.z
        ));
    }
    out
}

/// How a suture run went: the figures of `summary.json`'s `suture`.
#[derive(Clone, Debug, Serialize)]
pub struct SutureOutcome {
    /// The needle is through.
    pub success: bool,
    /// Why not, when it is not.
    pub reason: Option<SutureFailure>,
    /// Distance of the puncture from the planned entry (mm), when the skin was punctured.
    pub entry_error_mm: Option<f64>,
    /// Distance of the exit from the planned exit (mm), when the tip came out.
    pub exit_error_mm: Option<f64>,
    /// The grape's damage (mm): the track's lateral slip at entry and exit, summed, and the
    /// deepest a jaw pressed it past its bruise.
    pub tissue_tear_mm: f64,
    /// Of it, the jaws' bruise (mm).
    pub jaw_bruise_mm: f64,
    /// Largest force a jaw's blades pressed the grape with (N).
    pub jaw_on_grape_peak_n: f64,
    /// Largest force between the two grips while both held the needle (N).
    pub handoff_peak_force_n: Option<f64>,
    /// Root mean square of that force over the frames both held it (N).
    pub handoff_rms_force_n: Option<f64>,
    /// How the rods and the task world were solved together (iterations per step).
    pub coupling: CouplingStats,
    /// Time from the start to the needle through (s).
    pub completion_s: Option<f64>,
    /// Times the needle was lost: slips out of a jaw, and falls.
    pub drops: usize,
    /// Each phase: when it started and each arm's mode in most of its frames.
    pub phases: Vec<PhaseRecord>,
    /// Every event of the task physics, timed.
    pub events: serde_json::Value,
}

/// One phase of the timeline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseRecord {
    /// The phase.
    pub phase: SuturePhase,
    /// When it started (s).
    pub start_s: f64,
    /// Each arm's mode in most of its frames.
    pub modes: [Mode; 2],
}

/// A finished suture run's record.
#[derive(Clone, Debug, Serialize)]
pub struct SutureRecord {
    /// Every frame.
    pub frames: Vec<SutureFrame>,
    /// The figures.
    pub outcome: SutureOutcome,
}

impl SutureOutcome {
    /// The figures of a run whose task ended with `ended` and whose task world's truth at
    /// the end was `last`, over `frames`.
    pub fn new(
        spec: &SutureSpec,
        ended: Option<(f64, Result<(), SutureFailure>)>,
        last: &SutureTruth,
        frames: &[SutureFrame],
        timeline: &[(SuturePhase, f64)],
    ) -> Self {
        let world_t_ph = spec.world_t_ph();
        let planned = |p: &[f64; 3]| world_t_ph.transform_point(&Point3::from(*p));
        let mm = |at: Option<[f64; 3]>, p: &[f64; 3]| {
            at.map(|a| (Point3::from(a) - planned(p)).norm() * 1e3)
        };
        let handoff = frames
            .iter()
            .filter_map(|f| f.handoff_force)
            .fold(None, |m: Option<f64>, f| Some(m.map_or(f, |m| m.max(f))));
        let held: Vec<f64> = frames.iter().filter_map(|f| f.handoff_force).collect();
        let rms = (!held.is_empty())
            .then(|| (held.iter().map(|f| f * f).sum::<f64>() / held.len() as f64).sqrt());
        let phases = timeline
            .iter()
            .enumerate()
            .map(|(i, (phase, start))| {
                let end = timeline.get(i + 1).map_or(f64::INFINITY, |p| p.1);
                let inside: Vec<&SutureFrame> = frames
                    .iter()
                    .filter(|f| f.time >= *start - 1e-9 && f.time < end - 1e-9)
                    .collect();
                // Each arm's mode in most of the phase's frames.
                let modes = [0, 1].map(|a| {
                    [Mode::ClosedLoop, Mode::Predicted, Mode::OpenLoop]
                        .into_iter()
                        .max_by_key(|m| inside.iter().filter(|f| f.modes[a] == *m).count())
                        .unwrap_or(Mode::OpenLoop)
                });
                PhaseRecord {
                    phase: *phase,
                    start_s: *start,
                    modes,
                }
            })
            .collect();
        let through = last.entry.is_some() && last.exit.is_some();
        let (success, reason, completion) = match ended {
            Some((t, Ok(()))) if through => (true, None, Some(t)),
            // The task's own end is not the surgeon's: the needle must be through.
            Some((_, Ok(()))) => (
                false,
                Some(SutureFailure::NotThrough {
                    punctured: last.entry.is_some(),
                }),
                None,
            ),
            Some((_, Err(failure))) => (false, Some(failure), None),
            None => (
                false,
                Some(SutureFailure::Timeout {
                    phase: timeline.last().map_or(SuturePhase::Approach1, |p| p.0),
                }),
                None,
            ),
        };
        Self {
            success,
            reason,
            entry_error_mm: mm(last.entry, &spec.plan.entry),
            exit_error_mm: mm(last.exit, &spec.plan.exit),
            tissue_tear_mm: last.tear * 1e3,
            jaw_bruise_mm: last.bruise * 1e3,
            jaw_on_grape_peak_n: frames
                .iter()
                .flat_map(|f| f.jaw_on_grape)
                .fold(0.0, f64::max),
            handoff_peak_force_n: handoff,
            handoff_rms_force_n: rms,
            coupling: last.coupling,
            completion_s: completion,
            drops: last.drops,
            phases,
            events: last.events.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctwin_controller::task::SuturePlan;
    use ctwin_sim::task::TaskSpec;

    fn truth(entry: Option<[f64; 3]>, exit: Option<[f64; 3]>) -> SutureTruth {
        SutureTruth {
            jaw: [0.0; 2],
            grasp_force: [0.0; 2],
            handoff_force: None,
            world_t_nd: Pose::identity(),
            tear: 0.0,
            bruise: 0.0,
            jaw_on_grape: [0.0; 2],
            entry,
            exit,
            drops: 0,
            coupling: CouplingStats::default(),
            events: serde_json::Value::Null,
        }
    }

    #[test]
    fn a_task_that_ends_with_the_needle_not_through_the_grape_is_not_a_success() {
        let spec = SutureSpec {
            plan: SuturePlan::default(),
            physics: TaskSpec::default(),
            switch: true,
            drop_at: None,
            duration: 60.0,
        };
        let ended = Some((30.0, Ok(())));
        let timeline = [(SuturePhase::Approach1, 0.0)];
        let at = |p: &[f64; 3]| {
            let q = spec.world_t_ph().transform_point(&Point3::from(*p));
            Some([q.x, q.y, q.z])
        };
        let (entry, exit) = (at(&spec.plan.entry), at(&spec.plan.exit));
        let through = SutureOutcome::new(&spec, ended, &truth(entry, exit), &[], &timeline);
        assert!(through.success, "{:?}", through.reason);
        assert_eq!(through.entry_error_mm, Some(0.0));
        assert_eq!(through.completion_s, Some(30.0));
        let missed = SutureOutcome::new(&spec, ended, &truth(None, None), &[], &timeline);
        assert!(!missed.success);
        assert_eq!(
            missed.reason,
            Some(SutureFailure::NotThrough { punctured: false })
        );
        assert_eq!(missed.completion_s, None);
        let stuck = SutureOutcome::new(&spec, ended, &truth(entry, None), &[], &timeline);
        assert_eq!(
            stuck.reason,
            Some(SutureFailure::NotThrough { punctured: true })
        );
    }
}
