//! The dual-arm suture of the paper's §V.C as a state machine that runs on the robot: it reads
//! each arm's tip pose (as the control cycle estimates it) and gripper, and gives each arm its
//! goal, its jaw command and whether it is to follow open loop (the paper's operation
//! transition while both hold the needle).
//!
//! Phases: arm 1 approaches the needle where it waits, grasps it near the tail, brings its tip
//! to the entry point, and inserts it by turning it about its centre (closed loop) until the
//! tip is out past the exit point; arm 2 grasps the needle near the tip; both hold it — arm 1
//! closed loop, arm 2 open loop, following through its compliance — ; arm 1 lets go and backs
//! off; arm 2, closed loop again, pulls the needle through along its arc. A missed grasp, a
//! needle lost from a jaw, an entry beyond tolerance or a phase that does not finish in time
//! ends the task with its reason.
//!
//! Frames: everything is planned in `{ph}`, the phantom's frame (the grape's centre, z up); the
//! caller turns goals into each arm's `tc_T_tip` through its registration. The jaw's frame
//! `{jaw}` is the instrument's tip frame at the grasp point; at a grasp it has `{nd}`'s axes.

use super::needle::NeedleGeometry;
use ctwin_geometry::Pose;
use ctwin_geometry::pose::angle_error;
use nalgebra::{Point3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// What the task plans with. Defaults: the ½-circle 6 mm needle, arm 1 grasping 0.35 rad from
/// the tail and arm 2 0.35 rad from the tip, approaches along the jaw from 5 mm back, 3 mm/s and 15°/s along
/// the paths, 0.4 mm / 3° to call a goal reached, entry within 1 mm, each phase within 8 s.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuturePlan {
    /// The needle.
    pub needle: NeedleGeometry,
    /// `ph_T_nd` where the needle waits to be picked up.
    pub ph_t_nd_start: Pose,
    /// Planned entry point in `{ph}` (m), on the grape.
    pub entry: [f64; 3],
    /// Planned exit point in `{ph}` (m), on the grape.
    pub exit: [f64; 3],
    /// Where along the arc each arm grasps (rad from the tail).
    pub grasp_at: [f64; 2],
    /// Each arm's jaw `{jaw}` against the needle's axes at its grasp point: roll, pitch, yaw
    /// (rad, [`Pose::from_rpy`]). With `{nd}`'s z (the arc's normal) along an instrument's
    /// axis the insertion is a roll about that axis, as a surgeon drives a needle; the
    /// defaults put arm 1's tip along −z_nd and arm 2's along +z_nd.
    pub jaw_rpy: [[f64; 3]; 2],
    /// How far back along the jaw's axis from a grasp the approach ends (m).
    pub approach_height: f64,
    /// Speed along the paths (m/s).
    pub speed: f64,
    /// Turning speed along the paths and of the insertion (rad/s).
    pub turn_speed: f64,
    /// Distance to a goal within which it counts as reached (m).
    pub reach_tolerance: f64,
    /// Angle to a goal within which it counts as reached (rad).
    pub turn_tolerance: f64,
    /// Largest distance of the needle's tip from the entry point when insertion starts (m).
    pub entry_tolerance: f64,
    /// How far past the exit the tip is driven before arm 2 takes it (rad along the arc).
    pub overshoot: f64,
    /// How far past the exit the tail is pulled to end the suture (rad along the arc).
    pub pull_overshoot: f64,
    /// Longest a phase may take (s).
    pub phase_timeout: f64,
    /// How long both arms hold the needle before arm 1 lets go, at least (s).
    pub handoff_dwell: f64,
    /// How far arm 1 turns the needle on while both hold it (rad): arm 2 follows — through its
    /// compliance when switched to open loop (the paper's "follow the motion of manipulator
    /// #1 passively"), against its own closed loop when not.
    pub handoff_turn: f64,
    /// Jaw opening when open (rad).
    pub jaw_open: f64,
}

