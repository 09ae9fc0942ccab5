//! The default plant's identification from published data: the paper's OC-120g row only
//! (Table I: ε_P 14.81 mm, ε_R 7.48°, the cube path open loop under 120 g).
//!
//! Two numbers identify two parameters. The structure is fixed beforehand (see
//! `sim/src/manipulator/params.rs`): most of the sag comes from the stem yielding at
//! [`PIVOT_BEHIND`] behind the trocar, the segments bend too; the fit scales both segments'
//! EI (and GJ) by one factor and sets the stem's bending stiffness, by Newton's method on
//! `ln` of both against `ln` of the two figures, each figure from the sim-only open loop
//! (`ctwin_identify::open_loop`, identical to `ctwin run`'s open loop). It then
//! prints, as predictions, the other open-loop row and the sensitivity of it all to the
//! pivot's assumed place.
//!
//! `cargo run --release -p ctwin-identify --example calibrate_to_paper`

use ctwin_identify::open_loop::{OpenLoopFigures, open_loop_figures};
use ctwin_scenarios::scenario::load_scenario;
use nalgebra::{Matrix2, Vector2};

/// The paper's OC-120g row (mm, °).
const PAPER_OC120: [f64; 2] = [14.81, 7.48];
/// The paper's OC-20g row (mm, °): a prediction, never fitted.
const PAPER_OC20: [f64; 2] = [7.58, 5.36];
/// Where the stem yields, behind the trocar (m): assumed, not fitted.
const PIVOT_BEHIND: f64 = 0.2;

fn figures(name: &str, ei_scale: f64, stem: f64, pivot: f64) -> OpenLoopFigures {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/scenarios");
    let scenario = load_scenario(&root.join(format!("{name}.toml"))).expect("scenario");
    let spec = scenario.loop_spec(false, None);
    let mut arm = spec.arms[0].clone();
    // Scale the pre-calibration EI and GJ (0.015 / 0.010 and 0.012 / 0.008 N m²), so that
    // the fit is reproducible whatever the defaults now are.
    arm.params.bending_stiffness = [0.015 * ei_scale, 0.010 * ei_scale];
    arm.params.torsional_stiffness = [0.012 * ei_scale, 0.008 * ei_scale];
    let c = arm
        .params
        .mismatch
        .stem_compliance
        .as_mut()
        .expect("a compliant stem");
    c.bending = stem;
    c.pivot_behind = pivot;
    open_loop_figures(&arm, spec.dt, scenario.settle_frames()).expect("open loop")
}

fn log_figures(x: &Vector2<f64>, pivot: f64) -> Vector2<f64> {
    let f = figures("cube-120g-open", x[0].exp(), x[1].exp(), pivot);
    Vector2::new(
        (f.position[0] * 1e3).ln(),
        f.orientation[0].to_degrees().ln(),
    )
}

fn fit(pivot: f64) -> Vector2<f64> {
    let target = Vector2::new(PAPER_OC120[0].ln(), PAPER_OC120[1].ln());
    let mut x = Vector2::new(8.0f64.ln(), 12.0f64.ln());
    for it in 0..20 {
        let y = log_figures(&x, pivot);
        let r = y - target;
        println!(
            "  iteration {it}: EI ×{:.3}, stem {:.3} N m/rad → ε_P {:.3} mm, ε_R {:.3}°",
            x[0].exp(),
            x[1].exp(),
            y[0].exp(),
            y[1].exp()
        );
        if r.abs().max() < 1e-4 {
            break;
        }
        let h = 0.02;
        let mut j = Matrix2::zeros();
        for k in 0..2 {
            let mut xk = x;
            xk[k] += h;
            j.set_column(k, &((log_figures(&xk, pivot) - y) / h));
        }
        let step = j
            .lu()
            .solve(&(-r))
            .expect("the two figures respond independently");
        x += step.map(|s| s.clamp(-0.7, 0.7));
    }
    x
}

fn main() {
    for pivot in [PIVOT_BEHIND, 0.1, 0.3] {
        println!(
            "pivot {:.0} mm behind the trocar{}: fitting OC-120g ({} mm, {}°)",
            pivot * 1e3,
            if pivot == PIVOT_BEHIND {
                " (the default's assumption)"
            } else {
                " (sensitivity)"
            },
            PAPER_OC120[0],
            PAPER_OC120[1]
        );
        let x = fit(pivot);
        let (s, k) = (x[0].exp(), x[1].exp());
        for (name, paper) in [
            ("cube-120g-open", PAPER_OC120),
            ("cube-20g-open", PAPER_OC20),
        ] {
            let f = figures(name, s, k, pivot);
            let (p, r) = (f.position[0] * 1e3, f.orientation[0].to_degrees());
            println!(
                "  {name}: ε_P {p:.2} ± {:.2} mm ({:+.0} % of the paper's {}), ε_R {r:.2} ± {:.2}° ({:+.0} % of {})",
                f.position[1] * 1e3,
                100.0 * (p - paper[0]) / paper[0],
                paper[0],
                f.orientation[1].to_degrees(),
                100.0 * (r - paper[1]) / paper[1],
                paper[1]
            );
        }
        println!(
            "  → EI {:.5} / {:.5} N m², GJ {:.5} / {:.5} N m², stem bending {k:.3} N m/rad",
            0.015 * s,
            0.010 * s,
            0.012 * s,
            0.008 * s
        );
    }
}
