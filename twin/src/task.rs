//! The suture's task physics in the twin: the rapier world of needle, grape and grasps, fed
//! each frame with where the simulated tips are and whether their jaws are shut, and feeding
//! back to each arm the wrench its grasp holds (the next step's tip load of its rod) and the
//! wire between its jaws (the jaw's stop, which its encoder shows).

use crate::{TwinArm, TwinError};
use ctwin_controller::Pose;
use ctwin_render::scene::{Needle, Sphere};
use ctwin_sim::manipulator::SimulatedJaw;
use ctwin_sim::rod::Wrench;
use ctwin_sim::task::{JawInput, TaskEvent, TaskWorld};
use nalgebra::Point3;

/// The rod is quasi-static: it takes a new tip load at once. Coupled explicitly to a needle
/// held rigidly in the tissue (the track's 400 N/m against the arm's ~100 N/m) that would
/// ring; the tip load follows the grasp's wrench with this first-order lag instead (s), the
/// order of the arm's own structural response.
pub const DEFAULT_LOAD_LAG_S: f64 = 0.2;

/// One task event with the time it happened (s).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TimedEvent {
    /// Time (s).
    pub time: f64,
    /// What happened.
    #[serde(flatten)]
    pub event: TaskEvent,
}

/// The task world and what it feeds back to the arms.
pub struct TwinTask {
    world: TaskWorld,
    /// Each arm's tip load from its grasp ({world}, about the tip), as the rod takes it.
    loads: Vec<Wrench>,
    load_lag: f64,
    events: Vec<TimedEvent>,
}

impl TwinTask {
    /// `world` (one jaw per arm), tip loads lagging the grasps by `load_lag` (s).
    pub fn new(world: TaskWorld, load_lag: f64) -> Self {
        Self {
            world,
            loads: Vec::new(),
            load_lag,
            events: Vec::new(),
        }
    }

    /// The rapier world (needle pose, grasps, tissue).
    pub fn world(&self) -> &TaskWorld {
        &self.world
    }

    /// Every event so far.
    pub fn events(&self) -> &[TimedEvent] {
        &self.events
    }

    /// The wrench arm `k`'s grasp holds now ({world}, about its jaw), if it holds the needle.
    pub fn grasp_wrench(&self, k: usize) -> Option<Wrench> {
        self.world.grasp_wrench(k)
    }

    /// The needle and the grape as the renderer draws them.
    pub fn scene_parts(&self) -> (Needle, Sphere) {
        let spec = self.world.spec();
        let n = &spec.needle;
        let world_t_nd = self.world.needle_pose();
        let samples = 48;
        let frames = (0..=samples)
            .map(|i| {
                let a = n.arc * i as f64 / samples as f64;
                let p = world_t_nd.transform_point(&n.point(a));
                let t = world_t_nd.transform_vector(&n.tangent(a));
                let z = t.normalize();
                let x = world_t_nd.transform_vector(&nalgebra::Vector3::z());
                let y = z.cross(&x);
                Pose::new(
                    nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]),
                    p.coords,
                )
            })
            .collect();
        (
            Needle {
                frames,
                radius: 0.5 * n.wire_diameter,
            },
            Sphere {
                centre: Point3::from(spec.phantom.centre),
                radius: spec.phantom.radius,
                emissive: false,
            },
        )
    }

    /// After the arms have moved (time `time`, step `dt`): step the task world with their
    /// tips and jaws, then give each arm its grasp's load and its jaw's stop for the next
    /// step.
    pub fn advance(&mut self, arms: &mut [TwinArm], time: f64, dt: f64) -> Result<(), TwinError> {
        let inputs = arms
            .iter()
            .map(|arm| {
                Ok(JawInput {
                    world_t_jaw: *arm.true_world_t_tc() * arm.state()?.tc_t_tip(),
                    closed: arm.sim().jaw().is_some_and(SimulatedJaw::closed),
                })
            })
            .collect::<Result<Vec<_>, TwinError>>()?;
        let events = self.world.step(dt, &inputs)?;
        self.events
            .extend(events.into_iter().map(|event| TimedEvent { time, event }));
        self.loads.resize(arms.len(), Wrench::default());
        let follow = 1.0 - (-dt / self.load_lag.max(1e-9)).exp();
        for (k, arm) in arms.iter_mut().enumerate() {
            let held = self.world.grasp_wrench(k).unwrap_or_default();
            let load = &mut self.loads[k];
            load.force += (held.force - load.force) * follow;
            load.moment += (held.moment - load.moment) * follow;
            // In the true trocar frame, about the tip (the jaw is the tip).
            let tc_r_world = arm.true_world_t_tc().rotation.inverse();
            arm.set_grasp_load(Wrench {
                force: tc_r_world * load.force,
                moment: tc_r_world * load.moment,
            });
            arm.set_jaw_stop(self.world.held_at(k).map(|_| SimulatedJaw::HOLDING));
        }
        Ok(())
    }
}
