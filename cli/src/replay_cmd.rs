//! `ctwin replay`: re-run the identical tracker and controllers on a recording and say how far
//! they land from what was recorded.

use clap::Args;
use ctwin_scenarios::replay::replay;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ctwin replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording (`run.mcap` of `ctwin run`, with `[output] regions_every = 1` to replay
    /// every frame).
    #[arg(long)]
    pub mcap: PathBuf,
    /// Print the comparison as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Run `ctwin replay`. A file that is not MCAP, is truncated, or holds no images is a usage
/// error (one line, exit 2).
pub fn run(args: &ReplayArgs) -> anyhow::Result<ExitCode> {
    let report = match replay(&args.mcap) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "replay of {} ({}): {} frames, {} with images",
        report.scenario,
        args.mcap.display(),
        report.frames,
        report.frames_with_images
    );
    for a in &report.arms {
        println!(
            "  [{}] {} frames compared: vision Δ {:.3e} mm max, {:.3e} mm mean; {:.3e}° max, {:.3e}° mean; \
             commanded rate Δ {:.3e} max, {:.3e} mean (rad/s, m/s); vision seen/not seen differs in {}, mode in {}",
            a.name,
            a.frames_compared,
            a.vision_position_mm.max,
            a.vision_position_mm.mean,
            a.vision_orientation_deg.max,
            a.vision_orientation_deg.mean,
            a.rate.max,
            a.rate.mean,
            a.vision_presence_differs,
            a.mode_differs
        );
    }
    Ok(ExitCode::SUCCESS)
}
