//! The suture's task physics in the twin: the rapier world of needle, grape and grasps, fed
//! each frame with where the simulated tips are, their jaws' openings and whether they are
//! shut, and giving each arm the load its jaw feels (grasp and blade contacts: its rod's tip
//! load, found together with the rods' shapes within the step, see [`crate::coupling`]) and
//! the wire between its jaws (the jaw's stop, which its encoder shows).

use crate::coupling::{Anderson, CouplingSettings};
use crate::{TwinArm, TwinError};
use ctwin_geometry::Pose;
use ctwin_render::scene::{Needle, Sphere};
use ctwin_sim::manipulator::SimulatedJaw;
use ctwin_sim::rod::Wrench;
use ctwin_sim::task::{JawInput, TaskEvent, TaskWorld};
use nalgebra::{DMatrix, DVector, Point3, Vector3};

/// Moments enter the coupling's residual divided by this (m): a moment and the force that
/// makes it 10 mm off the jaw weigh the same.
const MOMENT_ARM: f64 = 0.01;

/// One task event with the time it happened (s).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TimedEvent {
    /// Time (s).
    pub time: f64,
    /// What happened.
    #[serde(flatten)]
    pub event: TaskEvent,
}

/// How the coupling went, over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CouplingStats {
    /// Steps coupled.
    pub steps: u64,
    /// Trial steps of the task world, over all steps (one per iteration).
    pub iterations: u64,
    /// The most iterations one step took.
    pub max_iterations: usize,
    /// The largest residual a step converged with: force (N) and moment / 10 mm (N).
    pub max_residual: f64,
    /// Steps taken within the looser tolerance, where Newton stalled on a contact's kink.
    pub stalled_steps: u64,
    /// Steps in which the world let go at some loads and not at others, taken at the closest.
    pub discontinuous_steps: u64,
    /// The largest mismatch of those (N, moments / 10 mm).
    pub max_discontinuity: f64,
    /// Steps that did not converge, taken at the closest trial within the give-up tolerance.
    pub unconverged_steps: u64,
    /// The largest mismatch of those (N, moments / 10 mm).
    pub max_unconverged: f64,
}

/// The task world and what it feeds back to the arms.
pub struct TwinTask {
    world: TaskWorld,
    /// Each arm's tip load from its jaw ({world}, about the tip), as its rod is solved.
    loads: Vec<Wrench>,
    settings: CouplingSettings,
    stats: CouplingStats,
    events: Vec<TimedEvent>,
}

impl TwinTask {
    /// `world` (one jaw per arm), coupled to the rods with the default settings.
    pub fn new(world: TaskWorld) -> Self {
        Self {
            world,
            loads: Vec::new(),
            settings: CouplingSettings::default(),
            stats: CouplingStats::default(),
            events: Vec::new(),
        }
    }

    /// The coupling's settings.
    pub fn with_coupling(mut self, settings: CouplingSettings) -> Self {
        self.settings = settings;
        self
    }

    /// How the coupling went so far.
    pub fn coupling_stats(&self) -> &CouplingStats {
        &self.stats
    }

