//! The grasps: made when a jaw shuts on the wire (both blades on it, or one that swept it to
//! the mid-plane), the first firm (the needle follows its jaw), a later one a spring; their
//! wrenches; let go when a jaw opens.

use super::super::convert::{from_rapier, to_rapier_near};
use super::super::jaw::{WireSamples, jaw_contacts};
use super::{Grasp, JawInput, TaskEvent, TaskWorld};
use crate::rod::Wrench;
use nalgebra::{Point3, Vector3};
use rapier3d::prelude::*;

impl TaskWorld {
    pub(super) fn release(&mut self, jaw: usize) {
        self.jaws[jaw].grasp.take();
        self.jaws[jaw].letting_go = true;
        self.reseat();
    }

    /// The earliest grasp held is firm, every later one a spring (see [`GraspSpec`]). The
    /// needle follows a firm jaw as a kinematic body (a 19 mg needle on a jaw's ~2000 N/m
    /// would need microsecond steps), is a dynamic body again when no jaw holds it (with the
    /// motion it had), and a spring that turns firm keeps the relative pose it has now (no
    /// snap back over the compliance it had taken up).
    pub(super) fn reseat(&mut self) {
        let firm = self
            .jaws
            .iter()
            .filter_map(|j| j.grasp.map(|g| g.made))
            .min();
        let world_t_nd = self.needle_pose();
        for k in 0..self.jaws.len() {
            let Some(mut g) = self.jaws[k].grasp else {
                continue;
            };
            let now_firm = Some(g.made) == firm;
            if now_firm && !g.firm {
                let world_t_jaw = from_rapier(self.world.bodies[self.jaws[k].body].position());
                g.nd_t_jaw = world_t_nd.inverse() * world_t_jaw;
            }
            g.firm = now_firm;
            self.jaws[k].grasp = Some(g);
        }
        let body = &mut self.world.bodies[self.needle];
        let wanted = if firm.is_some() {
            RigidBodyType::KinematicPositionBased
        } else {
            RigidBodyType::Dynamic
        };
        if body.body_type() != wanted {
            let (v, w) = (body.linvel(), body.angvel());
            body.set_body_type(wanted, true);
            body.set_linvel(v, true);
            body.set_angvel(w, true);
        }
    }

    /// The firm grasp's wrench on its jaw: everything else that acts on the needle (its weight,
    /// `loads` of the tissue and the compliant grasp), which the jaw holds it against.
    pub(super) fn firm_grasp_wrench(&mut self, loads: &[(Point3<f64>, Vector3<f64>)]) {
        let Some(k) = self
            .jaws
            .iter()
            .position(|j| j.grasp.is_some_and(|g| g.firm))
        else {
            return;
        };
        let world_t_jaw = from_rapier(self.world.bodies[self.jaws[k].body].position());
        let world_t_nd = self.needle_pose();
        let com = world_t_nd.transform_point(&self.spec.needle.centroid());
        let weight = Vector3::from(self.spec.gravity) * self.spec.needle.mass();
        let jaw = Point3::from(world_t_jaw.translation);
        let mut wrench = Wrench {
            force: weight,
            moment: (com - jaw).cross(&weight),
        };
        for (at, f) in loads {
            wrench.force += f;
            wrench.moment += (at - jaw).cross(f);
        }
        if let Some(g) = self.jaws[k].grasp.as_mut() {
            g.wrench = wrench;
        }
    }

    /// The compliant grasps' springs for the coming physics step: their forces on the needle
    /// at the jaw's rest point (returned; the firm grasp carries them), their reaction kept as
    /// each jaw's wrench.
    pub(super) fn apply_compliant_grasps(&mut self) -> Vec<(Point3<f64>, Vector3<f64>)> {
        let world_t_nd = self.needle_pose();
        let (k_t, k_r) = (
            self.spec.grasp.stiffness,
            self.spec.grasp.torsional_stiffness,
        );
        let mut loads = Vec::new();
        for k in 0..self.jaws.len() {
            let Some(mut g) = self.jaws[k].grasp else {
                continue;
            };
            if g.firm {
                continue;
            }
            let world_t_jaw = from_rapier(self.world.bodies[self.jaws[k].body].position());
            // Where the needle's grasped point is, against where the jaw holds it.
            let world_t_held = world_t_nd * g.nd_t_jaw;
            let stretch = world_t_jaw.translation - world_t_held.translation;
            let twist =
                ctwin_geometry::pose::angle_error(&world_t_jaw.rotation, &world_t_held.rotation);
            let (force, moment) = (stretch * k_t, twist * k_r);
            g.wrench = Wrench {
                force: -force,
                moment: -moment,
            };
            self.jaws[k].grasp = Some(g);
            let at = Point3::from(world_t_held.translation);
            loads.push((at, force));
            // The spring's moment as a couple of two opposite forces 1 mm either side.
            if moment.norm() > 0.0 {
                let axis = moment.normalize();
                let other = if axis.x.abs() < 0.9 {
                    Vector3::x()
                } else {
                    Vector3::y()
                };
                let across = axis.cross(&other).normalize() * 1e-3;
                let f = axis.cross(&across).normalize() * (moment.norm() / 2e-3);
                loads.push((at + across, f));
                loads.push((at - across, -f));
            }
        }
        loads
    }

