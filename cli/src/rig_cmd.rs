//! `ctwin rig`.

use clap::Args;
use ctwin_controller::camera::{StereoRig, load_rig, rig_to_toml};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ctwin rig`.
#[derive(Debug, Args)]
pub struct RigArgs {
    /// A rig file to validate and print (default: the built-in endoscope of DESIGN.md §5).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Print the OpenCV/Foxglove calibration messages (K, D, R, P) as JSON instead of TOML.
    #[arg(long)]
    pub calibration: bool,
}

/// Run `ctwin rig`. An invalid rig file is a usage error (exit 2) naming file, line, field.
pub fn rig(args: &RigArgs) -> anyhow::Result<ExitCode> {
    let rig = match &args.rig {
        None => StereoRig::default_endoscope(),
        Some(path) => match load_rig(path) {
            Ok(rig) => rig,
            Err(e) => {
                eprintln!("error: {e}");
                return Ok(ExitCode::from(2));
            }
        },
    };
    if args.calibration {
        println!("{}", serde_json::to_string_pretty(&rig.rectified())?);
    } else {
        print!("{}", rig_to_toml(&rig));
    }
    Ok(ExitCode::SUCCESS)
}