    /// The load arm `k`'s rod is solved under now ({world}, about its tip).
    pub fn load(&self, k: usize) -> Wrench {
        self.loads.get(k).copied().unwrap_or_default()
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
    /// tips and jaws, the rods solved again under the loads the world puts on the jaws until
    /// the two agree (within [`CouplingSettings`]); then each arm keeps its load and its
    /// jaw's stop for the next step. A step that does not converge is an error.
    pub fn advance(&mut self, arms: &mut [TwinArm], time: f64, dt: f64) -> Result<(), TwinError> {
        let n = arms.len();
        self.loads.resize(n, Wrench::default());
        let settings = self.settings;
        // Grasps, releases and the stand: decided once, where the step starts.
        let mut staged = self.world.clone();
        let begun = staged.begin_step(dt, &jaw_inputs(arms)?)?;
        let mut coupled = Coupled {
            arms,
            staged: &staged,
            begun: &begun,
            dt,
            evaluations: 0,
        };
        // The rods are solved under the last step's loads already.
        let x = stack(&self.loads);
        let trial = coupled.trial()?;
        let (x, trial, counted) =
            converge(&mut self.stats, &settings, &mut coupled, x, trial, time)?;
        let evaluations = coupled.evaluations;
        self.take_step(arms, time, x, trial, evaluations, counted);
        Ok(())
    }

    /// The step taken at the loads `x` and their `trial`, after `evaluations` trials: the
    /// world and its events, the coupling's figures (`counted`: taken at its closest trial and
    /// counted already, not as a converged residual), and each arm's load, jaw stop and
    /// contact torque for the next step.
    fn take_step(
        &mut self,
        arms: &mut [TwinArm],
        time: f64,
        x: DVector<f64>,
        trial: Trial,
        evaluations: usize,
        counted: bool,
    ) {
        let (df, dm) = mismatch(&trial.felt, &x);
        // A step taken at its closest trial was counted above, not as a converged residual.
        let (df, dm) = if counted { (0.0, 0.0) } else { (df, dm) };
        self.world = trial.world;
        self.events.extend(
            trial
                .events
                .into_iter()
                .map(|event| TimedEvent { time, event }),
        );
        self.stats.steps += 1;
        self.stats.iterations += evaluations as u64;
        self.stats.max_iterations = self.stats.max_iterations.max(evaluations);
        self.stats.max_residual = self.stats.max_residual.max(df.max(dm / MOMENT_ARM));
        self.loads = unstack(&x);
        for (k, arm) in arms.iter_mut().enumerate() {
            arm.set_jaw_stop(self.world.held_opening(k));
            arm.set_jaw_contact_torque(self.world.jaw_hinge_torque(k));
        }
    }
}

/// How a step that ran out of iterations (or stalled) is settled.
enum Settled {
    /// Within the looser tolerance of a kink in the contact's loads: taken as it is.
    WithinStallTolerance,
    /// At its closest trial (loads, trial), counted.
    AtClosest(DVector<f64>, Box<Trial>),
    /// Not at all: the run ends with the coupling's error.
    Failed,
}

/// The loads on the rods at the step's fixed point, from `x` (the last step's) and its
/// `trial`: Anderson mixing for the first iterations, then Newton's; the trial taken, and
/// whether it was taken at the closest trial after running out of iterations (counted apart
/// from the residuals). Out of iterations and not close enough is an error.
fn converge(
    stats: &mut CouplingStats,
    settings: &CouplingSettings,
    coupled: &mut Coupled<'_>,
    mut x: DVector<f64>,
    mut trial: Trial,
    time: f64,
) -> Result<(DVector<f64>, Trial, bool), TwinError> {
    let mut acc = Anderson::new(settings.mixing, settings.memory);
    let residual = |t: &Trial, x: &DVector<f64>| (&t.felt - x).amax();
    // Whether the trials disagree on what happened in the step (the tissue let go of the
    // needle in some and not in others), and the closest one so far.
    let first_events = (trial.events.clone(), trial.world.discrete_state());
    let mut events_differ = false;
    // Whether the step was taken at a closest trial (counted apart from the residuals).
    let mut counted = false;
    let mut closest: Option<(f64, DVector<f64>, Trial)> = None;
    // Newton iterations in a row that did not take a tenth off the residual.
    let mut stalls = 0;
    loop {
        let (df, dm) = mismatch(&trial.felt, &x);
        if df <= settings.force_tolerance && dm <= settings.moment_tolerance {
            break;
        }
        events_differ |=
            trial.events != first_events.0 || trial.world.discrete_state() != first_events.1;
        let r_now = residual(&trial, &x);
        if closest.as_ref().is_none_or(|c| r_now < c.0) {
            closest = Some((r_now, x.clone(), trial.clone()));
        }
        if coupled.evaluations >= settings.max_iterations || stalls >= 2 {
            match out_of_iterations(stats, settings, (df, dm), events_differ, closest.take()) {
                Settled::WithinStallTolerance => break,
                Settled::AtClosest(cx, ct) => {
                    x = cx;
                    trial = *ct;
                    counted = true;
                    break;
                }
                Settled::Failed => {
                    return Err(TwinError::Coupling {
                        time,
                        iterations: coupled.evaluations,
                        force: df,
                        moment: dm,
                    });
                }
            }
        }
        if coupled.evaluations < settings.anderson_iterations {
            x = acc.next(&x, &trial.felt);
            trial = coupled.at(&x)?;
            continue;
        }
        let (nx, nt, stalled) = newton_step(coupled, settings, &x, &trial, time, (df, dm))?;
        x = nx;
        trial = nt;
        if stalled {
            stalls += 1;
        } else {
            stalls = 0;
        }
    }
    Ok((x, trial, counted))
}

/// Settle a step out of iterations with the mismatch `(df, dm)` left, counting how in
/// `stats`; `closest` is the trial nearest to agreeing, with its residual and loads.
fn out_of_iterations(
    stats: &mut CouplingStats,
    settings: &CouplingSettings,
    (df, dm): (f64, f64),
    events_differ: bool,
    closest: Option<(f64, DVector<f64>, Trial)>,
) -> Settled {
    // Where the contact's active set changes (a sample of the wire entering a blade) the
    // loads have a kink, and Newton may stall a little above the tolerance: such a step is
    // taken within the looser one, and counted.
    if df <= settings.stall_force_tolerance && dm <= settings.stall_moment_tolerance {
        stats.stalled_steps += 1;
        return Settled::WithinStallTolerance;
    }
    let Some((_, cx, ct)) = closest else {
        return Settled::Failed;
    };
    let (cf, cm) = mismatch(&ct.felt, &cx);
    // Where the world lets go within the step (the tissue releases the needle's tail, a grasp
    // slips) at some loads and not at others, the loads jump and no load agrees with its own
    // answer: a quasi-static arm would spring through that instant. The step closest to
    // agreeing is taken, and counted with its mismatch.
    if events_differ {
        stats.discontinuous_steps += 1;
        stats.max_discontinuity = stats.max_discontinuity.max(cf.max(cm / MOMENT_ARM));
        return Settled::AtClosest(cx, Box::new(ct));
    }
    // Otherwise the closest trial, if it is within the give-up tolerance, counted: a contact
    // whose loads have no fixed point the iterations can find (a blade pressing the wire in
    // its rigid stand as the jaw turns on it) should not end a run, nor pass unseen.
    if cf <= settings.give_up_force_tolerance && cm <= settings.give_up_moment_tolerance {
        stats.unconverged_steps += 1;
        stats.max_unconverged = stats.max_unconverged.max(cf.max(cm / MOMENT_ARM));
        return Settled::AtClosest(cx, Box::new(ct));
    }
    Settled::Failed
}

/// One Newton step on r(x) = W(x) − x from the loads `x` and their `trial`: the new loads,
/// their trial, and whether the step took less than a tenth off the residual. `(df, dm)` is
/// the mismatch the error reports when the Jacobian is singular.
fn newton_step(
    coupled: &mut Coupled<'_>,
    settings: &CouplingSettings,
    x: &DVector<f64>,
    trial: &Trial,
    time: f64,
    (df, dm): (f64, f64),
) -> Result<(DVector<f64>, Trial, bool), TwinError> {
    let residual = |t: &Trial, x: &DVector<f64>| (&t.felt - x).amax();
    // The Jacobian of W by differences: where the world is much stiffer than the arms (a jaw
    // shutting on a wire another jaw holds: 4000 N/m between two arms of ~50 N/m), mixing
    // iterates converges too slowly; the contact is linear between changes of its active
    // set, and Newton crosses such a region in a step or two.
    let r = &trial.felt - x;
    let mut jacobian = DMatrix::<f64>::zeros(x.len(), x.len());
    for j in 0..x.len() {
        let mut xj = x.clone();
        xj[j] += settings.difference_step;
        let tj = coupled.at(&xj)?;
        jacobian.set_column(j, &((&tj.felt - &trial.felt) / settings.difference_step));
    }
    jacobian -= DMatrix::<f64>::identity(x.len(), x.len());
    let Some(dx) = jacobian.lu().solve(&(-&r)) else {
        return Err(TwinError::Coupling {
            time,
            iterations: coupled.evaluations,
            force: df,
            moment: dm,
        });
    };
    // Backtracking: the full step, or half of it, … while it leaves a larger residual.
    let before = residual(trial, x);
    let mut t = 1.0;
    let (mut best_x, mut best) = (x.clone(), None);
    for _ in 0..6 {
        let xt = x + &dx * t;
        let tt = coupled.at(&xt)?;
        let after = residual(&tt, &xt);
        let better = after < before;
        best = Some(tt);
        best_x = xt;
        if better {
            break;
        }
        t *= 0.5;
    }
    let trial = best.expect("at least one try");
    let stalled = residual(&trial, &best_x) > 0.9 * before;
    Ok((best_x, trial, stalled))
}

/// The task world stepped once for the arms as they are solved.
#[derive(Clone)]
struct Trial {
    world: TaskWorld,
    events: Vec<TaskEvent>,
    /// What the jaws felt, stacked.
    felt: DVector<f64>,
}

/// One step's iterations: the arms, the world staged for the step, and trials on copies of it.
struct Coupled<'a> {
    arms: &'a mut [TwinArm],
    staged: &'a TaskWorld,
    begun: &'a [TaskEvent],
    dt: f64,
    evaluations: usize,
}

