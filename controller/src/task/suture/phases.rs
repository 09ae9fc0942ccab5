//! One cycle of the suture's state machine: the checks that hold in every phase, then each
//! phase's goals, jaw commands and operation transitions, and when it ends.

use super::{ArmView, SutureCommand, SutureFailure, SuturePhase, SutureTask};
use ctwin_geometry::Pose;
use nalgebra::Point3;

/// What the arms are told this cycle: goals (`ph_T_tip`), jaw commands (rad) and which arm
/// follows open loop.
struct Commanded {
    goals: [Option<Pose>; 2],
    jaw: [f64; 2],
    open_loop: [bool; 2],
}

/// The cycle's time and the arms as the caller sees them.
struct Now<'a> {
    /// Time (s).
    t: f64,
    /// Time since the phase started (s).
    elapsed: f64,
    arms: &'a [ArmView; 2],
}

impl Now<'_> {
    /// Arm `arm`'s tip, which every phase that moves it needs.
    fn tip(&self, arm: usize) -> Result<Pose, SutureFailure> {
        self.arms[arm]
            .ph_t_tip
            .ok_or(SutureFailure::NoTipPose { arm })
    }
}

impl SuturePhase {
    /// Which arms must hold the needle in this phase.
    fn holders(self) -> [bool; 2] {
        match self {
            SuturePhase::ToEntry
            | SuturePhase::Insert
            | SuturePhase::Approach2
            | SuturePhase::Descend2
            | SuturePhase::Grasp2 => [true, false],
            SuturePhase::BothHold => [true, true],
            SuturePhase::Release1 | SuturePhase::Retreat1 | SuturePhase::PullThrough => {
                [false, true]
            }
            _ => [false, false],
        }
    }
}

impl SutureTask {
    /// One cycle at time `t` (s) with the arms as `arms` shows them: the commands, or why the
    /// task ended.
    pub fn step(&mut self, t: f64, arms: &[ArmView; 2]) -> Result<SutureCommand, SutureFailure> {
        if self.since.is_none() {
            self.enter(SuturePhase::Approach1, t);
        }
        // The command is the phase's that made it, even when it ends the phase.
        let phase = self.phase;
        let since = self.since.unwrap_or(t);
        let now = Now {
            t,
            elapsed: t - since,
            arms,
        };
        let must_hold = self.phase.holders();
        for arm in 0..2 {
            if must_hold[arm] && !arms[arm].holding {
                return Err(SutureFailure::Dropped { arm });
            }
        }
        let open = self.plan.jaw_open;
        let mut c = Commanded {
            goals: [None, None],
            jaw: [open, open],
            open_loop: [false, false],
        };
        match self.phase {
            SuturePhase::Approach1 => {
                let to = self.above(&self.grasp_pose(0, &self.plan.ph_t_nd_start));
                self.approach(&now, 0, &to, SuturePhase::Descend1, &mut c)?;
            }
            SuturePhase::Descend1 => {
                let to = self.grasp_pose(0, &self.plan.ph_t_nd_start);
                self.approach(&now, 0, &to, SuturePhase::Grasp1, &mut c)?;
            }
            SuturePhase::Grasp1 => self.grasp(&now, 0, &mut c)?,
            SuturePhase::Grasp2 => self.grasp(&now, 1, &mut c)?,
            SuturePhase::ToEntry => self.bring_to_entry(&now, &mut c)?,
            SuturePhase::Insert => {
                let next = SuturePhase::Approach2;
                self.turn(&now, 0, 0.0, self.insert_turn, next, &mut c)?;
            }
            SuturePhase::PullThrough => {
                let next = SuturePhase::Done;
                self.turn(&now, 1, self.handed_over(), self.pull_turn, next, &mut c)?;
            }
            SuturePhase::Approach2 | SuturePhase::Descend2 => self.approach2(&now, &mut c)?,
            SuturePhase::BothHold => self.both_hold(&now, &mut c)?,
            SuturePhase::Release1 => {
                c.jaw[1] = 0.0;
                c.open_loop[1] = true;
                c.goals[0] = Some(self.grasp_pose(0, &self.turned(self.handed_over())));
                self.timed_out(now.elapsed, 0.0)?;
                if arms[0].jaw_opening >= 0.9 * open {
                    self.enter(SuturePhase::Retreat1, t);
                }
            }
            SuturePhase::Retreat1 => {
                c.jaw[1] = 0.0;
                let to = self.above(&self.grasp_pose(0, &self.turned(self.handed_over())));
                self.approach(&now, 0, &to, SuturePhase::PullThrough, &mut c)?;
            }
            SuturePhase::Done => c.goals = [None, None],
        }
        Ok(SutureCommand {
            phase,
            goals: c.goals,
            jaw: c.jaw,
            open_loop: c.open_loop,
        })
    }

    /// Arm `arm` along this phase's path to `to`; `next` once it is there.
    fn approach(
        &mut self,
        now: &Now<'_>,
        arm: usize,
        to: &Pose,
        next: SuturePhase,
        c: &mut Commanded,
    ) -> Result<(), SutureFailure> {
        let (goal, done) = self.follow(arm, &now.tip(arm)?, to, now.elapsed)?;
        c.goals[arm] = Some(goal);
        if done {
            self.enter(next, now.t);
        }
        Ok(())
    }

