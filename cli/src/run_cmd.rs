//! `ctwin run`: one closed-loop (or open-loop) scenario on the twin, or on a robot over the
//! transport, with its summary, MCAP and plots; a suite file runs several (`suite_cmd`).

pub use crate::run_args::{EXIT_NOT_CONVERGED, EXIT_ROBOT, RunArgs};
use crate::single_run::run_one_on;
use crate::suite_cmd::{Suite, run_suite};
use ctwin_hil::robot_config::load_robot_config;
use ctwin_scenarios::runner::robot::{RobotTarget, is_no_robot, is_transport_config_error};
use ctwin_scenarios::scenario::load_scenario;
use std::process::ExitCode;

/// Run `ctwin run`. A bad scenario file is a usage error (exit 2) naming file, line, field.
/// A suite file (`name` and `runs = [...]`, e.g. `table1.toml`) runs each scenario and, for
/// the Table I suite, prints the paper's table beside ours.
pub fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.scenario).ok();
    if let Some(suite) = text
        .as_deref()
        .and_then(|t| toml::from_str::<Suite>(t).ok())
    {
        if args.robot.is_some() {
            eprintln!("error: --robot runs one scenario, not a suite");
            return Ok(ExitCode::from(2));
        }
        return run_suite(args, &suite);
    }
    let mut scenario = match load_scenario(&args.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    if let Some(law) = &args.law
        && let Err(why) = scenario.set_law(law)
    {
        eprintln!("error: --law: {why}");
        return Ok(ExitCode::from(2));
    }
    let config = match args
        .robot_config
        .as_deref()
        .map(load_robot_config)
        .transpose()
    {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    if let (Some(file), Some(path)) = (&config, &args.robot_config) {
        // The rig's gains and camera timing over the scenario's, checked as a scenario's.
        let timing = file.camera.declared_timing();
        for arm in &mut scenario.arms {
            if let Err(e) = file.control.apply(&mut arm.control, timing) {
                eprintln!(
                    "error: {}: [control] and [camera] for arm \"{}\": {e}",
                    path.display(),
                    arm.name
                );
                return Ok(ExitCode::from(2));
            }
        }
    }
    let robot = args.robot.as_ref().map(|endpoint| RobotTarget {
        endpoint: endpoint.clone(),
        namespace: args.namespace.clone(),
        domain: args.domain,
        config: config.clone(),
    });
    match run_one_on(&scenario, args.fast, &args.out, robot.as_ref()) {
        Ok((summary, None)) if !summary.converged => {
            eprintln!("error: the loop did not converge (see summary.json's convergence)");
            Ok(ExitCode::from(EXIT_NOT_CONVERGED))
        }
        Ok((_, None)) => Ok(ExitCode::SUCCESS),
        Ok((_, Some(why))) => {
            eprintln!("error: robot lost: {why} (the outputs hold the run up to there)");
            Ok(ExitCode::from(EXIT_ROBOT))
        }
        Err(e) if is_no_robot(&e) => {
            eprintln!("error: {e}");
            Ok(ExitCode::from(EXIT_ROBOT))
        }
        Err(e) if is_transport_config_error(&e) => {
            eprintln!("error: {e}");
            Ok(ExitCode::from(2))
        }
        Err(e) => Err(e),
    }
}
