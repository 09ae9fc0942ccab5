//! Identification from recorded runs: the camera-to-trocar registration `ll_T_tc` and the
//! plant's unknowns (bending stiffness, transmission gains and bending-plane offsets, backlash,
//! stem compliance), estimated together by nonlinear least squares over the simulator's own
//! Cosserat model.
//!
//! # Why one joint fit
//!
//! The paper measured the registration with an optical tracker. From a recording alone it is
//! a hand-eye problem, `ll_T_wm(k) = ll_T_tc · tc_T_tip(ψ_k) · tip_T_wm`, but the middle term
//! is exactly what the plant's unknowns distort: fitted with the constant-curvature model a
//! registration absorbs a few millimetres of gain and offset error (and under load the sag).
//! So the fit runs the recorded measured configurations through the Cosserat arm — the
//! actuators' backlash replayed over every cycle, the shape solved at the compared cycles —
//! and adjusts the plant and the registration at once until the predicted marker poses meet
//! the tracker's. Gravity's direction in the trocar frame follows from the estimated
//! registration and the gravity each recording knows in the lens.
//!
//! What it does not estimate: masses and geometry (weighed and measured on the bench), the
//! segments' torsion-to-bending ratio (kept from the starting plant: torsion barely shows in
//! tip poses), the stem compliance's length, and a feed or stem-rotation offset (the first is
//! the registration's z, the second its rotation about z).
//!
//! # What the uncertainties mean
//!
//! Standard deviations are `s² (JᵀJ)⁻¹` with `s²` the residual variance, inflated by
//! `(1 + ρ)/(1 − ρ)` for the residuals' lag-1 autocorrelation ρ along each run: a tracker's
//! errors change slowly with the pose, so neighbouring frames are not independent evidence.
//! They remain first-order (linearised) deviations and cannot see a model error. A parameter
//! counts as identified when its deviation is under its resolution (the [`model::PARAMETERS`]
//! scale); pairs whose correlation exceeds [`fit::CORRELATION_LIMIT`] are reported as not
//! separated by the data.

#![deny(missing_docs)]

pub mod data;
mod error;
pub mod fit;
pub mod model;
pub mod open_loop;

pub use error::IdentifyError;

use ctwin_geometry::Pose;
use ctwin_scenarios::plant_file::PlantValues;
use ctwin_sim::manipulator::ArmParameters;
use data::ArmRun;
use fit::{Fit, FitOptions};
use model::{FitRun, PARAMETERS, PLANT_PARAMETERS, Problem};
use serde_json::json;

/// Settings of an identification.
#[derive(Clone, Debug)]
pub struct IdentifyOptions {
    /// Most compared cycles over all runs (600): the cycles with vision are thinned evenly
    /// to this many (the backlash is still replayed over every cycle).
    pub max_frames: usize,
    /// The plant the fit starts from, and where masses, geometry and solver settings come
    /// from (the default plant).
    pub start: ArmParameters,
    /// The fit's settings.
    pub fit: FitOptions,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        Self {
            max_frames: 600,
            start: ArmParameters::default(),
            fit: FitOptions::default(),
        }
    }
}

/// One run's share of the fit.
#[derive(Clone, Debug, PartialEq)]
pub struct RunUse {
    /// File and arm.
    pub source: String,
    /// Cycles in the run.
    pub cycles: usize,
    /// Cycles with vision.
    pub seen: usize,
    /// Cycles compared.
    pub compared: usize,
    /// Its tip load (kg).
    pub tip_mass_kg: f64,
}

/// The result.
#[derive(Clone, Debug)]
pub struct Identification {
    /// The fit behind it.
    pub fit: Fit,
    /// The identified plant.
    pub plant: PlantValues,
    /// The identified registration `ll_T_tc`.
    pub ll_t_tc: Pose,
    /// The registration the recordings' controller believed, `ll_T_tc`.
    pub believed_ll_t_tc: Pose,
    /// The plant the fit started from.
    pub start: PlantValues,
    /// The runs used.
    pub runs: Vec<RunUse>,
}

/// Registrations of two recordings farther apart than this are different camera setups
/// (m, rad).
const SAME_SETUP: (f64, f64) = (1e-3, 0.02);

