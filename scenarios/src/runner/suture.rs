//! The dual-arm suture on the twin (paper §V.C): the controller's [`SutureTask`] gives each
//! frame's goals, jaw commands and operation transitions from what the control cycle
//! estimates; the twin's task physics (rapier: needle, grape, grasps) answers. This module is
//! the glue on the robot's side of the driver traits (goal frames, holding a pose, the jaw's
//! commands); the suture's record and figures are [`crate::record::SutureRecord`].

use crate::record::{SutureFrame, SutureOutcome, SutureRecord, SutureTruth};
use crate::spec::{LoopSpec, SutureSpec};
use ctwin_controller::control::{ArmGoal, CycleReport};
use ctwin_controller::driver::ManipulatorDriver;
use ctwin_controller::kinematics::{Configuration, ManipulatorGeometry, forward_kinematics};
use ctwin_controller::task::{ArmView, SutureCommand, SutureFailure, SuturePhase, SutureTask};
use ctwin_geometry::Pose;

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
    /// The torque each jaw reported closing with this frame (N m).
    jaw_effort: [f64; 2],
    /// How the task ended, and when (s).
    pub(super) ended: Option<(f64, Result<(), SutureFailure>)>,
    pub(super) frames: Vec<SutureFrame>,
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
            jaw_effort: [0.0; 2],
            ended: None,
            frames: Vec::new(),
        })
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
        let command = self.step_task(time, &views);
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
        let out: [Pose; 2] =
            std::array::from_fn(|k| self.goal_of(k, goals[k], open_loop[k], measured[k], first[k]));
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

    /// The task's command at `time`, unless it has ended (its end, success or failure, is
    /// kept with its time).
    fn step_task(&mut self, time: f64, views: &[ArmView; 2]) -> Option<SutureCommand> {
        if self.ended.is_some() {
            return None;
        }
        match self.task.step(time, views) {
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
        }
    }

    /// Arm `k`'s pose goal in the trocar frame: the task's goal when it gives one (held
    /// afterwards), else the goal held.
    fn goal_of(
        &mut self,
        k: usize,
        goal: Option<Pose>,
        open_loop: bool,
        measured: &ctwin_controller::kinematics::Configuration,
        first: Pose,
    ) -> Pose {
        if let Some(g) = goal {
            let g = self.tc_t_ph(k) * g;
            self.held_goal[k] = Some(g);
            return g;
        }
        // Entering open loop with no goal: hold the pose the model gives the configuration it
        // is in (no jump to the nominal IK of an old goal); the arm then follows through its
        // compliance.
        if open_loop && !self.was_open[k] {
            self.held_goal[k] = Some(forward_kinematics(&self.geometry[k], measured).tc_t_tip);
        }
        // Back to closed loop with no goal: hold where the tip is now (it has followed the
        // other arm; the kinematics' pose is off by the plant's mismatch, and pulling the tip
        // back onto it would drag the needle).
        if !open_loop && self.was_open[k] {
            self.held_goal[k] = self.current[k];
        }
        self.held_goal[k].or(self.current[k]).unwrap_or(first)
    }

    /// What the controllers fed back this frame (`tc_T_tip`).
    pub(super) fn fed_back(&mut self, k: usize, tc_t_tip: Pose) {
        self.current[k] = Some(tc_t_tip);
    }

    /// The suture's part of a runner step, before the cycle: each arm's goal in frame `k`
    /// (open loop where the task or the arm's mode says so) and the jaws' commands, from
    /// what the drivers measure.
    pub(super) fn goals(
        &mut self,
        spec: &LoopSpec,
        k: usize,
        drivers: &mut [&mut dyn ManipulatorDriver],
    ) -> anyhow::Result<(Vec<ArmGoal>, [f64; 2])> {
        let mut openings = [(0.0, 0.0); 2];
        let mut measured = [Configuration::default_start(); 2];
        for (a, d) in drivers.iter_mut().enumerate().take(2) {
            let jaw = d.jaw_measured_js()?;
            openings[a] = jaw.map_or((0.0, 0.0), |j| (j.position, j.velocity.unwrap_or(0.0)));
            self.jaw_effort[a] = jaw.and_then(|j| j.effort).unwrap_or(0.0);
            measured[a] = d.measured_js()?.position;
        }
        let first = [spec.arms[0].targets[0], spec.arms[1].targets[0]];
        let time = k as f64 * spec.dt;
        let (targets, open_loop, jaw) =
            self.command(time, openings, [&measured[0], &measured[1]], first);
        let goals = (0..2)
            .map(|a| ArmGoal {
                target: targets[a],
                operation_transition: open_loop[a] || !spec.arms[a].closed_loop,
            })
            .collect();
        Ok((goals, jaw))
    }

    /// The suture's part of a runner step, after the cycle: the jaws' commands, and what each
    /// controller fed back.
    pub(super) fn command_jaws(
        &mut self,
        spec: &LoopSpec,
        drivers: &mut [&mut dyn ManipulatorDriver],
        jaw: [f64; 2],
        report: &CycleReport,
    ) -> anyhow::Result<()> {
        send_jaws(drivers, jaw)?;
        self.note_fed_back(spec, report);
        Ok(())
    }

    /// What each controller fed back this frame: vision whenever the tracker has it (a forced
    /// open loop still sees the marker), else what the controller fed back; an arm run open
    /// loop has no vision feedback at all, only its kinematics.
    pub(super) fn note_fed_back(&mut self, spec: &LoopSpec, report: &CycleReport) {
        for a in 0..2 {
            let out = &report.arms[a].output;
            let seen = out.vision.filter(|_| spec.arms[a].closed_loop);
            self.fed_back(a, seen.unwrap_or(out.current));
        }
    }

    /// This frame's record: the task's phase, the arms' modes and the task world's truth.
    pub(super) fn note_frame(&mut self, report: &CycleReport, truth: &SutureTruth) {
        let modes = [report.arms[0].output.mode, report.arms[1].output.mode];
        self.frames.push(SutureFrame::new(
            report.time,
            self.task.phase(),
            modes,
            self.jaw_effort,
            truth,
        ));
    }

    /// The run's record, the task world's truth at its end being `last`.
    pub(super) fn record(&self, spec: &SutureSpec, last: &SutureTruth) -> SutureRecord {
        SutureRecord {
            outcome: SutureOutcome::new(spec, self.ended, last, &self.frames, self.task.timeline()),
            frames: self.frames.clone(),
        }
    }
}

/// The jaws' commands to the first two drivers.
pub(super) fn send_jaws(
    drivers: &mut [&mut dyn ManipulatorDriver],
    jaw: [f64; 2],
) -> anyhow::Result<()> {
    for (a, d) in drivers.iter_mut().enumerate().take(2) {
        d.jaw_servo_jp(jaw[a])?;
    }
    Ok(())
}
