//! The fixed point of the rods and the task world within one step.
//!
//! Each arm's rod is quasi-static: its tip pose is a function of its tip load. The task world
//! (grasps, blade contacts, the tissue through a held needle) gives each jaw a load that is a
//! function of where the tips are. A step is consistent when the loads the rods were solved
//! under are the loads the world puts on the jaws at those tips: `L = W(x(L))`. Taking the
//! world's answer as the next load (Jacobi, the old explicit coupling) diverges wherever the
//! world is stiffer than the arm — a needle held in the tissue's 400 N/m track, or a blade on
//! the wire's 2000 N/m, against an arm of some 50 N/m — which is why that coupling rang.
//!
//! The iteration starts with Anderson acceleration (Walker & Ni, SIAM J. Numer. Anal. 49,
//! 2011; in partitioned fluid–structure coupling the same scheme is "IQN-ILS", Degroote et
//! al., 2009): each new load mixes the last few iterates so that their residuals cancel in the
//! least-squares sense — a grasp on a needle in the air or in the tissue converges in a few
//! trials. Where it does not (a jaw shutting on a wire another jaw holds couples two soft arms
//! through 4000 N/m of blade contact), Newton's method takes over, with the Jacobian of the
//! world's loads by differences and a backtracking step.

use nalgebra::{DMatrix, DVector};

/// How the coupling iterates, and when it has converged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CouplingSettings {
    /// Largest force mismatch of a converged step, on any jaw and axis (N): rapier's `f32`
    /// puts ~10⁻⁸ m on a pose, 2·10⁻⁵ N on the stiffest (2000 N/m) contact.
    pub force_tolerance: f64,
    /// Largest moment mismatch (N m).
    pub moment_tolerance: f64,
    /// Where the iterations stall on a kink of the contact (a sample of the wire entering a
    /// blade), a step within this force mismatch (N) is taken and counted …
    pub stall_force_tolerance: f64,
    /// … and this moment mismatch (N m).
    pub stall_moment_tolerance: f64,
    /// A step that does not converge at all is taken at its closest trial, and counted, within
    /// this force mismatch (N) …
    pub give_up_force_tolerance: f64,
    /// … and this moment mismatch (N m); beyond them it is an error.
    pub give_up_moment_tolerance: f64,
    /// Trial steps of the task world (each with the rods solved again) before the step is
    /// an error.
    pub max_iterations: usize,
    /// Trial steps mixed by Anderson acceleration before Newton takes over.
    pub anderson_iterations: usize,
    /// Load step of Newton's differences (N; moments over 10 mm).
    pub difference_step: f64,
    /// Fraction of the residual taken in each update (Anderson's β).
    pub mixing: f64,
    /// Past iterates mixed into each update.
    pub memory: usize,
}

impl Default for CouplingSettings {
    /// 0.1 mN and 10⁻⁶ N m (the needle weighs 0.18 mN; the hand-over holds tenths of a
    /// newton), 1 mN and 10⁻⁵ N m where Newton stalls, 0.1 N and 10⁻³ N m before giving up, at most 300 trials, 8 of them mixed (β = 0.5, 8 past iterates) before Newton
    /// (differences of 1 mN: some 20 µm of an arm's tip, well above rapier's `f32` noise).
    fn default() -> Self {
        Self {
            force_tolerance: 1e-4,
            moment_tolerance: 1e-6,
            stall_force_tolerance: 1e-3,
            stall_moment_tolerance: 1e-5,
            give_up_force_tolerance: 0.1,
            give_up_moment_tolerance: 1e-3,
            max_iterations: 300,
            anderson_iterations: 8,
            difference_step: 1e-3,
            mixing: 0.5,
            memory: 8,
        }
    }
}

/// Anderson acceleration of a fixed point `x = g(x)`: `mixing` (β) of each residual taken,
/// the last `memory` iterates mixed.
pub struct Anderson {
    mixing: f64,
    memory: usize,
    last: Option<(DVector<f64>, DVector<f64>)>,
    dx: Vec<DVector<f64>>,
    df: Vec<DVector<f64>>,
}

impl Anderson {
    /// No iterate yet.
    pub fn new(mixing: f64, memory: usize) -> Self {
        Self {
            mixing,
            memory: memory.max(1),
            last: None,
            dx: Vec::new(),
            df: Vec::new(),
        }
    }

    /// The next iterate from `x` and its image `g = g(x)`.
    pub fn next(&mut self, x: &DVector<f64>, g: &DVector<f64>) -> DVector<f64> {
        let f = g - x;
        if let Some((x0, f0)) = self.last.take() {
            self.dx.push(x - x0);
            self.df.push(&f - f0);
            if self.dx.len() > self.memory {
                self.dx.remove(0);
                self.df.remove(0);
            }
        }
        self.last = Some((x.clone(), f.clone()));
        let beta = self.mixing;
        if self.df.is_empty() {
            return x + &f * beta;
        }
        let df = DMatrix::from_columns(&self.df);
        let dx = DMatrix::from_columns(&self.dx);
        let scale = df.amax().max(f64::MIN_POSITIVE);
        let gamma = df
            .clone()
            .svd(true, true)
            .solve(&f, 1e-10 * scale)
            .unwrap_or_else(|_| DVector::zeros(self.df.len()));
        x + &f * beta - (dx + df * beta) * gamma
    }
}
