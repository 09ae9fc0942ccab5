//! The circular suture needle: a rigid arc of wire, its mass and the capsules the physics
//! makes it of. Its frame `{nd}` and arc geometry are the controller's
//! ([`NeedleGeometry`]).

use crate::SimError;
use ctwin_controller::task::NeedleGeometry;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Shape and material of the needle. Defaults: a ½-circle of 6 mm radius in 0.4 mm wire
/// (a common 3/8–1/2 circle suture needle is 13–26 mm long and 0.3–0.5 mm thick; this one is
/// 18.8 mm along the arc), stainless steel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NeedleSpec {
    /// Arc radius (m).
    pub radius: f64,
    /// Wire diameter (m).
    pub wire_diameter: f64,
    /// Angle the arc spans (rad): π is a half circle.
    pub arc: f64,
    /// Capsules the arc is made of in the physics.
    pub segments: usize,
    /// Density (kg/m³; stainless steel ≈ 7900).
    pub density: f64,
}

impl Default for NeedleSpec {
    fn default() -> Self {
        Self {
            radius: 6e-3,
            wire_diameter: 0.4e-3,
            arc: std::f64::consts::PI,
            segments: 12,
            density: 7900.0,
        }
    }
}

impl NeedleSpec {
    /// Checks the numbers: positive, finite, a wire thinner than the arc, at most a full turn,
    /// 2–64 segments.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |what: &str, why: &str| Err(SimError::Task(format!("needle {what}: {why}")));
        for (what, v) in [
            ("radius", self.radius),
            ("wire_diameter", self.wire_diameter),
            ("arc", self.arc),
            ("density", self.density),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(what, "must be finite and positive");
            }
        }
        if self.wire_diameter >= self.radius {
            return bad("wire_diameter", "must be smaller than the radius");
        }
        if self.arc > std::f64::consts::TAU {
            return bad("arc", "at most a full turn");
        }
        if !(2..=64).contains(&self.segments) {
            return bad("segments", "2 to 64");
        }
        Ok(())
    }

    /// The arc alone, as the controller's task plans with it.
    pub fn geometry(&self) -> NeedleGeometry {
        NeedleGeometry {
            radius: self.radius,
            arc: self.arc,
        }
    }

    /// The point at angle `a` along the arc, in `{nd}`.
    pub fn point(&self, a: f64) -> Point3<f64> {
        self.geometry().point(a)
    }

    /// The direction of travel (tail to tip) at angle `a`, in `{nd}`.
    pub fn tangent(&self, a: f64) -> Vector3<f64> {
        self.geometry().tangent(a)
    }

    /// The tip, in `{nd}`.
    pub fn tip(&self) -> Point3<f64> {
        self.geometry().tip()
    }

    /// The ends of each capsule, in `{nd}`.
    pub fn segment_ends(&self) -> Vec<(Point3<f64>, Point3<f64>)> {
        let n = self.segments;
        (0..n)
            .map(|k| {
                let a0 = self.arc * k as f64 / n as f64;
                let a1 = self.arc * (k + 1) as f64 / n as f64;
                (self.point(a0), self.point(a1))
            })
            .collect()
    }

    /// Length along the arc (m).
    pub fn length(&self) -> f64 {
        self.radius * self.arc
    }

    /// Mass (kg): the wire's volume times the density.
    pub fn mass(&self) -> f64 {
        let r = 0.5 * self.wire_diameter;
        std::f64::consts::PI * r * r * self.length() * self.density
    }

    /// The centre of mass of the wire, in `{nd}`: `r (sin α, 1 − cos α, 0) / α` for an arc α.
    pub fn centroid(&self) -> Point3<f64> {
        let (a, r) = (self.arc, self.radius);
        Point3::new(r * a.sin() / a, r * (1.0 - a.cos()) / a, 0.0)
    }

    /// The angle along the arc (clamped to it) of the point nearest `p` (in `{nd}`), and its
    /// distance from `p` (m).
    pub fn nearest(&self, p: &Point3<f64>) -> (f64, f64) {
        self.geometry().nearest(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_needle_weighs_what_its_wire_does() {
        let n = NeedleSpec::default();
        n.validate().unwrap();
        // π (0.2 mm)² × 18.85 mm × 7900 kg/m³ = 18.7 mg.
        assert!((n.mass() - 18.7e-6).abs() < 0.1e-6, "{}", n.mass());
        assert!((n.tip() - Point3::new(-6e-3, 0.0, 0.0)).norm() < 1e-12);
        let ends = n.segment_ends();
        assert_eq!(ends.len(), 12);
        assert!((ends[11].1 - n.tip()).norm() < 1e-12);
    }

    #[test]
    fn the_nearest_point_is_on_the_arc_or_at_an_end() {
        let n = NeedleSpec::default();
        let (a, d) = n.nearest(&Point3::new(0.0, 7e-3, 0.5e-3));
        assert!((a - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((d - (1e-6f64 + 0.25e-6).sqrt()).abs() < 1e-9);
        // Below the arc's chord, nearer the tail than the tip.
        let (a, _) = n.nearest(&Point3::new(6e-3, -1e-3, 0.0));
        assert_eq!(a, 0.0);
        let (a, _) = n.nearest(&Point3::new(-6e-3, -1e-3, 0.0));
        assert_eq!(a, n.arc);
    }

    #[test]
    fn bad_needles_are_refused_by_name() {
        let mut n = NeedleSpec {
            radius: f64::NAN,
            ..NeedleSpec::default()
        };
        assert!(n.validate().unwrap_err().to_string().contains("radius"));
        n.radius = 6e-3;
        n.wire_diameter = 7e-3;
        assert!(
            n.validate()
                .unwrap_err()
                .to_string()
                .contains("wire_diameter")
        );
        n.wire_diameter = 0.4e-3;
        n.segments = 1;
        assert!(n.validate().unwrap_err().to_string().contains("segments"));
    }
}
