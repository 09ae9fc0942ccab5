//! `ctwin rig`.

use anyhow::Context;
use clap::Args;
use ctwin_geometry::camera::{StereoRig, load_rig, rig_to_toml};
use ctwin_hil::ros_calibration::load_ros_pair;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ctwin rig`.
#[derive(Debug, Args)]
pub struct RigArgs {
    /// A rig file to validate and print (default: the built-in endoscope of docs/design.md §5).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Print the OpenCV/Foxglove calibration messages (K, D, R, P) as JSON instead of TOML.
    #[arg(long)]
    pub calibration: bool,
    /// Import a stereo calibration from ROS: the left and the right `camera_calibration` YAML
    /// files (`plumb_bob`; the right file's projection carries the baseline, `Tx = −fx·B`).
    /// With `--rig`, the two rigs are compared and any disagreement is reported.
    #[arg(long, num_args = 2, value_names = ["LEFT.yaml", "RIGHT.yaml"])]
    pub from_ros: Option<Vec<PathBuf>>,
    /// Write the rig file here instead of printing it.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Run `ctwin rig`. An invalid rig file is a usage error (exit 2) naming file, line, field.
pub fn rig(args: &RigArgs) -> anyhow::Result<ExitCode> {
    if let Some(files) = &args.from_ros {
        return from_ros(args, &files[0], &files[1]);
    }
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
        write_rig(&rig, args.out.as_deref())?;
    }
    Ok(ExitCode::SUCCESS)
}

fn write_rig(rig: &StereoRig, out: Option<&std::path::Path>) -> anyhow::Result<()> {
    match out {
        Some(path) => {
            std::fs::write(path, rig_to_toml(rig))
                .with_context(|| format!("writing {}", path.display()))?;
            eprintln!("wrote {}", path.display());
        }
        None => print!("{}", rig_to_toml(rig)),
    }
    Ok(())
}

/// `ctwin rig --from-ros LEFT RIGHT`: a bad file is a usage error (exit 2) naming it; a
/// disagreement with `--rig` is printed and exits 1 (the rig is still written).
fn from_ros(
    args: &RigArgs,
    left: &std::path::Path,
    right: &std::path::Path,
) -> anyhow::Result<ExitCode> {
    let imported = match load_ros_pair(left, right) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    write_rig(&imported, args.out.as_deref())?;
    let Some(path) = &args.rig else {
        return Ok(ExitCode::SUCCESS);
    };
    let known = match load_rig(path) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let differ = known.disagreements(&imported);
    if differ.is_empty() {
        eprintln!("the ROS calibration agrees with {}", path.display());
        return Ok(ExitCode::SUCCESS);
    }
    for d in &differ {
        eprintln!("disagreement with {}: {d}", path.display());
    }
    Ok(ExitCode::from(1))
}
