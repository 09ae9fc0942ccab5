//! The task's rigid-body world in rapier3d: the needle (a compound of capsules along its arc),
//! the grape phantom (a fixed sphere on its base), one kinematic jaw per instrument following
//! that instrument's simulated tip, and the grasps (the needle carried by the first jaw that
//! holds it, a spring to a second; made when a jaw closes on it, broken when it opens or the
//! held force exceeds the slip limit).
//!
//! rapier3d computes in `f32`; ctwin's poses are `f64` in metres. A 6 mm needle held to a
//! tenth of a millimetre is far inside `f32`'s precision at the ~0.1 m scale of the scene, and
//! the solver's tolerances are scaled to millimetres (`IntegrationParameters::length_unit`).

mod contacts;
mod grasps;

use super::convert::{from_rapier, point, to_rapier, to_rapier_near, vector};
use super::jaw::JawContacts;
use super::spec::TaskSpec;
use super::tissue::{SpringKind, Tissue, TissueEvent};
use crate::SimError;
use crate::rod::Wrench;
use ctwin_geometry::Pose;
use nalgebra::{Point3, Rotation3, Vector3};
use rapier3d::math::Pose as RPose;
use rapier3d::prelude::*;
use serde::Serialize;

/// One jaw's input for a step: where the instrument's tip is and whether the jaw is closed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JawInput {
    /// `world_T_jaw`: the jaw's grasp point and orientation (the instrument's tip).
    pub world_t_jaw: Pose,
    /// Commanded shut (closing, or holding): while it is, the jaw grasps the needle as soon
    /// as both its blades touch the wire, and misses once it is shut past
    /// [`SimulatedJaw::HOLDING`](crate::manipulator::SimulatedJaw::HOLDING) on nothing.
    pub closed: bool,
    /// The jaw's opening (rad), which places its blades.
    pub opening: f64,
}

/// What happened to the grasps in a step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum TaskEvent {
    /// Jaw `jaw` closed on the needle at `at` (rad along the arc from the tail).
    Grasped {
        /// Which jaw.
        jaw: usize,
        /// Where along the arc (rad).
        at: f64,
    },
    /// Jaw `jaw` shut (past its holding opening) without both blades on the wire.
    Missed {
        /// Which jaw.
        jaw: usize,
        /// Distance from the jaw to the wire (m).
        distance: f64,
    },
    /// Jaw `jaw` opened and let go.
    Released {
        /// Which jaw.
        jaw: usize,
    },
    /// The held force exceeded the slip limit: jaw `jaw` lost the needle.
    Slipped {
        /// Which jaw.
        jaw: usize,
        /// The force it held (N).
        force: f64,
    },
    /// Nothing holds the needle any more, neither a jaw nor the tissue: it falls.
    Dropped,
    /// The tissue: a puncture, an exit, the needle pulled through.
    Tissue(TissueEvent),
}

#[derive(Clone)]
struct Jaw {
    body: RigidBodyHandle,
    /// Its two blades.
    blades: [ColliderHandle; 2],
    /// This closing has missed already (reset when the jaw is commanded open).
    missed: bool,
    /// In this closing a blade's inner face has pressed the wire (reset when the jaw is
    /// commanded open): the wire lies in the closing jaws, which carry it to the mid-plane
    /// even where the still wire of the penalty contacts has since passed into a blade.
    swept: bool,
    /// It let go of the needle and its blades have not cleared the wire yet: they do not
    /// press it (a jaw opens at 180°/s, its blades leave the wire faster than a needle that
    /// the other jaw pulls away springs back into them).
    letting_go: bool,
    grasp: Option<Grasp>,
    /// What the blades touched in the last physics step, in the jaw's frame.
    contacts: JawContacts,
}

