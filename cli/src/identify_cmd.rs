//! `ctwin identify`: the registration and the plant's parameters from recorded runs.

use clap::Args;
use ctwin_identify::{IdentifyError, IdentifyOptions, data::read_runs, identify};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ctwin identify`.
#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// Recordings (`run.mcap` of `ctwin run`; e.g. the two runs of
    /// `scenarios/identify-excitation.toml`), all under one camera setup.
    #[arg(long, num_args = 1.., required = true)]
    pub mcap: Vec<PathBuf>,
    /// Write the identified plant and registration here, as a plant file that scenario files
    /// read (`[manipulator] plant`, `[camera] registration`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Most cycles compared over all runs (evenly thinned).
    #[arg(long, default_value_t = 600)]
    pub max_cycles: usize,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Run `ctwin identify`. Recordings that cannot identify anything (not MCAP, no load, no
/// vision, no motion, different camera setups) are usage errors (one line, exit 2); a fit
/// that fails is exit 1.
pub fn run(args: &IdentifyArgs) -> anyhow::Result<ExitCode> {
    let mut runs = Vec::new();
    for path in &args.mcap {
        match read_runs(path) {
            Ok(r) => runs.extend(r),
            Err(e) => {
                eprintln!("error: {e}");
                return Ok(ExitCode::from(2));
            }
        }
    }
    let options = IdentifyOptions {
        max_frames: args.max_cycles.max(1),
        ..IdentifyOptions::default()
    };
    let result = match identify(&runs, &options) {
        Ok(r) => r,
        Err(
            e @ (IdentifyError::Recording { .. }
            | IdentifyError::Unusable { .. }
            | IdentifyError::Setup(_)
            | IdentifyError::Unobservable(_)),
        ) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
        Err(e) => return Err(e.into()),
    };
    if let Some(out) = &args.out {
        std::fs::write(out, result.plant_file())
            .map_err(|e| anyhow::anyhow!("{}: {e}", out.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result.to_json())?);
    } else {
        print!("{}", result.report());
        if let Some(out) = &args.out {
            println!("wrote {}", out.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}
