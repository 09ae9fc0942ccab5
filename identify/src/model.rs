//! The model identification fits: the simulator's own Cosserat arm, driven by each recorded
//! run's measured configurations, seen through a registration `ll_T_tc`. Its unknowns are the
//! plant parameters of [`PlantValues`] and the registration, as one vector of
//! [`PARAMETERS`] in internal coordinates (logarithms for stiffnesses, so they stay positive
//! and their uncertainty reads as a relative one).

use crate::data::ArmRun;
use crate::error::IdentifyError;
use ctwin_geometry::Pose;
use ctwin_geometry::pose::{exp_so3, log_so3};
use ctwin_scenarios::plant_file::PlantValues;
use ctwin_sim::manipulator::{ActuatorState, ArmLoad, ArmParameters, ArmSim, StemCompliance};
use ctwin_sim::rod::WarmStart;
use nalgebra::{DVector, Vector3};

/// How a parameter is held internally.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Coordinate {
    /// `ln` of a positive value.
    Log,
    /// The value itself.
    Linear,
    /// The value itself, clamped at 0 when applied (a backlash width).
    NonNegative,
}

/// One unknown.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Parameter {
    /// Name, as reports print it.
    pub name: &'static str,
    /// Its display unit.
    pub unit: &'static str,
    /// Display value per SI value (1e3 for mm, degrees per radian, 1 otherwise).
    pub display: f64,
    /// Internal coordinate.
    pub coordinate: Coordinate,
    /// Typical size of a change in internal coordinates: the fit's scaling and, as
    /// `RESOLUTION_OVER_SCALE`·scale, the standard deviation under which it counts as
    /// identified.
    pub scale: f64,
}

const DEG: f64 = 180.0 / std::f64::consts::PI;

/// The unknowns, in vector order: 12 plant parameters, then the registration (a rotation
/// vector applied on the left of the starting `ll_R_tc`, and a translation offset).
pub const PARAMETERS: [Parameter; 18] = [
    p("EI segment 1", "N m²", 1.0, Coordinate::Log, 0.05),
    p("EI segment 2", "N m²", 1.0, Coordinate::Log, 0.05),
    p("θ gain segment 1", "", 1.0, Coordinate::Linear, 0.005),
    p("θ gain segment 2", "", 1.0, Coordinate::Linear, 0.005),
    p("δ offset segment 1", "°", DEG, Coordinate::Linear, 0.005),
    p("δ offset segment 2", "°", DEG, Coordinate::Linear, 0.005),
    p("backlash φ", "°", DEG, Coordinate::NonNegative, 0.002),
    p("backlash feed", "mm", 1e3, Coordinate::NonNegative, 0.05e-3),
    p(
        "backlash bending 1",
        "°",
        DEG,
        Coordinate::NonNegative,
        0.003,
    ),
    p(
        "backlash bending 2",
        "°",
        DEG,
        Coordinate::NonNegative,
        0.003,
    ),
    p(
        "stem bending stiffness",
        "N m/rad",
        1.0,
        Coordinate::Log,
        0.05,
    ),
    p(
        "stem torsion stiffness",
        "N m/rad",
        1.0,
        Coordinate::Log,
        0.05,
    ),
    p("registration rot x", "°", DEG, Coordinate::Linear, 0.002),
    p("registration rot y", "°", DEG, Coordinate::Linear, 0.002),
    p("registration rot z", "°", DEG, Coordinate::Linear, 0.002),
    p("registration x", "mm", 1e3, Coordinate::Linear, 0.2e-3),
    p("registration y", "mm", 1e3, Coordinate::Linear, 0.2e-3),
    p("registration z", "mm", 1e3, Coordinate::Linear, 0.2e-3),
];

const fn p(
    name: &'static str,
    unit: &'static str,
    display: f64,
    coordinate: Coordinate,
    scale: f64,
) -> Parameter {
    Parameter {
        name,
        unit,
        display,
        coordinate,
        scale,
    }
}

/// Plant parameters at the front of the vector.
pub const PLANT_PARAMETERS: usize = 12;
/// Index of the registration's rotation.
pub const REGISTRATION_ROTATION: usize = 12;
/// Index of the registration's translation.
pub const REGISTRATION_TRANSLATION: usize = 15;