#[derive(Clone, Copy)]
struct Grasp {
    /// The firm grasp (the needle follows the jaw); else a compliant one (a spring).
    firm: bool,
    /// `nd_T_jaw` at rest (where the jaw closed, or where a compliant grasp turned firm).
    nd_t_jaw: Pose,
    at: f64,
    /// The jaw's opening when its blades closed on the wire: where the wire stops it (rad).
    opening: f64,
    /// Order in which grasps were made: the earliest of those held is the firm one.
    made: u64,
    /// The wrench on the jaw in the last physics step ({world}, about the jaw).
    wrench: Wrench,
}

/// The task's rigid bodies and grasps.
pub struct TaskWorld {
    spec: TaskSpec,
    world: PhysicsWorld,
    needle: RigidBodyHandle,
    phantom: RigidBodyHandle,
    tissue: Tissue,
    /// This step's tissue springs, as joints.
    tissue_joints: Vec<ImpulseJointHandle>,
    jaws: Vec<Jaw>,
    /// The stand the needle waits in until a jaw takes it (a fixed joint to the base).
    stand: Option<ImpulseJointHandle>,
    /// Grasps made so far.
    grasps_made: u64,
    /// Time of one physics step (s) of the last [`step`](Self::step).
    substep_dt: f64,
    /// The deepest a blade has pressed into the grape past its bruise (m).
    bruise: f64,
    /// Whether anything held the needle at the start of this step (for the drop).
    held_in_step: bool,
}

impl Clone for TaskWorld {
    /// A copy of every body, collider, joint and contact cache, with pipelines of its own
    /// (they hold only scratch space): a trial step on the copy is the step the world would
    /// take, which the coupling of the task with the rods iterates on.
    fn clone(&self) -> Self {
        let w = &self.world;
        let world = PhysicsWorld {
            gravity: w.gravity,
            integration_parameters: w.integration_parameters,
            physics_pipeline: PhysicsPipeline::new(),
            collision_pipeline: CollisionPipeline::new(),
            islands: w.islands.clone(),
            broad_phase: w.broad_phase.clone(),
            narrow_phase: w.narrow_phase.clone(),
            bodies: w.bodies.clone(),
            colliders: w.colliders.clone(),
            impulse_joints: w.impulse_joints.clone(),
            multibody_joints: w.multibody_joints.clone(),
            soft_bodies: w.soft_bodies.clone(),
            ccd_solver: w.ccd_solver.clone(),
        };
        Self {
            spec: self.spec,
            world,
            needle: self.needle,
            phantom: self.phantom,
            tissue: self.tissue.clone(),
            tissue_joints: self.tissue_joints.clone(),
            jaws: self.jaws.clone(),
            stand: self.stand,
            grasps_made: self.grasps_made,
            substep_dt: self.substep_dt,
            bruise: self.bruise,
            held_in_step: self.held_in_step,
        }
    }
}

