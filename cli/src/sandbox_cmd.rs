//! `ctwin sandbox`: the interactive window onto the live twin.

use clap::Args;
#[cfg(feature = "sandbox")]
use ctwin_sandbox::{ScreenshotPlan, window::run_window};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ctwin sandbox`.
#[derive(Debug, Args)]
pub struct SandboxArgs {
    /// The scenario to open (one arm or two, the suture too).
    #[arg(long, default_value = "scenarios/scenarios/cube-120g-closed.toml")]
    pub scenario: PathBuf,
    /// Run this many frames, save a screenshot of the window here (PNG) and exit.
    #[arg(long, requires = "frames")]
    pub screenshot: Option<PathBuf>,
    /// Frames to run before the screenshot.
    #[arg(long, requires = "screenshot")]
    pub frames: Option<usize>,
    /// Window size (px), width × height.
    #[arg(long, default_value = "1400x940", value_parser = window_size)]
    pub size: [f32; 2],
}

fn window_size(text: &str) -> Result<[f32; 2], String> {
    let (w, h) = text
        .split_once('x')
        .ok_or_else(|| format!("'{text}' is not WIDTHxHEIGHT"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<f32>()
            .ok()
            .filter(|v| v.is_finite() && (200.0..=8000.0).contains(v))
            .ok_or_else(|| format!("'{v}' is not a size of 200–8000 px"))
    };
    Ok([parse(w)?, parse(h)?])
}

/// Exit code when there is no display to open the window on.
#[cfg(feature = "sandbox")]
pub const EXIT_NO_DISPLAY: u8 = 2;

/// `ctwin sandbox` in a build without the window (`--no-default-features`, as the main job
/// builds): say how to get one.
#[cfg(not(feature = "sandbox"))]
pub fn run(_: &SandboxArgs) -> anyhow::Result<ExitCode> {
    eprintln!(
        "error: this ctwin was built without the sandbox window; build it with the default features (cargo run --release --bin ctwin -- sandbox)"
    );
    Ok(ExitCode::from(2))
}

/// Run `ctwin sandbox`.
#[cfg(feature = "sandbox")]
pub fn run(args: &SandboxArgs) -> anyhow::Result<ExitCode> {
    if std::env::var_os("DISPLAY").is_none_or(|d| d.is_empty()) {
        eprintln!(
            "error: ctwin sandbox needs an X11 display and DISPLAY is not set (headless: xvfb-run ctwin sandbox …)"
        );
        return Ok(ExitCode::from(EXIT_NO_DISPLAY));
    }
    if let Err(e) = ctwin_scenarios::scenario::load_scenario(&args.scenario) {
        eprintln!("error: {e}");
        return Ok(ExitCode::from(2));
    }
    let plan = args
        .screenshot
        .clone()
        .zip(args.frames)
        .map(|(path, frames)| ScreenshotPlan::new(path, frames));
    let end = run_window(&args.scenario, args.size, plan);
    if let Some(why) = end.open_failed {
        eprintln!("error: {why}");
        return Ok(ExitCode::from(1));
    }
    if let Some(e) = end.window_error {
        eprintln!("error: the window could not run: {e}");
        return Ok(ExitCode::from(1));
    }
    match end.exit {
        Some(Err(why)) => {
            eprintln!("error: screenshot: {why}");
            Ok(ExitCode::from(1))
        }
        Some(Ok(())) => {
            if let Some(f) = end.figures {
                println!("{f}");
            }
            if let Some(p) = &args.screenshot {
                println!("wrote {}", p.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        None if args.screenshot.is_some() => {
            eprintln!("error: the window closed before the screenshot was taken");
            Ok(ExitCode::from(1))
        }
        None => Ok(ExitCode::SUCCESS),
    }
}
