//! The circular needle's geometry, as the task plans with it (the simulator's needle adds its
//! wire and material).
//!
//! Frame `{nd}`: origin at the arc's centre, the arc in the x–y plane, from the tail at angle 0
//! round +z to the tip at angle `arc`. A point at angle `a` is `radius (cos a, sin a, 0)`; the
//! needle travels (tail to tip) along `(−sin a, cos a, 0)`, so turning `{nd}` by +θ about its z
//! drives the needle along its own arc.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Radius and arc of a circular needle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NeedleGeometry {
    /// Arc radius (m).
    pub radius: f64,
    /// Angle the arc spans (rad): π is a half circle.
    pub arc: f64,
}

impl Default for NeedleGeometry {
    /// A ½ circle of 6 mm radius.
    fn default() -> Self {
        Self {
            radius: 6e-3,
            arc: std::f64::consts::PI,
        }
    }
}

impl NeedleGeometry {
    /// The point at angle `a` along the arc, in `{nd}`.
    pub fn point(&self, a: f64) -> Point3<f64> {
        Point3::new(self.radius * a.cos(), self.radius * a.sin(), 0.0)
    }

    /// The direction of travel (tail to tip) at angle `a`, in `{nd}`.
    pub fn tangent(&self, a: f64) -> Vector3<f64> {
        Vector3::new(-a.sin(), a.cos(), 0.0)
    }

    /// The tip, in `{nd}`.
    pub fn tip(&self) -> Point3<f64> {
        self.point(self.arc)
    }

    /// The angle along the arc (clamped to it) of the point nearest `p` (in `{nd}`), and its
    /// distance from `p` (m).
    pub fn nearest(&self, p: &Point3<f64>) -> (f64, f64) {
        let tau = std::f64::consts::TAU;
        let a = p.y.atan2(p.x).rem_euclid(tau);
        // Beyond the tip, the nearer end.
        let a = if a <= self.arc {
            a
        } else if (a - self.arc) < (tau - a) {
            self.arc
        } else {
            0.0
        };
        (a, (self.point(a) - p).norm())
    }
}
