//! What an interactive session changes while the loop runs.

use ctwin_controller::control::ArmGoal;
use ctwin_geometry::Pose;
use ctwin_twin::KeyOverMarker;

/// What an interactive session changes while the loop runs (the sandbox); the defaults
/// leave the scenario as it is written.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LiveControls {
    /// Run on after the path (the last target held) instead of ending.
    pub endless: bool,
    /// Per arm: a target that replaces the scenario's (`tc_T_tip`, believed trocar frame).
    pub targets: Vec<Option<Pose>>,
    /// Per arm: open loop (`Some(true)`) or closed loop (`Some(false)`) over the scenario's.
    pub open_loop: Vec<Option<bool>>,
    /// The hex key: `Some` replaces the scenario's occlusion by this one (`Some(None)`: none).
    pub key: Option<Option<KeyOverMarker>>,
}

impl LiveControls {
    /// `goals` with the targets and loop modes these controls replace.
    pub fn applied_to(&self, mut goals: Vec<ArmGoal>) -> Vec<ArmGoal> {
        for (a, goal) in goals.iter_mut().enumerate() {
            if let Some(Some(target)) = self.targets.get(a) {
                goal.target = *target;
            }
            match self.open_loop.get(a) {
                Some(Some(true)) => goal.operation_transition = true,
                Some(Some(false)) => goal.operation_transition = false,
                _ => {}
            }
        }
        goals
    }
}
