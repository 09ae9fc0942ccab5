//! The dual-arm suture on the twin (paper §V.C): the controller's [`SutureTask`] gives each
//! frame's goals, jaw commands and operation transitions from what the control cycle
//! estimates; the twin's task physics (rapier: needle, grape, grasps) answers. This module is
//! the glue on the robot's side of the driver traits (goal frames, holding a pose, the jaw's
//! commands) and the suture's record and figures.

use crate::twin::TimedEvent;
use ctwin_controller::Pose;
use ctwin_controller::control::Mode;
use ctwin_controller::kinematics::{ManipulatorGeometry, forward_kinematics};
use ctwin_controller::task::{
    ArmView, SutureCommand, SutureFailure, SuturePhase, SuturePlan, SutureTask,
};
use ctwin_sim::task::{TaskEvent, TaskSpec, TissueEvent};
use nalgebra::Point3;
use serde::Serialize;

/// What a suture run does beside its two arms. The phantom frame `{ph}` is the grape's
/// centre with the world's axes (z up, against gravity).
#[derive(Clone, Debug, PartialEq)]
pub struct SutureSpec {
    /// The task's plan, in `{ph}`.
    pub plan: SuturePlan,
    /// The task physics; its phantom centre is `{ph}`'s origin in `{world}`.
    pub physics: TaskSpec,
    /// The paper's operation transition: arm 2 open loop while both hold the needle. Off:
    /// both arms stay closed loop (the internal force the switch avoids).
    pub switch: bool,
    /// Lag of the rods' tip loads behind the grasps' wrenches (s).
    pub load_lag: f64,
    /// Fault injection: arm 1's jaw forced open at this time (s), wherever the needle is.
    pub drop_at: Option<f64>,
    /// Longest the run may take (s).
    pub duration: f64,
}

impl SutureSpec {
    /// `world_T_ph`.
    pub fn world_t_ph(&self) -> Pose {
        Pose::from_translation(self.physics.phantom.centre.into())
    }

    /// `world_T_nd` where the needle waits in its stand.
    pub fn world_t_nd_start(&self) -> Pose {
        self.world_t_ph() * self.plan.ph_t_nd_start
    }

    /// Where arm `k` waits at the start (`ph_T_tip`): 15 mm above its first grasp (arm 1 on
    /// the needle in its stand, arm 2 on the needle after the insertion).
    pub fn home(&self, task: &SutureTask, k: usize) -> Pose {
        let grasp = if k == 0 {
            task.grasp_pose(0, &self.plan.ph_t_nd_start)
        } else {
            task.grasp_pose(1, &task.planned_needle(task.insert_turn()))
        };
        Pose::new(
            grasp.rotation,
            grasp.translation + nalgebra::Vector3::z() * 15e-3,
        )
    }
}

/// The robot's side of one suture run: the task and what it keeps between frames.
pub(super) struct SutureSession {
    task: SutureTask,
    switch: bool,
    drop_at: Option<f64>,
    /// Each arm's `world_T_tc` as its controller believes it, and its model.
    world_t_tc: [Pose; 2],
    geometry: [ManipulatorGeometry; 2],
    world_t_ph: Pose,
    /// The last `tc_T_tip` each controller fed back (vision, prediction or kinematics).
    current: [Option<Pose>; 2],
    /// The jaws' last commands (rad).
    jaw_command: [f64; 2],
    /// The goal each arm holds when the task gives none (`tc_T_tip`).
    held_goal: [Option<Pose>; 2],
    /// Whether arm `k` was forced open loop last frame.
    was_open: [bool; 2],
    /// How the task ended, and when (s).
    pub(super) ended: Option<(f64, Result<(), SutureFailure>)>,
    pub(super) frames: Vec<SutureFrame>,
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
    /// The tissue's tear so far (m).
    pub tear: f64,
}