impl TaskWorld {
    /// A world with the needle at `world_t_nd` (at rest) and `jaws` open jaws at the origin.
    pub fn new(spec: TaskSpec, world_t_nd: &Pose, jaws: usize) -> Result<Self, SimError> {
        spec.validate()?;
        if !world_t_nd.is_finite() {
            return Err(SimError::Task("needle pose must be finite".into()));
        }
        let mut world = PhysicsWorld::new();
        world.gravity = vector(&spec.gravity);
        // Tolerances (allowed penetration, prediction distance, …) in millimetres; the speed
        // cap scales with them (400 length units per second, 0.4 m/s here, which a falling
        // needle passes in 40 ms), so it is set back to 10 m/s.
        world.integration_parameters.length_unit = 1e-3;
        world.integration_parameters.normalized_max_linear_velocity = 1e4;
        // So is the cap on the speed of position corrections (3 length units per second,
        // 3 mm/s here), which kept a grasp from pulling the needle back.
        world
            .integration_parameters
            .normalized_max_corrective_velocity = 1e4;
        let n = &spec.needle;
        let radius = (0.5 * n.wire_diameter) as f32;
        let needle_body = RigidBodyBuilder::dynamic()
            .pose(to_rapier(world_t_nd))
            .ccd_enabled(true)
            // A sleeping needle would not follow its jaw once it is made kinematic.
            .can_sleep(false)
            .build();
        let needle = world.bodies.insert(needle_body);
        // Each capsule carries its share of the wire's mass (by density the capsules' end caps,
        // overlapping at the joints, would add 17 %).
        let share = (n.mass() / n.segments as f64) as f32;
        for (a, b) in n.segment_ends() {
            let c = ColliderBuilder::capsule_from_endpoints(point(&a), point(&b), radius)
                .mass(share)
                .build();
            world
                .colliders
                .insert_with_parent(c, needle, &mut world.bodies);
        }
        let ph = &spec.phantom;
        let phantom = world.bodies.insert(
            RigidBodyBuilder::fixed()
                .translation(vector(&ph.centre))
                .build(),
        );
        // A sensor: the tissue model, not rapier's contacts, gives the grape's forces.
        world.colliders.insert_with_parent(
            ColliderBuilder::ball(ph.radius as f32).sensor(true).build(),
            phantom,
            &mut world.bodies,
        );
        let tissue = Tissue::new(spec.tissue, Point3::from(ph.centre), ph.radius)?;
        let j = &spec.jaw;
        let jaws = (0..jaws)
            .map(|_| {
                let body = world
                    .bodies
                    .insert(RigidBodyBuilder::kinematic_position_based().build());
                // The blades as rapier colliders: a free needle (falling, or in the tissue
                // with no jaw on it) meets them in rapier's own contact solver.
                let blades = j.blades(0.0).map(|jaw_t_blade| {
                    let c = ColliderBuilder::cuboid(
                        (0.5 * j.blade_width) as f32,
                        (0.5 * j.blade_thickness) as f32,
                        (0.5 * j.blade_length) as f32,
                    )
                    .position(to_rapier(&jaw_t_blade))
                    .build();
                    world
                        .colliders
                        .insert_with_parent(c, body, &mut world.bodies)
                });
                Jaw {
                    body,
                    blades,
                    missed: false,
                    swept: false,
                    letting_go: false,
                    grasp: None,
                    contacts: JawContacts::default(),
                }
            })
            .collect();
        Ok(Self {
            spec,
            world,
            needle,
            phantom,
            tissue,
            tissue_joints: Vec::new(),
            jaws,
            stand: None,
            grasps_made: 0,
            substep_dt: 0.0,
            bruise: 0.0,
            held_in_step: false,
        })
    }

    /// The needle waits in a stand on the grape's base (a clip holding it where it is) until a
    /// jaw grasps it; then the stand lets go.
    pub fn with_stand(mut self) -> Self {
        let world_t_phantom = from_rapier(self.world.bodies[self.phantom].position());
        let phantom_t_nd = world_t_phantom.inverse() * self.needle_pose();
        let joint = GenericJointBuilder::new(JointAxesMask::all())
            .local_frame1(to_rapier(&phantom_t_nd))
            .local_frame2(RPose::IDENTITY)
            .contacts_enabled(false)
            .build();
        self.stand = Some(
            self.world
                .impulse_joints
                .insert(self.phantom, self.needle, joint, true),
        );
        self
    }

    /// Whether the needle still waits in its stand.
    pub fn in_stand(&self) -> bool {
        self.stand.is_some()
    }

    /// The settings.
    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    /// `world_T_nd`.
    pub fn needle_pose(&self) -> Pose {
        from_rapier(self.world.bodies[self.needle].position())
    }

    /// Where along the arc jaw `jaw` holds the needle (rad from the tail), if it does.
    pub fn held_at(&self, jaw: usize) -> Option<f64> {
        self.jaws.get(jaw)?.grasp.map(|g| g.at)
    }