impl Coupled<'_> {
    /// The world's step for the arms as they are solved now.
    fn trial(&mut self) -> Result<Trial, TwinError> {
        let inputs = jaw_inputs(self.arms)?;
        let mut world = self.staged.clone();
        let mut events = self.begun.to_vec();
        events.extend(world.physics_step(self.dt, &inputs)?);
        let felt: Vec<Wrench> = (0..self.arms.len()).map(|k| world.jaw_load(k)).collect();
        self.evaluations += 1;
        Ok(Trial {
            world,
            events,
            felt: stack(&felt),
        })
    }

    /// The rods solved again under loads `x` (stacked, `{world}`), and the world's step.
    fn at(&mut self, x: &DVector<f64>) -> Result<Trial, TwinError> {
        for (arm, load) in self.arms.iter_mut().zip(unstack(x)) {
            // In the true trocar frame, about the tip (the jaw is the tip).
            let tc_r_world = arm.true_world_t_tc().rotation.inverse();
            arm.resolve_grasp_load(Wrench {
                force: tc_r_world * load.force,
                moment: tc_r_world * load.moment,
            })?;
        }
        self.trial()
    }
}

/// Each jaw where its arm's tip is, shut or not, and its opening.
fn jaw_inputs(arms: &[TwinArm]) -> Result<Vec<JawInput>, TwinError> {
    arms.iter()
        .map(|arm| {
            let jaw = arm.sim().jaw();
            Ok(JawInput {
                world_t_jaw: *arm.true_world_t_tc() * arm.state()?.tc_t_tip(),
                closed: jaw.is_some_and(|j| j.command <= SimulatedJaw::HOLDING),
                opening: jaw.map_or(0.0, |j| j.opening),
            })
        })
        .collect()
}