/// Identify from `runs` (all under one camera setup).
pub fn identify(
    runs: &[ArmRun],
    options: &IdentifyOptions,
) -> Result<Identification, IdentifyError> {
    let first = runs
        .first()
        .ok_or_else(|| IdentifyError::Unobservable("no runs".into()))?;
    for r in runs {
        data::check_run(r)?;
        let (dp, dr) =
            ctwin_scenarios::stats::pose_gap(&r.believed_tc_t_ll, &first.believed_tc_t_ll);
        if dp > SAME_SETUP.0 || dr > SAME_SETUP.1 {
            return Err(IdentifyError::Setup(format!(
                "{} and {} were recorded under different camera registrations ({:.1} mm, {:.2}° apart): identify each setup on its own",
                first.source,
                r.source,
                dp * 1e3,
                dr.to_degrees()
            )));
        }
    }
    let seen: usize = runs.iter().map(ArmRun::seen).sum();
    let stride = seen.div_ceil(options.max_frames.max(1)).max(1);
    let fit_runs: Vec<FitRun> = runs
        .iter()
        .map(|run| FitRun {
            run,
            frames: run
                .observations
                .iter()
                .enumerate()
                .filter(|(_, o)| o.ll_t_wm.is_some())
                .map(|(k, _)| k)
                .step_by(stride)
                .collect(),
        })
        .collect();
    let template = PlantValues::of(&options.start);
    let believed_ll_t_tc = first.believed_tc_t_ll.inverse();
    let problem = Problem {
        runs: fit_runs,
        base: options.start.clone(),
        template,
        start_ll_t_tc: believed_ll_t_tc,
    };
    let x0 = model::to_vector(&template);
    let fit = fit::fit(&problem, &x0, &options.fit)?;
    let plant = model::plant_of(&fit.x, &template);
    let ll_t_tc = model::registration_of(&fit.x, &believed_ll_t_tc);
    let uses = problem
        .runs
        .iter()
        .map(|f| RunUse {
            source: f.run.source.clone(),
            cycles: f.run.observations.len(),
            seen: f.run.seen(),
            compared: f.frames.len(),
            tip_mass_kg: f.run.load.tip_mass_kg,
        })
        .collect();
    Ok(Identification {
        fit,
        plant,
        ll_t_tc,
        believed_ll_t_tc,
        start: template,
        runs: uses,
    })
}

impl Identification {
    /// Parameter `k`'s estimate and standard deviation in its display unit.
    pub fn display(&self, k: usize) -> (f64, f64) {
        let p = &PARAMETERS[k];
        if k >= PLANT_PARAMETERS {
            // Registration offsets are shown as the estimate's own pose below; here the offset.
            return (self.fit.x[k] * p.display, self.fit.std[k] * p.display);
        }
        let (v, s) = self.fit.si(k);
        (v * p.display, s * p.display)
    }

    /// Parameter `k` of the starting plant, in its display unit.
    pub fn start_display(&self, k: usize) -> f64 {
        let x0 = model::to_vector(&self.start);
        model::si_value(k, x0[k]) * PARAMETERS[k].display
    }

    /// The text report: runs, residuals, the parameter table, the registration, and what the
    /// data cannot separate.
    pub fn report(&self) -> String {
        let mut s = String::new();
        for r in &self.runs {
            s.push_str(&format!(
                "run {}: {} cycles, vision in {}, {} compared, load {:.0} g\n",
                r.source,
                r.cycles,
                r.seen,
                r.compared,
                r.tip_mass_kg * 1e3
            ));
        }
        let f = &self.fit;
        s.push_str(&format!(
            "fit: {} iterations over {} cycles; residual RMS {:.3} mm / {:.3}° (from {:.3} mm / {:.3}° at the start); deviations inflated ×{:.2} for correlated residuals\n\n",
            f.iterations,
            f.frames,
            f.rms.0 * 1e3,
            f.rms.1.to_degrees(),
            f.rms_start.0 * 1e3,
            f.rms_start.1.to_degrees(),
            f.inflation.sqrt()
        ));
        s.push_str(&format!(
            "{:<26} {:>12} {:>12} {:>11}  {}\n",
            "parameter", "start", "estimate", "std", "identified"
        ));
        for (k, p) in PARAMETERS.iter().enumerate() {
            let (v, sd) = self.display(k);
            let start = if k >= PLANT_PARAMETERS {
                0.0
            } else {
                self.start_display(k)
            };
            let unit = if p.unit.is_empty() {
                String::new()
            } else {
                format!(" {}", p.unit)
            };
            let label = if k >= PLANT_PARAMETERS {
                format!("{} (offset){unit}", p.name)
            } else {
                format!("{}{unit}", p.name)
            };
            s.push_str(&format!(
                "{:<26} {:>12.5} {:>12.5} {:>11.2e}  {}\n",
                label,
                start,
                v,
                sd,
                if f.identified(k) { "yes" } else { "no" }
            ));
        }
        let (mm, deg) = ctwin_scenarios::units::pose_to_mm_rpy_deg(&self.ll_t_tc);
        let (dp, dr) = ctwin_scenarios::stats::pose_gap(&self.ll_t_tc, &self.believed_ll_t_tc);
        s.push_str(&format!(
            "\nregistration ll_T_tc: position [{:.3}, {:.3}, {:.3}] mm, rpy [{:.3}, {:.3}, {:.3}]°; {:.3} mm / {:.3}° from the believed one\n",
            mm[0], mm[1], mm[2], deg[0], deg[1], deg[2], dp * 1e3, dr.to_degrees()
        ));
        let confounded = f.confounded();
        let not_identified: Vec<&str> = (0..PARAMETERS.len())
            .filter(|&k| !f.identified(k))
            .map(|k| PARAMETERS[k].name)
            .collect();
        if not_identified.is_empty() && confounded.is_empty() {
            s.push_str("the data separates every parameter\n");
        } else {
            if !not_identified.is_empty() {
                s.push_str(&format!(
                    "not identified by these data (std over its resolution): {}\n",
                    not_identified.join(", ")
                ));
            }
            for (i, j, r) in confounded {
                s.push_str(&format!(
                    "not separated: {} and {} (correlation {r:+.3})\n",
                    PARAMETERS[i].name, PARAMETERS[j].name
                ));
            }
        }
        s
    }

