//! The chain cut into the pieces one integration walks: each rod into RK4 steps of constant
//! coefficients (intrinsic rotation, weight per length), point loads and rigid links, with the
//! scales that make the end-wrench residual dimensionless.

use super::chain::{Chain, Element};
use super::material::ConstitutiveModel;
use super::ode::{self, Node};
use super::options::SolverOptions;
use crate::SimError;
use crate::pose_math::Mat3;
use ctwin_geometry::Pose;
use nalgebra::{Vector3, Vector6};

pub(super) enum Step {
    Rod {
        /// RK4 nodes: `2·steps + 1` of them.
        nodes: Vec<Node>,
        /// Intrinsic rotation `E` at each full step (`steps + 1`).
        frames: Vec<Mat3>,
        /// Weight per unit length, world frame (N/m).
        f: [f64; 3],
        h: f64,
        steps: usize,
    },
    PointLoad {
        force: Vector3<f64>,
        moment: Vector3<f64>,
    },
    Rigid {
        offset: Pose,
        weight: Vector3<f64>,
        centre_of_mass: Vector3<f64>,
    },
    EndOfElement,
}

/// The chain cut into constant-coefficient pieces, each with its step count.
pub(super) struct Plan {
    pub(super) steps: Vec<Step>,
    pub(super) base: Pose,
    pub(super) tip: Vector6<f64>,
    pub(super) force_scale: f64,
    pub(super) moment_scale: f64,
}

/// Most integration steps one solve may plan: a metre of rod at the default 1 mm step is
/// 1000; a curvature that asks for more than this (`|u*|` beyond ~10⁵ /m over a 0.2 m rod) is
/// refused instead of allocating without bound.
pub(super) const MAX_PLANNED_STEPS: usize = 1_000_000;

pub(super) fn plan(chain: &Chain, options: &SolverOptions) -> Result<Plan, SimError> {
    let mut steps = Vec::new();
    let mut planned: usize = 0;
    let mut max_ei: f64 = 0.0;
    for element in &chain.elements {
        match element {
            Element::Rod(rod) => {
                let k = &rod.stiffness;
                max_ei = max_ei.max(k.bending[0]).max(k.bending[1]);
                let inv_kbt = [1.0 / k.bending[0], 1.0 / k.bending[1], 1.0 / k.torsion];
                let inv_kse = match rod.model {
                    ConstitutiveModel::Kirchhoff => None,
                    ConstitutiveModel::Cosserat => {
                        Some([1.0 / k.shear, 1.0 / k.shear, 1.0 / k.axial])
                    }
                };
                let f = chain.gravity * rod.mass_per_length;
                // Breakpoints: curvature piece ends and point loads.
                let mut cuts: Vec<f64> = rod
                    .curvature
                    .iter()
                    .map(|c| c.until.min(rod.length))
                    .collect();
                cuts.extend(rod.point_loads.iter().map(|l| l.s));
                cuts.push(rod.length);
                cuts.sort_by(f64::total_cmp);
                cuts.dedup_by(|a, b| (*a - *b).abs() <= 1e-15 * rod.length);
                let mut start = 0.0;
                for &end in &cuts {
                    let len = end - start;
                    if len > 1e-15 * rod.length {
                        let mid = 0.5 * (start + end);
                        let u = rod
                            .curvature
                            .iter()
                            .find(|c| mid < c.until)
                            .map(|c| c.u)
                            .unwrap_or_else(Vector3::zeros);
                        let turn_limited = options.max_turn / u.norm().max(1e-300);
                        let h_max = options.max_step.min(turn_limited);
                        let wanted = (len / h_max).ceil();
                        if !(wanted.is_finite() && wanted <= (MAX_PLANNED_STEPS - planned) as f64) {
                            return Err(SimError::InvalidInput(format!(
                                "a rod piece of {len} m with curvature u* = [{:e}, {:e}, {:e}] /m needs {wanted:e} integration steps; at most {MAX_PLANNED_STEPS} are planned (is the curvature in 1/m?)",
                                u.x, u.y, u.z
                            )));
                        }
                        let count = (wanted as usize).max(1);
                        planned += count;
                        let h = len / count as f64;
                        let (nodes, frames) =
                            ode::piece_nodes([u.x, u.y, u.z], inv_kbt, inv_kse, h, count);
                        steps.push(Step::Rod {
                            nodes,
                            frames,
                            f: [f.x, f.y, f.z],
                            h,
                            steps: count,
                        });
                    }
                    for load in rod
                        .point_loads
                        .iter()
                        .filter(|l| (l.s - end).abs() <= 1e-15 * rod.length)
                    {
                        steps.push(Step::PointLoad {
                            force: load.wrench.force,
                            moment: load.wrench.moment,
                        });
                    }
                    start = end;
                }
            }
            Element::Rigid(body) => steps.push(Step::Rigid {
                offset: body.offset,
                weight: chain.gravity * body.mass,
                centre_of_mass: body.centre_of_mass,
            }),
        }
        steps.push(Step::EndOfElement);
    }
    let reach = chain.reach().max(1e-6);
    let force_scale = chain
        .total_force()
        .norm()
        .max(chain.tip_load.moment.norm() / reach)
        .max(max_ei / (reach * reach));
    let t = &chain.tip_load;
    Ok(Plan {
        steps,
        base: chain.base,
        tip: Vector6::new(
            t.force.x, t.force.y, t.force.z, t.moment.x, t.moment.y, t.moment.z,
        ),
        force_scale,
        moment_scale: force_scale * reach,
    })
}
