//! `ctwin fk` and `ctwin ik`.

use super::{args, json};
use clap::Args;
use ctwin_controller::kinematics::{
    Configuration, IkOptions, ManipulatorGeometry, forward_kinematics, sample_centerline, solve_ik,
};
use ctwin_scenarios::units::{MM_PER_M, configuration_from_deg_mm, pose_from_mm_rpy_deg};
use serde_json::json;
use std::process::ExitCode;

/// Arguments of `ctwin fk`.
#[derive(Debug, Args)]
pub struct FkArgs {
    /// Configuration 'φ,d,θ1,δ1,θ2,δ2' in degrees and mm (d in mm).
    #[arg(long, value_parser = args::six, allow_hyphen_values = true, value_name = "DEG,MM,DEG,DEG,DEG,DEG")]
    pub config: [f64; 6],
    /// Centre-line samples per bending segment.
    #[arg(long, default_value_t = 11, value_parser = clap::value_parser!(u32).range(2..=10_000))]
    pub samples: u32,
}

/// Arguments of `ctwin ik`.
#[derive(Debug, Args)]
pub struct IkArgs {
    /// Target tip position 'x,y,z' in the trocar frame (mm).
    #[arg(long, value_parser = args::three, allow_hyphen_values = true, value_name = "X,Y,Z")]
    pub target_mm: [f64; 3],
    /// Target tip orientation as roll,pitch,yaw (deg; R = Rz(yaw) Ry(pitch) Rx(roll)).
    #[arg(long, value_parser = args::three, allow_hyphen_values = true, value_name = "R,P,Y", default_value = "0,0,0")]
    pub target_rpy_deg: [f64; 3],
    /// Start configuration 'φ,d,θ1,δ1,θ2,δ2' (deg, mm); default: φ 0°, d 50 mm, both
    /// segments bent 30° in opposite directions (0,50,30,0,30,180).
    #[arg(long, value_parser = args::six, allow_hyphen_values = true, value_name = "DEG,MM,DEG,DEG,DEG,DEG")]
    pub initial: Option<[f64; 6]>,
    /// Further deterministic starts to try if the first does not converge.
    #[arg(long, default_value_t = IkOptions::default().restarts)]
    pub restarts: usize,
}

/// Run `ctwin fk`.
pub fn fk(args: &FkArgs) -> anyhow::Result<ExitCode> {
    let geometry = ManipulatorGeometry::default();
    let q = configuration_from_deg_mm(args.config);
    let frames = forward_kinematics(&geometry, &q);
    let centerline = sample_centerline(&geometry, &q, args.samples as usize);
    let out = json!({
        "configuration": json::configuration(&q),
        "within_limits": geometry.limits.contains(&q),
        "tip": json::pose(&frames.tc_t_tip),
        "frames": json::frames(&frames),
        "centerline_mm": json::centerline(&centerline),
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(ExitCode::SUCCESS)
}

/// Run `ctwin ik`; exit code 1 (with the closest pose printed) when the target is unreachable.
pub fn ik(args: &IkArgs) -> anyhow::Result<ExitCode> {
    let geometry = ManipulatorGeometry::default();
    let target = pose_from_mm_rpy_deg(args.target_mm, args.target_rpy_deg);
    let initial = args
        .initial
        .map(configuration_from_deg_mm)
        .unwrap_or_else(Configuration::default_start);
    let options = IkOptions {
        restarts: args.restarts,
        ..IkOptions::default()
    };
    let solution = solve_ik(&geometry, &target, &initial, &options)?;
    let frames = forward_kinematics(&geometry, &solution.configuration);
    let out = json!({
        "converged": solution.converged(),
        "status": solution.status,
        "iterations": solution.iterations,
        "attempts": solution.attempts,
        "position_error_mm": solution.position_error * MM_PER_M,
        "orientation_error_deg": solution.orientation_error.to_degrees(),
        "target": json::pose(&target),
        "configuration": json::configuration(&solution.configuration),
        "tip": json::pose(&solution.tc_t_tip),
        "frames": json::frames(&frames),
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    if solution.converged() {
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!(
            "warning: target unreachable; closest pose found is {:.3} mm and {:.3}° away",
            solution.position_error * MM_PER_M,
            solution.orientation_error.to_degrees()
        );
        Ok(ExitCode::from(1))
    }
}