impl SutureSession {
    pub(super) fn new(
        spec: &SutureSpec,
        world_t_tc: [Pose; 2],
        geometry: [ManipulatorGeometry; 2],
    ) -> anyhow::Result<Self> {
        let task = SutureTask::new(spec.plan).ok_or_else(|| {
            anyhow::anyhow!("the suture's entry and exit are farther apart than the needle spans")
        })?;
        Ok(Self {
            task,
            switch: spec.switch,
            drop_at: spec.drop_at,
            world_t_tc,
            geometry,
            world_t_ph: spec.world_t_ph(),
            current: [None, None],
            jaw_command: [spec.plan.jaw_open; 2],
            held_goal: [None, None],
            was_open: [false, false],
            ended: None,
            frames: Vec::new(),
        })
    }

    /// The task.
    pub(super) fn task(&self) -> &SutureTask {
        &self.task
    }

    fn tc_t_ph(&self, k: usize) -> Pose {
        self.world_t_tc[k].inverse() * self.world_t_ph
    }

    /// This frame's goals (`tc_T_tip`), operation transitions and jaw commands, from the
    /// jaws' openings and rates and what the controllers fed back last frame. `first` is each arm's
    /// first target (where it settled).
    pub(super) fn command(
        &mut self,
        time: f64,
        openings: [(f64, f64); 2],
        measured: [&ctwin_controller::kinematics::Configuration; 2],
        first: [Pose; 2],
    ) -> ([Pose; 2], [bool; 2], [f64; 2]) {
        let views: [ArmView; 2] = std::array::from_fn(|k| {
            let tc_t_tip = self.current[k].unwrap_or(first[k]);
            ArmView::from_jaw(
                Some(self.tc_t_ph(k).inverse() * tc_t_tip),
                openings[k].0,
                openings[k].1,
                self.jaw_command[k],
            )
        });
        let command = match self.ended {
            Some(_) => None,
            None => match self.task.step(time, &views) {
                Ok(c) => {
                    if c.phase == SuturePhase::Done || self.task.phase() == SuturePhase::Done {
                        self.ended = Some((time, Ok(())));
                    }
                    Some(c)
                }
                Err(failure) => {
                    self.ended = Some((time, Err(failure)));
                    None
                }
            },
        };
        let SutureCommand {
            goals,
            jaw,
            open_loop,
            ..
        } = command.unwrap_or(SutureCommand {
            phase: self.task.phase(),
            goals: [None, None],
            jaw: self.jaw_command,
            open_loop: self.was_open,
        });
        let open_loop = if self.switch {
            open_loop
        } else {
            [false, false]
        };
        let mut out = [first[0], first[1]];
        for k in 0..2 {
            out[k] = match goals[k] {
                Some(g) => {
                    let g = self.tc_t_ph(k) * g;
                    self.held_goal[k] = Some(g);
                    g
                }
                None => {
                    // Entering open loop with no goal: hold the pose the model gives the
                    // configuration it is in (no jump to the nominal IK of an old goal); the
                    // arm then follows through its compliance.
                    if open_loop[k] && !self.was_open[k] {
                        self.held_goal[k] =
                            Some(forward_kinematics(&self.geometry[k], measured[k]).tc_t_tip);
                    }
                    // Back to closed loop with no goal: hold where the tip is now (it has
                    // followed the other arm; the kinematics' pose is off by the plant's
                    // mismatch, and pulling the tip back onto it would drag the needle).
                    if !open_loop[k] && self.was_open[k] {
                        self.held_goal[k] = self.current[k];
                    }
                    self.held_goal[k].or(self.current[k]).unwrap_or(first[k])
                }
            };
        }
        let mut jaw = jaw;
        if let Some(t) = self.drop_at
            && time >= t
        {
            jaw[0] = self.task.plan().jaw_open;
        }
        self.jaw_command = jaw;
        self.was_open = open_loop;
        (out, open_loop, jaw)
    }

    /// What the controllers fed back this frame (`tc_T_tip`).
    pub(super) fn fed_back(&mut self, k: usize, tc_t_tip: Pose) {
        self.current[k] = Some(tc_t_tip);
    }
}