/// The largest force (N) and moment (N m) mismatch between what the jaws felt and the loads.
fn mismatch(felt: &DVector<f64>, x: &DVector<f64>) -> (f64, f64) {
    let d = felt - x;
    d.as_slice().chunks(6).fold((0.0, 0.0), |(f, m), c| {
        (
            f64::max(f, c[..3].iter().fold(0.0f64, |a, v| a.max(v.abs()))),
            f64::max(
                m,
                c[3..].iter().fold(0.0f64, |a, v| a.max(v.abs())) * MOMENT_ARM,
            ),
        )
    })
}

/// Wrenches as one vector, moments over [`MOMENT_ARM`].
fn stack(w: &[Wrench]) -> DVector<f64> {
    DVector::from_iterator(
        6 * w.len(),
        w.iter().flat_map(|w| {
            let m = w.moment / MOMENT_ARM;
            [w.force.x, w.force.y, w.force.z, m.x, m.y, m.z]
        }),
    )
}

fn unstack(v: &DVector<f64>) -> Vec<Wrench> {
    v.as_slice()
        .chunks(6)
        .map(|c| Wrench {
            force: Vector3::new(c[0], c[1], c[2]),
            moment: Vector3::new(c[3], c[4], c[5]) * MOMENT_ARM,
        })
        .collect()
}