/// Vision noise the residuals are divided by: position (m) and angle (rad). Only their ratio
/// weighs the fit; the parameter uncertainty is scaled by the residual's own size.
pub const SIGMA: (f64, f64) = (0.5e-3, 1.0f64 / DEG);

/// The internal vector of a plant and a registration; `start` is the pose the registration's
/// offsets are taken from.
pub fn to_vector(plant: &PlantValues) -> DVector<f64> {
    let stem = plant.stem_compliance.unwrap_or(StemCompliance {
        bending: 1e4,
        torsion: 1e4,
        length: 5e-3,
        pivot_behind: 0.0,
    });
    let b = &plant.backlash;
    DVector::from_vec(vec![
        plant.bending_stiffness[0].ln(),
        plant.bending_stiffness[1].ln(),
        plant.theta_gain[0],
        plant.theta_gain[1],
        plant.delta_offset[0],
        plant.delta_offset[1],
        b.phi,
        b.feed,
        b.bending[0],
        b.bending[1],
        stem.bending.ln(),
        stem.torsion.ln(),
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ])
}

/// The plant of vector `x`, with `template`'s torsion-to-bending ratios and stem length.
pub fn plant_of(x: &DVector<f64>, template: &PlantValues) -> PlantValues {
    let ei = [x[0].exp(), x[1].exp()];
    let ratio = [0, 1].map(|t| template.torsional_stiffness[t] / template.bending_stiffness[t]);
    let (length, pivot_behind) = template
        .stem_compliance
        .map_or((5e-3, 0.0), |c| (c.length, c.pivot_behind));
    let mut v = *template;
    v.bending_stiffness = ei;
    v.torsional_stiffness = [ei[0] * ratio[0], ei[1] * ratio[1]];
    v.theta_gain = [x[2], x[3]];
    v.delta_offset = [x[4], x[5]];
    v.backlash.phi = x[6].max(0.0);
    v.backlash.feed = x[7].max(0.0);
    v.backlash.bending = [x[8].max(0.0), x[9].max(0.0)];
    v.stem_compliance = Some(StemCompliance {
        bending: x[10].exp(),
        torsion: x[11].exp(),
        length,
        pivot_behind,
    });
    v
}

/// The registration `ll_T_tc` of vector `x` about `start`.
pub fn registration_of(x: &DVector<f64>, start: &Pose) -> Pose {
    let w = Vector3::new(
        x[REGISTRATION_ROTATION],
        x[REGISTRATION_ROTATION + 1],
        x[REGISTRATION_ROTATION + 2],
    );
    let v = Vector3::new(
        x[REGISTRATION_TRANSLATION],
        x[REGISTRATION_TRANSLATION + 1],
        x[REGISTRATION_TRANSLATION + 2],
    );
    Pose::new(exp_so3(&w) * start.rotation, start.translation + v)
}

/// A parameter's SI value from its internal coordinate.
pub fn si_value(k: usize, internal: f64) -> f64 {
    match PARAMETERS[k].coordinate {
        Coordinate::Log => internal.exp(),
        Coordinate::Linear => internal,
        Coordinate::NonNegative => internal.max(0.0),
    }
}

/// The frames of one run the fit compares (with vision), and the rest of what it needs.
pub struct FitRun<'a> {
    /// The run.
    pub run: &'a ArmRun,
    /// Indices into its observations, ascending.
    pub frames: Vec<usize>,
}

/// Everything fixed during a fit.
pub struct Problem<'a> {
    /// The runs.
    pub runs: Vec<FitRun<'a>>,
    /// The plant everything not estimated comes from (masses, geometry, solver settings).
    pub base: ArmParameters,
    /// The plant values the vector's ratios and stem length come from.
    pub template: PlantValues,
    /// Where the registration offsets start.
    pub start_ll_t_tc: Pose,
}