impl Default for SuturePlan {
    fn default() -> Self {
        Self {
            needle: NeedleGeometry::default(),
            ph_t_nd_start: Self::raised_entry_pose(
                &NeedleGeometry::default(),
                &ENTRY,
                &EXIT,
                START_HEIGHT,
            ),
            entry: ENTRY,
            exit: EXIT,
            grasp_at: [0.35, std::f64::consts::PI - 0.35],
            jaw_rpy: [[std::f64::consts::PI, 0.0, 0.0], [0.0, 0.0, 0.0]],
            approach_height: 5e-3,
            speed: 3e-3,
            turn_speed: 15f64.to_radians(),
            reach_tolerance: 0.4e-3,
            turn_tolerance: 2f64.to_radians(),
            entry_tolerance: 1e-3,
            overshoot: 0.7,
            pull_overshoot: 0.2,
            phase_timeout: 8.0,
            handoff_dwell: 1.5,
            handoff_turn: 0.2,
            jaw_open: 60f64.to_radians(),
        }
    }
}

/// Default entry point in `{ph}` (m): on an 11 mm grape, 4.5 mm before its top (towards −y).
const ENTRY: [f64; 3] = [0.0, -4.5e-3, 10.04e-3];
/// Default exit point: 4.5 mm behind the top.
const EXIT: [f64; 3] = [0.0, 4.5e-3, 10.04e-3];
/// Default height of the needle's stand above the entry pose (m).
const START_HEIGHT: f64 = 12e-3;

impl SuturePlan {
    /// `ph_T_nd` of the entry pose of `needle` for `entry` and `exit`, raised by `height`
    /// along `{ph}` z: where a stand holds the needle ready, so that carrying it to the
    /// entry is a straight descent. The default plan's chord has a valid entry pose.
    pub fn raised_entry_pose(
        needle: &NeedleGeometry,
        entry: &[f64; 3],
        exit: &[f64; 3],
        height: f64,
    ) -> Pose {
        let (pose, _) = entry_pose(needle, &Point3::from(*entry), &Point3::from(*exit))
            .unwrap_or((Pose::identity(), 0.0));
        Pose::new(pose.rotation, pose.translation + Vector3::z() * height)
    }
}

/// The phases, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SuturePhase {
    /// Arm 1 to above its grasp point.
    Approach1,
    /// Arm 1 down to the grasp point, jaw open.
    Descend1,
    /// Arm 1 closes its jaw.
    Grasp1,
    /// Arm 1 carries the needle until its tip is at the entry point.
    ToEntry,
    /// Arm 1 turns the needle about its centre through the tissue, closed loop.
    Insert,
    /// Arm 2 to above its grasp point near the needle's tip.
    Approach2,
    /// Arm 2 down to the grasp point.
    Descend2,
    /// Arm 2 closes its jaw.
    Grasp2,
    /// Both hold: arm 1 closed loop, arm 2 open loop.
    BothHold,
    /// Arm 1 opens its jaw (arm 2 still open loop).
    Release1,
    /// Arm 1 backs off; arm 2 back to closed loop.
    Retreat1,
    /// Arm 2, closed loop again, pulls the needle through along its arc.
    PullThrough,
    /// The needle is through.
    Done,
}

/// Why the task ended early.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum SutureFailure {
    /// Arm `arm` (0 or 1) closed its jaw and holds nothing.
    MissedGrasp {
        /// Which arm.
        arm: usize,
    },
    /// Arm `arm` lost the needle while it was to hold it.
    Dropped {
        /// Which arm.
        arm: usize,
    },
    /// The tip was `error` (m) from the entry point when insertion was to start.
    EntryBeyondTolerance {
        /// Distance (m).
        error: f64,
    },
    /// `phase` did not finish within the timeout.
    Timeout {
        /// The phase.
        phase: SuturePhase,
    },
    /// An arm's tip pose was not known when the phase needed it.
    NoTipPose {
        /// Which arm.
        arm: usize,
    },
    /// The task ran to its end, but the needle is not through the tissue: it never punctured
    /// the skin, or its tip never came out. The task reads only what a robot gives and cannot
    /// tell (a needle driven past the grape feels like one driven through it); the record,
    /// which has the task world's truth, judges this.
    NotThrough {
        /// Whether the skin was punctured at all.
        punctured: bool,
    },
}

