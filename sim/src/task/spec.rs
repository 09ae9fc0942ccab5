//! What the task world is made of: the grasps, the phantom, the needle, the tissue and the
//! physics' step, with their defaults and checks.

use super::jaw::JawSpec;
use super::needle::NeedleSpec;
use super::tissue::TissueSpec;
use crate::SimError;
use serde::{Deserialize, Serialize};

/// The grasps. A jaw shut with both its blades on the wire grasps the needle (see
/// [`JawSpec`]). The first jaw to close on the needle holds it firmly: the needle follows that
/// jaw as a kinematic body at the relative pose of the closing instant (a needle driver's
/// ~2000 N/m on a 19 mg needle is a 1.6 kHz spring, far beyond what a 2 ms step resolves), and
/// the grasp's wrench is everything else that acts on the needle (its weight, the tissue, the
/// other grasp) about the jaw. While a second jaw holds it too, that grasp is a spring of
/// translational stiffness `stiffness` and rotational stiffness `torsional_stiffness` between
/// the jaw and its point on the needle, and it becomes the firm one, at the pose it has then,
/// when the other lets go. The needle is rigid; the compliance of the chain jaw–wire–jaw is
/// the wire's own bending (a 0.4 mm steel wire, EI ≈ 2.5·10⁻⁴ N m², is 200–750 N/m over the
/// 10–15 mm between two grips) and the jaws' inserts, folded into the spring: two grasps that
/// disagree by δ hold the needle between them with the force k δ — the internal force of a
/// hand-over. Defaults: 300 N/m and
/// 10⁻³ N m/rad (the wire turning in the jaws' serrations); a held force over 3 N slips.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspSpec {
    /// Held force beyond which the needle slips out of the jaw (N).
    pub slip_force: f64,
    /// Translational stiffness of a compliant grasp (N/m).
    pub stiffness: f64,
    /// Rotational stiffness of a compliant grasp (N m/rad).
    pub torsional_stiffness: f64,
}

impl Default for GraspSpec {
    fn default() -> Self {
        Self {
            slip_force: 3.0,
            stiffness: 300.0,
            torsional_stiffness: 1e-3,
        }
    }
}

/// The grape: a sphere fixed on its base.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhantomSpec {
    /// Centre in `{world}` (m).
    pub centre: [f64; 3],
    /// Radius (m): a table grape is 18–25 mm across.
    pub radius: f64,
}

impl Default for PhantomSpec {
    fn default() -> Self {
        Self {
            centre: [0.0, 0.0, 0.0],
            radius: 11e-3,
        }
    }
}

/// What the task world is made of.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// The needle.
    pub needle: NeedleSpec,
    /// The grasps.
    pub grasp: GraspSpec,
    /// The jaws' blades and their contacts.
    pub jaw: JawSpec,
    /// The grape.
    pub phantom: PhantomSpec,
    /// The grape's tissue.
    pub tissue: TissueSpec,
    /// Gravity in `{world}` (m/s²).
    pub gravity: [f64; 3],
    /// Physics steps per [`TaskWorld::step`](super::TaskWorld::step) (a control cycle).
    pub substeps: usize,
}

impl Default for TaskSpec {
    fn default() -> Self {
        Self {
            needle: NeedleSpec::default(),
            grasp: GraspSpec::default(),
            jaw: JawSpec::default(),
            phantom: PhantomSpec::default(),
            tissue: TissueSpec::default(),
            gravity: [0.0, 0.0, -9.81],
            substeps: 8,
        }
    }
}

impl TaskSpec {
    /// Checks every number.
    pub fn validate(&self) -> Result<(), SimError> {
        self.needle.validate()?;
        self.tissue.validate()?;
        self.jaw.validate()?;
        let g = &self.grasp;
        for (what, v) in [
            ("grasp slip_force", g.slip_force),
            ("grasp stiffness", g.stiffness),
            ("grasp torsional_stiffness", g.torsional_stiffness),
            ("phantom radius", self.phantom.radius),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::Task(format!(
                    "{what}: must be finite and positive"
                )));
            }
        }
        if !self
            .phantom
            .centre
            .iter()
            .chain(&self.gravity)
            .all(|v| v.is_finite())
        {
            return Err(SimError::Task(
                "phantom centre and gravity must be finite".into(),
            ));
        }
        if !(1..=1000).contains(&self.substeps) {
            return Err(SimError::Task("substeps: 1 to 1000".into()));
        }
        Ok(())
    }
}