/// Predicted `tc_T_tip` of every compared frame, run by run, with the solves' warm starts.
pub struct Prediction {
    /// Per run, per compared frame.
    pub tips: Vec<Vec<Pose>>,
    /// The same shape: the warm start each solve ended at.
    pub warm: Vec<Vec<WarmStart>>,
}

impl Problem<'_> {
    /// Compared frames in all.
    pub fn frames(&self) -> usize {
        self.runs.iter().map(|r| r.frames.len()).sum()
    }

    /// The simulator of vector `x` for `run`: its plant, gravity in the trocar frame that
    /// `x`'s registration and the run's known gravity in the lens give, no mounting error
    /// (the registration is what is estimated).
    fn sim_for(&self, x: &DVector<f64>, run: &ArmRun) -> Result<ArmSim, IdentifyError> {
        let mut params = plant_of(x, &self.template).apply(&self.base);
        params.geometry = run.geometry;
        let ll_t_tc = registration_of(x, &self.start_ll_t_tc);
        params.world_t_tc = Pose::identity();
        params.mismatch.registration = Pose::identity();
        params.gravity = ll_t_tc.rotation.inverse() * Vector3::from(run.load.gravity_ll);
        ArmSim::new(params).map_err(|e| IdentifyError::Model(e.to_string()))
    }

    /// Predict every compared frame at `x`, each solve warm-started from `warm` (a previous
    /// prediction's) when given.
    pub fn predict(
        &self,
        x: &DVector<f64>,
        warm: Option<&Prediction>,
    ) -> Result<Prediction, IdentifyError> {
        let mut tips = Vec::with_capacity(self.runs.len());
        let mut warms = Vec::with_capacity(self.runs.len());
        for (r, fit) in self.runs.iter().enumerate() {
            let sim = self.sim_for(x, fit.run)?;
            let load = ArmLoad::grams(fit.run.load.tip_mass_kg * 1e3);
            let mut actuators = ActuatorState::new(sim.params());
            let limits = sim.params().geometry.limits;
            let mut next = fit.frames.iter().peekable();
            let mut run_tips = Vec::with_capacity(fit.frames.len());
            let mut run_warm: Vec<WarmStart> = Vec::with_capacity(fit.frames.len());
            for (k, o) in fit.run.observations.iter().enumerate() {
                let actuation = actuators.update(&limits.clamp(&o.measured), sim.params());
                if next.peek() == Some(&&k) {
                    next.next();
                    let i = run_tips.len();
                    let from = warm
                        .and_then(|w| w.warm.get(r))
                        .and_then(|w| w.get(i))
                        .or(run_warm.last());
                    let (tip, w) = sim.tip_of(&actuation, &load, from).map_err(|e| {
                        IdentifyError::Model(format!("{}: cycle {k}: {e}", fit.run.source))
                    })?;
                    run_tips.push(tip);
                    run_warm.push(w);
                }
            }
            tips.push(run_tips);
            warms.push(run_warm);
        }
        Ok(Prediction { tips, warm: warms })
    }

    /// The weighted residuals of `prediction` at `x` (6 per compared frame: position over
    /// σ_p, then the rotation vector of `R_vision R_predicted⊤` over σ_R).
    pub fn residuals(&self, x: &DVector<f64>, prediction: &Prediction) -> DVector<f64> {
        let ll_t_tc = registration_of(x, &self.start_ll_t_tc);
        let mut r = DVector::zeros(6 * self.frames());
        let mut row = 0;
        for (fit, tips) in self.runs.iter().zip(&prediction.tips) {
            let tip_t_wm = fit.run.wm_t_tip.inverse();
            for (&k, tc_t_tip) in fit.frames.iter().zip(tips) {
                let seen = fit.run.observations[k]
                    .ll_t_wm
                    .expect("compared frames have vision");
                let predicted = ll_t_tc * *tc_t_tip * tip_t_wm;
                let dp = (seen.translation - predicted.translation) / SIGMA.0;
                let dr = log_so3(&(seen.rotation * predicted.rotation.inverse())) / SIGMA.1;
                r.fixed_rows_mut::<3>(row).copy_from(&dp);
                r.fixed_rows_mut::<3>(row + 3).copy_from(&dr);
                row += 6;
            }
        }
        r
    }
}