/// The band of a closed jaw's opening (rad) in which it holds something: stopped on a wire
/// (blades hinged 5.1 mm behind the grasp point stop on a 0.3–0.5 mm wire there at
/// 3.4–5.6°, on one a little further in at up to ~8°), neither fully shut on nothing nor still
/// open.
pub const HOLDING_OPENING: [f64; 2] = [0.01, 0.15];

/// A jaw moving slower than this (rad/s) has stopped.
pub const STOPPED_JAW: f64 = 0.05;

/// One arm as the task sees it this cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmView {
    /// `ph_T_tip` as the control cycle estimates it (vision, or the prediction), if known.
    pub ph_t_tip: Option<Pose>,
    /// Jaw opening (rad), as `jaw/measured_js` gives it.
    pub jaw_opening: f64,
    /// Whether the jaw holds something (a grasp sensor, or a jaw stopped on the wire).
    pub holding: bool,
}

impl ArmView {
    /// An arm whose jaw, commanded to `commanded` (rad), measures `opening` (rad) moving at
    /// `velocity` (rad/s): it holds something when commanded shut and stopped (under
    /// [`STOPPED_JAW`]) in [`HOLDING_OPENING`] — a jaw closing on nothing passes through the
    /// band on its way to shut.
    pub fn from_jaw(ph_t_tip: Option<Pose>, opening: f64, velocity: f64, commanded: f64) -> Self {
        Self {
            ph_t_tip,
            jaw_opening: opening,
            holding: commanded <= HOLDING_OPENING[0]
                && velocity.abs() < STOPPED_JAW
                && (HOLDING_OPENING[0]..=HOLDING_OPENING[1]).contains(&opening),
        }
    }
}

/// What the task asks of the arms this cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SutureCommand {
    /// The phase it is in.
    pub phase: SuturePhase,
    /// Each arm's goal `ph_T_tip`; `None`: hold where it is.
    pub goals: [Option<Pose>; 2],
    /// Each arm's jaw command (rad).
    pub jaw: [f64; 2],
    /// Each arm to follow open loop (the operation transition).
    pub open_loop: [bool; 2],
}

/// A path from one pose to another at the plan's speeds.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    from: Pose,
    to: Pose,
    duration: f64,
}

impl Segment {
    fn new(from: Pose, to: Pose, plan: &SuturePlan) -> Self {
        let d = (to.translation - from.translation).norm() / plan.speed;
        let r = angle_error(&to.rotation, &from.rotation).norm() / plan.turn_speed;
        Self {
            from,
            to,
            duration: d.max(r).max(1e-3),
        }
    }

    fn at(&self, t: f64) -> Pose {
        self.from
            .interpolate(&self.to, (t / self.duration).clamp(0.0, 1.0))
    }
}

/// The suture task.
#[derive(Clone, Debug, PartialEq)]
pub struct SutureTask {
    plan: SuturePlan,
    phase: SuturePhase,
    /// Time the phase started (s).
    since: Option<f64>,
    /// The phase's path for the arm that moves, and which arm.
    path: Option<(usize, Segment)>,
    /// `ph_T_nd` with the tip at the entry point, the arc through the exit.
    ph_t_nd_entry: Pose,
    /// The insertion's turn (rad) to bring the tip past the exit.
    insert_turn: f64,
    /// The turn (rad) from the entry pose to the exit.
    bite_turn: f64,
    /// The turn of the pull-through (rad).
    pull_turn: f64,
    /// Phases with the times they started (s).
    timeline: Vec<(SuturePhase, f64)>,
    /// `jaw_T_nd` of each arm's grasp as it was made: from the tip's estimate when the jaw
    /// closed and where the needle was then (in its stand, or in the other jaw). The paths
    /// after a grasp plan with it, so that where the jaw happened to close on the wire (within
    /// the reach tolerance of the plan) does not carry into the entry and exit.
    held: [Option<Pose>; 2],
}