    /// Close jaw `jaw` at `input`: a grasp where both blades touch the wire, or, once the jaw
    /// is shut to its holding opening, where one blade's inner face presses it (see
    /// [`JawContacts::captures_wire`](crate::task::jaw::JawContacts::captures_wire)); its
    /// opening is then the one the wire holds the blades at.
    pub(super) fn try_grasp(&mut self, jaw: usize, input: &JawInput) -> Option<TaskEvent> {
        let world_t_jaw = &input.world_t_jaw;
        let world_t_nd = self.needle_pose();
        let nd_t_jaw = world_t_nd.inverse() * *world_t_jaw;
        let (at, distance) = self
            .spec
            .needle
            .nearest(&Point3::from(nd_t_jaw.translation));
        let (wire, spacing) = self.wire_points(&world_t_nd);
        let contacts = jaw_contacts(
            &self.spec.jaw,
            world_t_jaw,
            input.opening,
            Some(WireSamples {
                points: &wire,
                spacing,
                radius: 0.5 * self.spec.needle.wire_diameter,
            }),
            (
                &Point3::from(self.spec.phantom.centre),
                self.spec.phantom.radius,
            ),
        );
        // What this step's blades meet counts for the sweep as well as the last physics
        // step's: a blade that meets a thick wire off-centre pushes the arm off it within
        // that step, and its last contacts may show no wire at all.
        self.jaws[jaw].swept |= contacts.wire.iter().flatten().any(|c| c.inner_face);
        let holding = input.opening <= crate::manipulator::SimulatedJaw::HOLDING;
        let clamped = contacts.clamps_wire();
        let swept = holding && self.jaws[jaw].swept;
        if !(clamped || swept) {
            return holding.then_some(TaskEvent::Missed { jaw, distance });
        }
        let mut jaw_p_wire = nd_t_jaw
            .inverse()
            .transform_point(&self.spec.needle.point(at));
        // A wire the blade met off the mid-plane ends up on it, carried by the blade: the
        // grasp rests with the wire there (a firm grasp moves the needle by that much; a
        // compliant one starts with that stretch, the force the sweep puts on both arms).
        let centred = (swept && !clamped).then(|| {
            let y = std::mem::take(&mut jaw_p_wire.y);
            nd_t_jaw * ctwin_geometry::Pose::from_translation(Vector3::new(0.0, y, 0.0))
        });
        let nd_t_jaw = centred.unwrap_or(nd_t_jaw);
        // The jaws stop on the wire: at the opening its diameter holds them at, though this
        // step's opening (the jaw moves a few degrees a frame) may already lie past it — a
        // 0.3 mm wire found clamped only at 0° must not read as a jaw shut on nothing.
        let radius = 0.5 * self.spec.needle.wire_diameter;
        let opening = input
            .opening
            .max(self.spec.jaw.wire_opening(radius, &jaw_p_wire));
        // The jaw is put where its input says, so that the grasp's rest pose is the relative
        // pose of this instant (no snap).
        if let Some(b) = self.world.bodies.get_mut(self.jaws[jaw].body) {
            let at = to_rapier_near(world_t_jaw, b.position());
            b.set_position(at, true);
        }
        self.grasps_made += 1;
        self.jaws[jaw].grasp = Some(Grasp {
            firm: false,
            nd_t_jaw,
            at,
            opening,
            made: self.grasps_made,
            wrench: Wrench::default(),
        });
        self.reseat();
        // A grasp that turns firm now rests where the jaw holds the needle now; a swept wire
        // rests on the mid-plane instead.
        if let (Some(rest), Some(g)) = (centred, self.jaws[jaw].grasp.as_mut()) {
            g.nd_t_jaw = rest;
        }
        Some(TaskEvent::Grasped { jaw, at })
    }
}