/// The frames as CSV (SI; one row per frame): time, phase, each arm's mode, jaw opening and
/// grasp force, the hand-off force, the tear and the needle's centre.
pub fn frames_csv(frames: &[SutureFrame]) -> String {
    let mut out = String::from(
        "time_s,phase,mode_1,mode_2,jaw_1_rad,jaw_2_rad,grasp_force_1_n,grasp_force_2_n,handoff_force_n,tear_m,needle_x_m,needle_y_m,needle_z_m\n",
    );
    for f in frames {
        let mode = |m: &Mode| format!("{m:?}");
        let phase = serde_json::to_value(f.phase)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        let p = f.world_t_nd.translation;
        out.push_str(&format!(
            "{:.4},{phase},{},{},{:.4},{:.4},{:.6},{:.6},{},{:.6e},{:.6},{:.6},{:.6}\n",
            f.time,
            mode(&f.modes[0]),
            mode(&f.modes[1]),
            f.jaw[0],
            f.jaw[1],
            f.grasp_force[0],
            f.grasp_force[1],
            f.handoff_force.map_or(String::new(), |v| format!("{v:.6}")),
            f.tear,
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
    /// The track's lateral slip at entry and exit, summed (mm).
    pub tissue_tear_mm: f64,
    /// Largest force between the two grips while both held the needle (N).
    pub handoff_peak_force_n: Option<f64>,
    /// Time from the start to the needle through (s).
    pub completion_s: Option<f64>,
    /// Times the needle was lost: slips out of a jaw, and falls.
    pub drops: usize,
    /// Each phase: when it started and each arm's mode in most of its frames.
    pub phases: Vec<PhaseRecord>,
    /// Every event of the task physics, timed.
    pub events: Vec<TimedEvent>,
}

/// One phase of the timeline.
#[derive(Clone, Debug, Serialize)]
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
    /// The figures of a run whose task ended with `ended`, whose physics logged `events`
    /// and tore the tissue by `tear` (m), over `frames`.
    pub(super) fn new(
        spec: &SutureSpec,
        ended: Option<(f64, Result<(), SutureFailure>)>,
        events: &[TimedEvent],
        tear: f64,
        frames: &[SutureFrame],
        timeline: &[(SuturePhase, f64)],
    ) -> Self {
        let world_t_ph = spec.world_t_ph();
        let planned = |p: &[f64; 3]| world_t_ph.transform_point(&Point3::from(*p));
        let first =
            |f: &dyn Fn(&TaskEvent) -> Option<[f64; 3]>| events.iter().find_map(|e| f(&e.event));
        let entry = first(&|e| match e {
            TaskEvent::Tissue(TissueEvent::Punctured { at, .. }) => Some(*at),
            _ => None,
        });
        let exit = first(&|e| match e {
            TaskEvent::Tissue(TissueEvent::Exited { at }) => Some(*at),
            _ => None,
        });
        let mm = |at: Option<[f64; 3]>, p: &[f64; 3]| {
            at.map(|a| (Point3::from(a) - planned(p)).norm() * 1e3)
        };
        let slipped_at: Vec<f64> = events
            .iter()
            .filter(|e| matches!(e.event, TaskEvent::Slipped { .. }))
            .map(|e| e.time)
            .collect();
        let falls_not_from_slips = events
            .iter()
            .filter(|e| matches!(e.event, TaskEvent::Dropped) && !slipped_at.contains(&e.time))
            .count();
        let handoff = frames
            .iter()
            .filter_map(|f| f.handoff_force)
            .fold(None, |m: Option<f64>, f| Some(m.map_or(f, |m| m.max(f))));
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
        let (success, reason, completion) = match ended {
            Some((t, Ok(()))) => (true, None, Some(t)),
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
            entry_error_mm: mm(entry, &spec.plan.entry),
            exit_error_mm: mm(exit, &spec.plan.exit),
            tissue_tear_mm: tear * 1e3,
            handoff_peak_force_n: handoff,
            completion_s: completion,
            drops: slipped_at.len() + falls_not_from_slips,
            phases,
            events: events.to_vec(),
        }
    }
}