/// `ph_T_nd` of a needle of `needle` whose tip is at `entry` and whose arc, turned about its
/// centre, passes through `exit` below its centre (the arc's plane vertical, the centre above
/// the chord); and the turn from entry to exit (rad). `None` when the chord is longer than the
/// needle's diameter.
pub fn entry_pose(
    needle: &NeedleGeometry,
    entry: &Point3<f64>,
    exit: &Point3<f64>,
) -> Option<(Pose, f64)> {
    let chord = exit - entry;
    let half = 0.5 * chord.norm();
    if !(half > 1e-9 && half < needle.radius) {
        return None;
    }
    let up = Vector3::z();
    let along = chord / chord.norm();
    // The plane's upward direction across the chord.
    let lift = (up - along * up.dot(&along)).try_normalize(1e-9)?;
    let centre = entry + chord * 0.5 + lift * (needle.radius * needle.radius - half * half).sqrt();
    // {nd}: the tip (angle `arc`) at the entry, travel towards the exit below the centre.
    let arc = needle.arc;
    let to_entry = (entry - centre) / needle.radius;
    // point(arc) = r (cos arc, sin arc, 0) must be to_entry: x_nd, y_nd from the plane's basis.
    let normal = to_entry.cross(&(exit - centre)).normalize();
    // Travel direction at the tip, in {ph}: from the entry round towards the exit (the short
    // way, below the centre) is normal × to_entry.
    let travel = normal.cross(&to_entry);
    // tangent(arc) = (−sin arc, cos arc, 0) is travel; point(arc)/r = (cos arc, sin arc, 0) is
    // to_entry: so x_nd = cos arc · to_entry − sin arc · travel, y_nd = sin arc · to_entry +
    // cos arc · travel, z_nd = x_nd × y_nd (= normal).
    let (s, c) = arc.sin_cos();
    let x = to_entry * c - travel * s;
    let y = to_entry * s + travel * c;
    let z = x.cross(&y);
    let pose = Pose::new(Rotation3::from_basis_unchecked(&[x, y, z]), centre.coords);
    let turn = to_entry.angle(&((exit - centre) / needle.radius));
    Some((pose, turn))
}

impl SutureTask {
    /// A task for `plan`; `None` when its entry and exit cannot be joined by the needle.
    pub fn new(plan: SuturePlan) -> Option<Self> {
        let (ph_t_nd_entry, turn) = entry_pose(
            &plan.needle,
            &Point3::from(plan.entry),
            &Point3::from(plan.exit),
        )?;
        // Past the exit by the overshoot, keeping arm 1's grasp outside (it must not enter).
        let insert_turn = turn + plan.overshoot;
        // Pull until the tail has passed the exit by its overshoot: the tail reaches the entry
        // at a turn of `arc`, the exit at `arc + turn`.
        let pull_turn =
            plan.needle.arc + turn + plan.pull_overshoot - insert_turn - plan.handoff_turn;
        Some(Self {
            plan,
            phase: SuturePhase::Approach1,
            since: None,
            path: None,
            ph_t_nd_entry,
            insert_turn,
            bite_turn: turn,
            pull_turn,
            timeline: Vec::new(),
            held: [None, None],
        })
    }

    /// The plan.
    pub fn plan(&self) -> &SuturePlan {
        &self.plan
    }

    /// The phase it is in.
    pub fn phase(&self) -> SuturePhase {
        self.phase
    }

    /// Phases with the times they started (s).
    pub fn timeline(&self) -> &[(SuturePhase, f64)] {
        &self.timeline
    }

    /// `ph_T_nd` with the tip at the entry (the insertion turns it about its z).
    pub fn ph_t_nd_entry(&self) -> Pose {
        self.ph_t_nd_entry
    }

    /// The insertion's turn, from the entry pose (rad).
    pub fn insert_turn(&self) -> f64 {
        self.insert_turn
    }

    /// The turn from the entry pose to the tip at the exit (rad).
    pub fn bite_turn(&self) -> f64 {
        self.bite_turn
    }

