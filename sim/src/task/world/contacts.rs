//! The blades' contacts with the wire and the grape in each physics step.

use super::super::convert::to_rapier;
use super::super::jaw::{WireSamples, jaw_contacts};
use super::{JawInput, TaskWorld};
use ctwin_geometry::Pose;
use nalgebra::{Point3, Vector3};

impl TaskWorld {
    /// The wire's centre line at `world_t_nd`, sampled about every 0.05 mm, in `{world}`,
    /// with the samples' spacing (m).
    pub(super) fn wire_points(&self, world_t_nd: &Pose) -> (Vec<Point3<f64>>, f64) {
        let n = &self.spec.needle;
        let samples = ((n.arc * n.radius / 0.05e-3).ceil() as usize).max(2);
        let points = (0..=samples)
            .map(|i| world_t_nd.transform_point(&n.point(n.arc * i as f64 / samples as f64)))
            .collect();
        (points, n.arc * n.radius / samples as f64)
    }

    /// The blades' contacts for the coming physics step, each jaw where it is at fraction `f`
    /// of its motion from `starts`: kept on each jaw (its arm's load), their reactions on the
    /// needle returned when a jaw holds it (the firm grasp carries them). A needle no jaw
    /// holds meets the blades' colliders in rapier's solver instead (a penalty spring on its
    /// 19 mg would be a 10⁴ rad/s oscillator, beyond what an explicit 2 ms step can take), so
    /// its contacts are not forces here; the colliders are turned to the jaws' openings.
    pub(super) fn apply_blade_contacts(
        &mut self,
        jaws: &[JawInput],
        starts: &[Pose],
        f: f64,
    ) -> Vec<(Point3<f64>, Vector3<f64>)> {
        let world_t_nd = self.needle_pose();
        let (wire, spacing) = self.wire_points(&world_t_nd);
        let wire_radius = 0.5 * self.spec.needle.wire_diameter;
        let grape = Point3::from(self.spec.phantom.centre);
        let spec = self.spec.jaw;
        let mut on_needle = Vec::new();
        for (k, input) in jaws.iter().enumerate() {
            let world_t_jaw = starts[k].interpolate(&input.world_t_jaw, f);
            // The wire presses a jaw that does not hold it when it is held (by the other jaw,
            // or its stand): a free needle meets the blades in rapier's solver, and its 19 mg
            // put nothing an arm would feel on the arm.
            let holds = self.jaws[k].grasp.is_some() || (!self.held() && !self.in_stand());
            let contacts = jaw_contacts(
                &spec,
                &world_t_jaw,
                input.opening,
                (!holds).then_some(WireSamples {
                    points: &wire,
                    spacing,
                    radius: wire_radius,
                }),
                (&grape, self.spec.phantom.radius),
            );
            let mut contacts = contacts;
            if self.jaws[k].letting_go {
                if contacts.wire.iter().all(Vec::is_empty) {
                    self.jaws[k].letting_go = false;
                } else {
                    contacts.wire = Default::default();
                }
            }
            for c in &contacts.grape {
                if c.on_blade.norm() > spec.bruise_force {
                    let past = c.depth - spec.bruise_force / spec.tissue_stiffness;
                    self.bruise = self.bruise.max(past);
                }
            }
            for c in contacts.wire.iter().flatten() {
                on_needle.push((
                    world_t_jaw.transform_point(&c.at),
                    -(world_t_jaw.rotation * c.on_blade),
                ));
            }
            self.jaws[k].contacts = contacts;
        }
        // rapier's blades meet only a free needle: held, its contacts are the penalties above;
        // in its stand, the stand holds it against them.
        let free = !self.held() && !self.in_stand();
        for (k, input) in jaws.iter().enumerate() {
            let blades = spec.blades(input.opening);
            for (handle, jaw_t_blade) in self.jaws[k].blades.iter().zip(&blades) {
                if let Some(c) = self.world.colliders.get_mut(*handle) {
                    c.set_position_wrt_parent(to_rapier(jaw_t_blade));
                    c.set_enabled(free);
                }
            }
        }
        if self.held() { on_needle } else { Vec::new() }
    }
}