    /// The result as JSON (SI units, as in summaries).
    pub fn to_json(&self) -> serde_json::Value {
        let f = &self.fit;
        let parameters: Vec<serde_json::Value> = PARAMETERS
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let (v, sd) = f.si(k);
                json!({
                    "name": p.name,
                    "value_si": v,
                    "std_si": if sd.is_finite() { json!(sd) } else { json!(null) },
                    "identified": f.identified(k),
                })
            })
            .collect();
        let (mm, deg) = ctwin_scenarios::units::pose_to_mm_rpy_deg(&self.ll_t_tc);
        json!({
            "runs": self.runs.iter().map(|r| json!({
                "source": r.source, "cycles": r.cycles, "seen": r.seen,
                "compared": r.compared, "tip_mass_kg": r.tip_mass_kg,
            })).collect::<Vec<_>>(),
            "iterations": f.iterations,
            "compared_cycles": f.frames,
            "covariance_inflation": f.inflation,
            "residual_rms_m": f.rms.0,
            "residual_rms_rad": f.rms.1,
            "start_residual_rms_m": f.rms_start.0,
            "start_residual_rms_rad": f.rms_start.1,
            "parameters": parameters,
            "registration_ll_t_tc": { "position_mm": mm, "rpy_deg": deg },
            "not_separated": f.confounded().iter().map(|(i, j, r)| json!({
                "a": PARAMETERS[*i].name, "b": PARAMETERS[*j].name, "correlation": r,
            })).collect::<Vec<_>>(),
        })
    }

    /// The plant file of the result.
    pub fn plant_file(&self) -> String {
        let f = &self.fit;
        let comment = vec![
            "Identified by `ctwin identify` from:".to_string(),
        ]
        .into_iter()
        .chain(self.runs.iter().map(|r| format!("  {}", r.source)))
        .chain([format!(
            "Residual RMS {:.3} mm / {:.3}° over {} cycles. Use: [manipulator] plant = \"<this file>\" (the twin's plant),",
            f.rms.0 * 1e3,
            f.rms.1.to_degrees(),
            f.frames
        ), "[camera] registration = \"<this file>\" (what the controller believes).".to_string()])
        .collect::<Vec<_>>();
        let mut extra = String::from("[fit]  # for the reader; ignored when loaded\n");
        for (k, p) in PARAMETERS.iter().enumerate() {
            let (v, sd) = self.display(k);
            let key: String = p
                .name
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() {
                        c.to_ascii_lowercase()
                    } else {
                        '_'
                    }
                })
                .collect();
            let sd = if sd.is_finite() {
                format!("{sd:.3e}")
            } else {
                "inf".into()
            };
            extra.push_str(&format!(
                "{key} = {{ value = {v:?}, std = {sd}, unit = \"{}\", identified = {} }}\n",
                p.unit,
                f.identified(k)
            ));
        }
        ctwin_scenarios::plant_file::plant_file_text(
            &self.plant,
            Some(&self.ll_t_tc),
            &comment,
            &extra,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctwin_controller::kinematics::{Configuration, ManipulatorGeometry};
    use ctwin_scenarios::spec::KnownLoad;
    use data::Observation;

    fn run(believed: Pose) -> ArmRun {
        ArmRun {
            source: "test".into(),
            geometry: ManipulatorGeometry::default(),
            wm_t_tip: Pose::identity(),
            believed_tc_t_ll: believed,
            load: KnownLoad {
                tip_mass_kg: 0.0,
                gravity_ll: [0.0, 9.81, 0.0],
            },
            observations: (0..50)
                .map(|k| Observation {
                    measured: Configuration::new(0.0, 0.04, 0.01 * k as f64, 0.0, 0.5, 0.0),
                    ll_t_wm: Some(Pose::translation_z(0.06)),
                })
                .collect(),
        }
    }

    #[test]
    fn runs_under_different_cameras_are_refused() {
        let runs = [run(Pose::identity()), run(Pose::translation_z(0.01))];
        let e = identify(&runs, &IdentifyOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("different camera registrations"), "{e}");
        assert!(matches!(
            identify(&[], &IdentifyOptions::default()),
            Err(IdentifyError::Unobservable(_))
        ));
    }
}
