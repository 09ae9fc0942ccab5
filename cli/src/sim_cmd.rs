//! `ctwin rod` and `ctwin sim-arm`: the simulator from the command line.

use super::{args, json};
use clap::{Args, ValueEnum};
use ctwin_controller::kinematics::forward_kinematics;
use ctwin_scenarios::units::{MM_PER_M, configuration_from_deg_mm};
use ctwin_sim::manipulator::{ArmLoad, ArmParameters, ArmSim, Mismatch};
use ctwin_sim::rod::spec::load_rod_spec;
use ctwin_sim::rod::{SolverOptions, solve};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ctwin rod`.
#[derive(Debug, Args)]
pub struct RodArgs {
    /// The rod spec file (TOML, SI units; see `ctwin_sim::rod::spec`).
    pub spec: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Centre-line samples to print (evenly picked from the solver's nodes).
    #[arg(long, default_value_t = 11, value_parser = clap::value_parser!(u32).range(2..=100_000))]
    pub samples: u32,
}

/// On or off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Switch {
    /// Enabled.
    On,
    /// Disabled.
    Off,
}

/// Arguments of `ctwin sim-arm`.
#[derive(Debug, Args)]
pub struct SimArmArgs {
    /// Configuration 'φ,d,θ1,δ1,θ2,δ2' in degrees and mm.
    #[arg(long, value_parser = args::six, allow_hyphen_values = true, value_name = "DEG,MM,DEG,DEG,DEG,DEG")]
    pub config: [f64; 6],
    /// Tip load (g), hanging along gravity.
    #[arg(long, default_value_t = 0.0, value_parser = non_negative_grams)]
    pub load_g: f64,
    /// Plant mismatch (transmission gain, offsets, backlash, stem compliance, registration).
    #[arg(long, value_enum, default_value_t = Switch::On)]
    pub mismatch: Switch,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

fn non_negative_grams(text: &str) -> Result<f64, String> {
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("'{text}' is not a number"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("'{text}' is not a non-negative finite mass"))
    }
}

fn pick<T: Clone>(items: &[T], count: usize) -> Vec<T> {
    if items.len() <= count {
        return items.to_vec();
    }
    (0..count)
        .map(|i| items[(i * (items.len() - 1) + (count - 1) / 2) / (count - 1)].clone())
        .collect()
}

/// Run `ctwin rod`.
pub fn rod(args: &RodArgs) -> anyhow::Result<ExitCode> {
    let chain = match load_rod_spec(&args.spec) {
        Ok(chain) => chain,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let (solution, _) = match solve(&chain, &SolverOptions::default(), None) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {}: {e}", args.spec.display());
            // A spec the solver refuses (a curvature no rod has) is bad input; one it could
            // not solve is a failure.
            let code = if matches!(e, ctwin_sim::SimError::InvalidInput(_)) {
                2
            } else {
                1
            };
            return Ok(ExitCode::from(code));
        }
    };
    let tip = solution.tip();
    let r = tip.rotation.matrix();
    let rows: Vec<[f64; 3]> = (0..3).map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]).collect();
    let points: Vec<[f64; 3]> = solution.samples[0]
        .iter()
        .map(|p| [p.translation.x, p.translation.y, p.translation.z])
        .collect();
    let centerline = pick(&points, args.samples as usize);
    let v3 = |v: &nalgebra::Vector3<f64>| [v.x, v.y, v.z];
    if args.json {
        let out = json!({
            "tip_position": v3(&tip.translation),
            "tip_rotation": rows,
            "base_force": v3(&solution.base_force),
            "base_moment": v3(&solution.base_moment),
            "iterations": solution.iterations,
            "residual": solution.residual,
            "centerline": centerline,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        let f = |v: [f64; 3]| format!("[{:+.9e}, {:+.9e}, {:+.9e}]", v[0], v[1], v[2]);
        println!("tip position (m):      {}", f(v3(&tip.translation)));
        println!("tip rotation (rows):   {}", f(rows[0]));
        println!("                       {}", f(rows[1]));
        println!("                       {}", f(rows[2]));
        println!("base force (N):        {}", f(v3(&solution.base_force)));
        println!("base moment (N m):     {}", f(v3(&solution.base_moment)));
        println!("Newton iterations:     {}", solution.iterations);
        println!("residual (scaled):     {:.3e}", solution.residual);
        println!("centre line (m):");
        for p in &centerline {
            println!("  {}", f(*p));
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Run `ctwin sim-arm`.
pub fn sim_arm(args: &SimArmArgs) -> anyhow::Result<ExitCode> {
    let mut params = ArmParameters::default();
    if args.mismatch == Switch::Off {
        params.mismatch = Mismatch::none();
    }
    let q = configuration_from_deg_mm(args.config);
    if !params.geometry.limits.contains(&q) {
        eprintln!(
            "error: configuration {:?} is outside the joint limits (feed 0–100 mm, φ ±180°, |θ| ≤ 120°)",
            args.config
        );
        return Ok(ExitCode::from(2));
    }
    let mut sim = ArmSim::new(params.clone())?;
    let state = match sim.step(&q, None, 0.0, &ArmLoad::grams(args.load_g)) {
        Ok(s) => s.clone(),
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(1));
        }
    };
    let model = forward_kinematics(&params.geometry, &q).tc_t_tip;
    let tip = state.tc_t_tip();
    let error_mm = (tip.translation - model.translation).norm() * MM_PER_M;
    let angle_deg = ctwin_geometry::pose::angle_error(&tip.rotation, &model.rotation)
        .norm()
        .to_degrees();
    if args.json {
        let out = json!({
            "configuration": json::configuration(&q),
            "load_g": args.load_g,
            "mismatch": args.mismatch == Switch::On,
            "tip": json::pose(&tip),
            "model_tip": json::pose(&model),
            "position_difference_mm": error_mm,
            "orientation_difference_deg": angle_deg,
            "frames": json::frames(&state.frames),
            "iterations": state.solution.iterations,
            "residual": state.solution.residual,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        let t = tip.translation * MM_PER_M;
        let m = model.translation * MM_PER_M;
        let (r, p, y) = tip.rpy();
        println!(
            "simulated tip (mm):    [{:8.3}, {:8.3}, {:8.3}]   rpy (deg) [{:7.2}, {:7.2}, {:7.2}]",
            t.x,
            t.y,
            t.z,
            r.to_degrees(),
            p.to_degrees(),
            y.to_degrees()
        );
        println!(
            "CC model tip (mm):     [{:8.3}, {:8.3}, {:8.3}]",
            m.x, m.y, m.z
        );
        println!(
            "difference:            {error_mm:.3} mm, {angle_deg:.3}°   (load {} g, mismatch {})",
            args.load_g,
            if args.mismatch == Switch::On {
                "on"
            } else {
                "off"
            }
        );
        println!(
            "Newton iterations:     {}   residual {:.2e}",
            state.solution.iterations, state.solution.residual
        );
    }
    Ok(ExitCode::SUCCESS)
}