    /// Where the needle is turned to when arm 1 lets go (rad from the entry pose).
    pub fn handed_over(&self) -> f64 {
        self.insert_turn + self.plan.handoff_turn
    }

    /// The pull-through's turn, after the hand-over (rad).
    pub fn pull_turn(&self) -> f64 {
        self.pull_turn
    }

    /// `ph_T_nd` turned by `theta` (rad) about its centre from the entry pose, as the plan
    /// drives it.
    pub fn planned_needle(&self, theta: f64) -> Pose {
        self.turned(theta)
    }

    /// `ph_T_jaw` of arm `arm`'s grasp on a needle at `ph_t_nd`: as the grasp was made once
    /// it is, as planned before.
    pub fn grasp_pose(&self, arm: usize, ph_t_nd: &Pose) -> Pose {
        match self.held[arm] {
            Some(jaw_t_nd) => *ph_t_nd * jaw_t_nd.inverse(),
            None => self.planned_grasp(arm, ph_t_nd),
        }
    }

    /// `ph_T_jaw` of arm `arm`'s grasp on a needle at `ph_t_nd` as the plan puts it.
    pub fn planned_grasp(&self, arm: usize, ph_t_nd: &Pose) -> Pose {
        let a = self.plan.grasp_at[arm];
        let [roll, pitch, yaw] = self.plan.jaw_rpy[arm];
        *ph_t_nd * Pose::from_rpy(roll, pitch, yaw, self.plan.needle.point(a).coords)
    }

    /// `jaw_T_nd` of arm `arm`'s grasp as it was made, once it is.
    pub fn held(&self, arm: usize) -> Option<Pose> {
        self.held[arm]
    }

    /// Where a jaw approaching the grasp `p` starts its last stretch: backed off along its own
    /// axis, so that it comes in tip first with the wire between its open blades (coming down
    /// across them, a blade would land on the wire).
    fn above(&self, p: &Pose) -> Pose {
        Pose::new(
            p.rotation,
            p.translation - p.rotation * Vector3::z() * self.plan.approach_height,
        )
    }

    /// The needle turned by `theta` about its centre from the entry pose.
    fn turned(&self, theta: f64) -> Pose {
        self.ph_t_nd_entry
            * Pose::from_rotation(Rotation3::from_axis_angle(&Vector3::z_axis(), theta))
    }

    fn reached(&self, tip: &Pose, goal: &Pose) -> bool {
        (tip.translation - goal.translation).norm() <= self.plan.reach_tolerance
            && angle_error(&tip.rotation, &goal.rotation).norm() <= self.plan.turn_tolerance
    }

    /// The goal along this phase's path of arm `arm` (from `from`, where its tip was when the
    /// phase started, to `to`) at `elapsed` s into the phase, and whether the path is done and
    /// its end reached.
    fn follow(
        &mut self,
        arm: usize,
        from: &Pose,
        to: &Pose,
        elapsed: f64,
    ) -> Result<(Pose, bool), SutureFailure> {
        let seg = match self.path {
            Some((a, s)) if a == arm => s,
            _ => {
                let s = Segment::new(*from, *to, &self.plan);
                self.path = Some((arm, s));
                s
            }
        };
        self.timed_out(elapsed, seg.duration)?;
        Ok((
            seg.at(elapsed),
            elapsed >= seg.duration && self.reached(from, to),
        ))
    }

    /// A timeout when the phase has run past its planned `duration` by the plan's timeout.
    fn timed_out(&self, elapsed: f64, duration: f64) -> Result<(), SutureFailure> {
        if elapsed > duration + self.plan.phase_timeout {
            Err(SutureFailure::Timeout { phase: self.phase })
        } else {
            Ok(())
        }
    }

    fn enter(&mut self, phase: SuturePhase, t: f64) {
        self.phase = phase;
        self.since = Some(t);
        self.path = None;
        self.timeline.push((phase, t));
    }
}

mod phases;
#[cfg(test)]
mod tests;