    /// The opening at which jaw `jaw`'s blades closed on the wire (rad), if it holds it: the
    /// wire stops the jaw there.
    pub fn held_opening(&self, jaw: usize) -> Option<f64> {
        self.jaws.get(jaw)?.grasp.map(|g| g.opening)
    }

    /// Whether jaw `jaw` holds the needle by the compliant grasp (the later of two).
    pub fn holds_compliantly(&self, jaw: usize) -> bool {
        self.jaws
            .get(jaw)
            .and_then(|j| j.grasp)
            .is_some_and(|g| !g.firm)
    }

    /// The grape's tissue and the needle's state in it.
    pub fn tissue(&self) -> &Tissue {
        &self.tissue
    }

    /// Whether any jaw holds the needle.
    pub fn held(&self) -> bool {
        self.jaws.iter().any(|j| j.grasp.is_some())
    }

    /// The wrench the needle puts on jaw `jaw` through its grasp (in `{world}`, about the jaw's
    /// grasp point), from the grasp joint's impulses of the last physics step; `None` when the
    /// jaw holds nothing.
    pub fn grasp_wrench(&self, jaw: usize) -> Option<Wrench> {
        Some(self.jaws.get(jaw)?.grasp?.wrench)
    }

    /// Everything the needle and the grape put on jaw `jaw` in the last physics step: its
    /// grasp's wrench and its blades' contacts ({world}, about the jaw's grasp point). This is
    /// the tip load of the jaw's arm.
    pub fn jaw_load(&self, jaw: usize) -> Wrench {
        let Some(j) = self.jaws.get(jaw) else {
            return Wrench::default();
        };
        let world_r_jaw = from_rapier(self.world.bodies[j.body].position()).rotation;
        let c = j.contacts.wrench_on_jaw();
        let held = j.grasp.map_or(Wrench::default(), |g| g.wrench);
        Wrench {
            force: held.force + world_r_jaw * c.force,
            moment: held.moment + world_r_jaw * c.moment,
        }
    }

    /// The torque jaw `jaw`'s blade contacts put on its hinge in the last physics step (N m,
    /// the mean of its two blades'; see [`JawContacts::hinge_torque`]).
    pub fn jaw_hinge_torque(&self, jaw: usize) -> f64 {
        self.jaws
            .get(jaw)
            .map_or(0.0, |j| j.contacts.hinge_torque(&self.spec.jaw))
    }

    /// What jaw `jaw`'s blades touched in the last physics step (its frame).
    pub fn jaw_contacts(&self, jaw: usize) -> Option<&JawContacts> {
        self.jaws.get(jaw).map(|j| &j.contacts)
    }

    /// The world's discrete state: the stand, each jaw's grasp (and whether it is firm), the
    /// tissue's [`phase`](Tissue::phase).
    pub fn discrete_state(&self) -> Vec<bool> {
        let mut v = vec![self.in_stand()];
        for j in &self.jaws {
            v.push(j.grasp.is_some());
            v.push(j.grasp.is_some_and(|g| g.firm));
            v.push(j.letting_go);
        }
        v.extend(self.tissue.phase());
        v
    }

    /// The grape's damage so far (m): the needle's tear through it and the deepest a blade
    /// pressed into it past its bruise.
    pub fn tissue_damage(&self) -> f64 {
        self.tissue.tear() + self.bruise
    }

    /// The deepest a blade pressed into the grape past its bruise (m).
    pub fn bruise(&self) -> f64 {
        self.bruise
    }

    /// Advance by `dt` (s) with the jaws where `jaws` says (one per jaw; kinematic, they move
    /// linearly to their new poses over the step). Returns the grasp events of the step.
    pub fn step(&mut self, dt: f64, jaws: &[JawInput]) -> Result<Vec<TaskEvent>, SimError> {
        let mut events = self.begin_step(dt, jaws)?;
        events.extend(self.physics_step(dt, jaws)?);
        Ok(events)
    }

