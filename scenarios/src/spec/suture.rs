//! What a suture run does beside its two arms.

use ctwin_controller::Pose;
use ctwin_controller::task::{SuturePlan, SutureTask};
use ctwin_sim::task::TaskSpec;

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
