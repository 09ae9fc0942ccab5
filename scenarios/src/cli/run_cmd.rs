//! `ctwin run`: one closed-loop (or open-loop) scenario on the twin, with its summary.

use crate::runner::scenario::load_scenario;
use crate::runner::{LoopSpec, following_error, run_with, vision_error};
use clap::Args;
use ctwin_controller::control::Mode;
use serde_json::json;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ctwin run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The scenario file (TOML; see `scenarios/scenarios/`).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Output folder (summary.json).
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    /// A CI-sized run: the cube at a quarter of its size, a hold at half its length. Labelled
    /// as such in the output.
    #[arg(long)]
    pub fast: bool,
}

/// Run `ctwin run`. A bad scenario file is a usage error (exit 2) naming file, line, field.
pub fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    let scenario = match load_scenario(&args.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let targets = scenario.targets(args.fast);
    let frames = targets.len();
    let occlusion = scenario.occlusion.map(|(a, b)| {
        let f = |t: f64| (t / scenario.dt).round() as usize;
        f(a)..f(b)
    });
    let spec = LoopSpec {
        load_kg: scenario.load_kg,
        mismatch: scenario.mismatch,
        closed_loop: scenario.closed_loop,
        dt: scenario.dt,
        targets,
        occlusion,
        marker_id: 3,
        seed: scenario.seed,
        render: ctwin_render::RenderSettings::default(),
    };
    let bar = if std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(frames as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} frames, ETA {eta} {msg}")
            .expect("valid template"),
    );
    let record = run_with(&spec, &mut |_, s| {
        bar.set_message(format!(
            "ε_P {:.2} mm ({:?})",
            (s.target.translation - s.truth.translation).norm() * 1e3,
            s.mode
        ));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let (p, r) = following_error(&record.samples);
    let (vp, vr) = vision_error(&record.samples);
    let count = |m: Mode| record.samples.iter().filter(|s| s.mode == m).count();
    let switches = record.events.iter().filter(|e| e.from != e.to).count();
    let rejected = record.events.len() - switches;
    let label = if args.fast {
        "FAST (CI-sized) run"
    } else {
        "full run"
    };
    let summary = json!({
        "scenario": scenario.name,
        "run": label,
        "frames": frames,
        "frame_rate_hz": 1.0 / scenario.dt,
        "load_g": scenario.load_kg * 1e3,
        "closed_loop": scenario.closed_loop,
        "following_error": {
            "position_mm": { "mean": p[0] * 1e3, "std": p[1] * 1e3 },
            "orientation_deg": { "mean": r[0].to_degrees(), "std": r[1].to_degrees() },
        },
        "vision_error": {
            "position_mm": { "mean": vp[0] * 1e3, "std": vp[1] * 1e3 },
            "orientation_deg": { "mean": vr[0].to_degrees(), "std": vr[1].to_degrees() },
            "frames_with_vision": record.samples.iter().filter(|s| s.vision.is_some()).count(),
        },
        "modes": {
            "closed_loop_frames": count(Mode::ClosedLoop),
            "predicted_frames": count(Mode::Predicted),
            "open_loop_frames": count(Mode::OpenLoop),
            "switches": switches,
            "rejected_measurements": rejected,
        },
        "events": record.events,
        "wall_s_per_frame": record.wall_per_frame,
        "frames_per_wall_second": 1.0 / record.wall_per_frame,
    });
    let dir = args.out.join(&scenario.name);
    std::fs::create_dir_all(&dir)?;
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    println!(
        "{} ({label}, {frames} frames at {:.0} Hz)",
        scenario.name,
        1.0 / scenario.dt
    );
    println!(
        "  following error ε_P {:.3} ± {:.3} mm, ε_R {:.3} ± {:.3}°",
        p[0] * 1e3,
        p[1] * 1e3,
        r[0].to_degrees(),
        r[1].to_degrees()
    );
    println!(
        "  vision error {:.3} ± {:.3} mm, {:.3} ± {:.3}° over {} frames",
        vp[0] * 1e3,
        vp[1] * 1e3,
        vr[0].to_degrees(),
        vr[1].to_degrees(),
        record.samples.iter().filter(|s| s.vision.is_some()).count()
    );
    println!(
        "  modes: {} closed-loop, {} predicted, {} open-loop frames; {switches} switches, {rejected} rejected measurements",
        count(Mode::ClosedLoop),
        count(Mode::Predicted),
        count(Mode::OpenLoop)
    );
    println!(
        "  {:.1} frames per wall second ({:.0} ms per frame); wrote {}",
        1.0 / record.wall_per_frame,
        record.wall_per_frame * 1e3,
        dir.join("summary.json").display()
    );
    Ok(ExitCode::SUCCESS)
}