    /// The first half of [`step`](Self::step): the jaws that open let go, those that shut
    /// grasp (or miss) where `jaws` puts them, and a held needle leaves its stand. The
    /// coupling with the rods decides these once a step, at the tips the step starts from,
    /// and iterates only on [`physics_step`](Self::physics_step): a grasp made at one
    /// iterate and not at the next would have no fixed point.
    pub fn begin_step(&mut self, dt: f64, jaws: &[JawInput]) -> Result<Vec<TaskEvent>, SimError> {
        self.check_inputs(dt, jaws)?;
        let mut events = Vec::new();
        let was_held = self.held() || self.tissue.holds_needle() || self.in_stand();
        // Openings first (a jaw that opens lets go before anything moves), then closings.
        for (k, input) in jaws.iter().enumerate() {
            if !input.closed && self.jaws[k].grasp.is_some() {
                self.release(k);
                events.push(TaskEvent::Released { jaw: k });
            }
        }
        for (k, input) in jaws.iter().enumerate() {
            if !input.closed {
                self.jaws[k].missed = false;
                self.jaws[k].swept = false;
            } else {
                self.jaws[k].letting_go = false;
                if self.jaws[k].grasp.is_none() {
                    let met = self.jaws[k].contacts.wire.iter().flatten();
                    self.jaws[k].swept |= met.into_iter().any(|c| c.inner_face);
                }
            }
            let jaw = &self.jaws[k];
            if input.closed && jaw.grasp.is_none() && !jaw.missed {
                let event = self.try_grasp(k, input);
                if matches!(event, Some(TaskEvent::Missed { .. })) {
                    self.jaws[k].missed = true;
                }
                events.extend(event);
            }
        }
        // Held at any moment of the step (a grasp made now and slipped at once counts), by a
        // jaw or by the tissue.
        self.held_in_step = was_held || self.held() || self.tissue.holds_needle();
        // A jaw that holds the needle takes it out of its stand.
        if self.held()
            && let Some(stand) = self.stand.take()
        {
            self.world.impulse_joints.remove(stand, true);
        }
        Ok(events)
    }