    /// Arm `arm` closes its jaw where it is (arm 1 holding the needle where it inserted it,
    /// for arm 2's grasp) until it holds the needle (a miss when it shuts on nothing), and
    /// notes where in its jaw the needle sits.
    fn grasp(&mut self, now: &Now<'_>, arm: usize, c: &mut Commanded) -> Result<(), SutureFailure> {
        c.jaw[arm] = 0.0;
        if arm == 1 {
            c.jaw[0] = 0.0;
            c.goals[0] = Some(self.grasp_pose(0, &self.turned(self.insert_turn)));
        }
        c.goals[arm] = Some(now.tip(arm)?);
        self.timed_out(now.elapsed, 0.0)?;
        // Closed as far as it goes: holding, or a miss.
        if now.arms[arm].holding {
            // Where the needle is now: in its stand, or in arm 1's jaw.
            let ph_t_nd = if arm == 0 {
                self.plan.ph_t_nd_start
            } else {
                now.tip(0)?
                    * self.held[0]
                        .unwrap_or_else(|| self.planned_grasp(0, &Pose::identity()).inverse())
            };
            self.held[arm] = Some(now.tip(arm)?.inverse() * ph_t_nd);
            let next = if arm == 0 {
                SuturePhase::ToEntry
            } else {
                SuturePhase::BothHold
            };
            self.enter(next, now.t);
        } else if now.arms[arm].jaw_opening <= 1e-3 {
            return Err(SutureFailure::MissedGrasp { arm });
        }
        Ok(())
    }

    /// Arm 1 brings the needle's tip to the entry point; the task ends when it lands beyond
    /// the plan's tolerance.
    fn bring_to_entry(&mut self, now: &Now<'_>, c: &mut Commanded) -> Result<(), SutureFailure> {
        c.jaw[0] = 0.0;
        let to = self.grasp_pose(0, &self.ph_t_nd_entry);
        let (goal, done) = self.follow(0, &now.tip(0)?, &to, now.elapsed)?;
        c.goals[0] = Some(goal);
        if done {
            // The needle's tip, as arm 1's tip and its grasp put it.
            let jaw_t_nd = self.grasp_pose(0, &Pose::identity()).inverse();
            let tip_p = (now.tip(0)? * jaw_t_nd).transform_point(&self.plan.needle.tip());
            let error = (tip_p - Point3::from(self.plan.entry)).norm();
            if error > self.plan.entry_tolerance {
                return Err(SutureFailure::EntryBeyondTolerance { error });
            }
            self.enter(SuturePhase::Insert, now.t);
        }
        Ok(())
    }

    /// Arm `arm` turns the needle about its centre from `from` by `turn` (rad) at the plan's
    /// turning speed (the insertion, the pull-through); `next` once the turn is done and
    /// reached.
    fn turn(
        &mut self,
        now: &Now<'_>,
        arm: usize,
        from: f64,
        turn: f64,
        next: SuturePhase,
        c: &mut Commanded,
    ) -> Result<(), SutureFailure> {
        c.jaw[arm] = 0.0;
        let duration = turn / self.plan.turn_speed;
        self.timed_out(now.elapsed, duration)?;
        let theta = from + turn * (now.elapsed / duration).min(1.0);
        c.goals[arm] = Some(self.grasp_pose(arm, &self.turned(theta)));
        let end = self.grasp_pose(arm, &self.turned(from + turn));
        if now.elapsed >= duration && self.reached(&now.tip(arm)?, &end) {
            self.enter(next, now.t);
        }
        Ok(())
    }

    /// Arm 1 holds the inserted needle while arm 2 approaches its grasp near the tip from
    /// above, then descends to it.
    fn approach2(&mut self, now: &Now<'_>, c: &mut Commanded) -> Result<(), SutureFailure> {
        c.jaw[0] = 0.0;
        c.goals[0] = Some(self.grasp_pose(0, &self.turned(self.insert_turn)));
        let grasp = self.grasp_pose(1, &self.turned(self.insert_turn));
        let (to, next) = if self.phase == SuturePhase::Approach2 {
            (self.above(&grasp), SuturePhase::Descend2)
        } else {
            (grasp, SuturePhase::Grasp2)
        };
        self.approach(now, 1, &to, next, c)
    }

    /// The paper's operation transition: both hold the needle while arm 1 turns it on, arm 2
    /// open loop following through its compliance; then where the needle sits in arm 2's jaw
    /// is read again from both tips.
    fn both_hold(&mut self, now: &Now<'_>, c: &mut Commanded) -> Result<(), SutureFailure> {
        c.jaw = [0.0, 0.0];
        let duration = self
            .plan
            .handoff_dwell
            .max(self.plan.handoff_turn / self.plan.turn_speed);
        let theta = self.insert_turn + self.plan.handoff_turn * (now.elapsed / duration).min(1.0);
        c.goals[0] = Some(self.grasp_pose(0, &self.turned(theta)));
        c.open_loop[1] = true;
        if now.elapsed >= duration {
            // Where the needle sits in arm 2's jaw now (it has followed through its
            // compliance): from both tips, with the needle where arm 1 holds it.
            if let Some(held0) = self.held[0] {
                self.held[1] = Some(now.tip(1)?.inverse() * now.tip(0)? * held0);
            }
            self.enter(SuturePhase::Release1, now.t);
        }
        Ok(())
    }
}