    fn check_inputs(&self, dt: f64, jaws: &[JawInput]) -> Result<(), SimError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SimError::Task(format!("step of {dt} s")));
        }
        if jaws.len() != self.jaws.len() {
            return Err(SimError::Task(format!(
                "{} jaw inputs for {} jaws",
                jaws.len(),
                self.jaws.len()
            )));
        }
        if !jaws
            .iter()
            .all(|j| j.world_t_jaw.is_finite() && j.opening.is_finite())
        {
            return Err(SimError::Task("jaw pose and opening must be finite".into()));
        }
        Ok(())
    }

    /// The second half of [`step`](Self::step): the physics over `dt` with the jaws moving
    /// to where `jaws` says (the grasps as [`begin_step`](Self::begin_step) left them).
    pub fn physics_step(&mut self, dt: f64, jaws: &[JawInput]) -> Result<Vec<TaskEvent>, SimError> {
        self.check_inputs(dt, jaws)?;
        let mut events = Vec::new();
        let was_held = self.held_in_step;
        let substeps = self.spec.substeps;
        let h = dt / substeps as f64;
        self.world.integration_parameters.dt = h as f32;
        self.substep_dt = h;
        let starts: Vec<Pose> = self
            .jaws
            .iter()
            .map(|j| from_rapier(self.world.bodies[j.body].position()))
            .collect();
        for s in 1..=substeps {
            let f = s as f64 / substeps as f64;
            let mut firm_next = None;
            for (k, input) in jaws.iter().enumerate() {
                let pose = starts[k].interpolate(&input.world_t_jaw, f);
                if !pose.is_finite() {
                    return Err(SimError::Task(format!("jaw {k}'s motion is not finite")));
                }
                if let Some(b) = self.world.bodies.get_mut(self.jaws[k].body) {
                    let next = to_rapier_near(&pose, b.position());
                    b.set_next_kinematic_position(next);
                }
                if let Some(g) = self.jaws[k].grasp
                    && g.firm
                {
                    firm_next = Some(pose * g.nd_t_jaw.inverse());
                }
            }
            let mut loads = self.apply_tissue(&mut events);
            loads.extend(self.apply_compliant_grasps());
            loads.extend(self.apply_blade_contacts(jaws, &starts, f));
            self.firm_grasp_wrench(&loads);
            if let Some(world_t_nd) = firm_next
                && let Some(b) = self.world.bodies.get_mut(self.needle)
            {
                let next = to_rapier_near(&world_t_nd, b.position());
                b.set_next_kinematic_position(next);
            }
            self.world.step();
            // Slips: a grasp holding more than its limit lets the needle go.
            for k in 0..self.jaws.len() {
                if let Some(w) = self.grasp_wrench(k)
                    && w.force.norm() > self.spec.grasp.slip_force
                {
                    let force = w.force.norm();
                    self.release(k);
                    events.push(TaskEvent::Slipped { jaw: k, force });
                }
            }
        }
        if !self.needle_pose().is_finite() {
            return Err(SimError::Task("the needle's motion diverged".into()));
        }
        if was_held && !self.held() && !self.tissue.holds_needle() && !self.in_stand() {
            events.push(TaskEvent::Dropped);
        }
        Ok(events)
    }

    /// The tissue's springs on the needle for the coming physics step. While a jaw holds the
    /// needle they are forces on it (the grasp carries them to the jaw, the arm feels them);
    /// a needle in the tissue that no jaw holds is pinned at its track points (fixed joints to
    /// the grape), as tissue holds a needle let go in it.
    fn apply_tissue(&mut self, events: &mut Vec<TaskEvent>) -> Vec<(Point3<f64>, Vector3<f64>)> {
        for j in self.tissue_joints.drain(..) {
            self.world.impulse_joints.remove(j, false);
        }
        let world_t_nd = self.needle_pose();
        let needle = self.spec.needle;
        let mut tissue_events = Vec::new();
        let springs = self
            .tissue
            .springs(&needle, &world_t_nd, &mut tissue_events);
        events.extend(tissue_events.into_iter().map(TaskEvent::Tissue));
        let held = self.held();
        let body = &self.world.bodies[self.needle];
        let (v, w, com) = (body.linvel(), body.angvel(), body.center_of_mass());
        let velocity_at = |p: &Point3<f64>| {
            let u = v + w.cross(point(p) - com);
            Vector3::new(u.x as f64, u.y as f64, u.z as f64)
        };
        let mut forces = Vec::new();
        let mut pins = Vec::new();
        for sp in &springs {
            let at = world_t_nd.transform_point(&sp.at_nd);
            if held {
                // The drag (and the skin's damping) opposes the motion along the axis.
                let along = velocity_at(&at).dot(&sp.axis);
                let damping = match sp.kind {
                    SpringKind::Skin => -sp.axis * (sp.damping * along).max(-sp.force.norm()),
                    SpringKind::Track => -sp.axis * (sp.damping * along),
                };
                forces.push((at, sp.force + damping));
            } else if sp.kind == SpringKind::Track {
                pins.push(sp.at_nd);
            }
        }
        let world_t_phantom = from_rapier(self.world.bodies[self.phantom].position());
        for at_nd in pins {
            let world_t_pin = world_t_nd * Pose::new(Rotation3::identity(), at_nd.coords);
            let joint = GenericJointBuilder::new(JointAxesMask::LIN_AXES)
                .local_frame1(to_rapier(&(world_t_phantom.inverse() * world_t_pin)))
                .local_frame2(to_rapier(&Pose::new(Rotation3::identity(), at_nd.coords)))
                .contacts_enabled(false)
                .build();
            let handle = self
                .world
                .impulse_joints
                .insert(self.phantom, self.needle, joint, true);
            self.tissue_joints.push(handle);
        }
        forces
    }
}
