//! `ctwin eval tracker`: the tracker's accuracy on a seeded sweep of rendered frames.

use crate::tracker_eval::{Benches, CellResult, markdown, run_cell, sweep_cells};
use clap::{Args, Subcommand};
use serde_json::json;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ctwin eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// What to evaluate.
    #[command(subcommand)]
    pub what: EvalWhat,
}

/// Evaluations.
#[derive(Debug, Subcommand)]
pub enum EvalWhat {
    /// Render a seeded sweep (depth, tilt, roll, noise, blur, occlusion; distortion on) and
    /// print the tracker's detection rate and pose errors per cell.
    Tracker(TrackerEvalArgs),
}

/// Arguments of `ctwin eval tracker`.
#[derive(Debug, Args)]
pub struct TrackerEvalArgs {
    /// A CI-sized subset (fewer depths, tilts and rolls); labelled as such in the output.
    #[arg(long)]
    pub quick: bool,
    /// Seed of the placements and the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Folder for tracker_eval.json and tracker_eval.md.
    #[arg(long, default_value = "runs/tracker-eval")]
    pub out: PathBuf,
}

/// Run `ctwin eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<ExitCode> {
    match args.what {
        EvalWhat::Tracker(a) => tracker(a),
    }
}

fn tracker(args: TrackerEvalArgs) -> anyhow::Result<ExitCode> {
    let cells = sweep_cells(args.quick);
    let frames: usize = cells.iter().map(|c| c.rolls).sum();
    let bar = if std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(cells.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} cells, ETA {eta} {msg}")
            .expect("valid template"),
    );
    let mut benches = Benches::default();
    let mut results: Vec<CellResult> = Vec::with_capacity(cells.len());
    // CTWIN_EVAL_CELL=k runs cell k alone (to look into one result).
    let only: Option<usize> = std::env::var("CTWIN_EVAL_CELL")
        .ok()
        .and_then(|v| v.parse().ok());
    for (k, cell) in cells.iter().enumerate() {
        if only.is_some_and(|o| o != k) {
            continue;
        }
        let r = run_cell(
            &mut benches,
            cell,
            args.seed.wrapping_mul(1000).wrapping_add(k as u64),
        )?;
        bar.set_message(format!(
            "last: {:.0} mm {:.0}° {:.0} % detected",
            cell.depth_mm,
            cell.tilt_deg,
            100.0 * r.detection_rate
        ));
        bar.inc(1);
        results.push(r);
    }
    bar.finish_and_clear();
    let range: Vec<&CellResult> = results.iter().filter(|r| r.spec.group == "range").collect();
    let (mut p, mut o, mut n, mut found, mut in_range) = (0.0, 0.0, 0usize, 0usize, 0usize);
    for r in &range {
        if r.tracked > 0 {
            p += r.position_mm[0] * r.tracked as f64;
            o += r.orientation_deg[0] * r.tracked as f64;
        }
        n += r.tracked;
        found += r.tracked;
        in_range += r.in_range;
    }
    let (mean_p, mean_o) = (p / n.max(1) as f64, o / n.max(1) as f64);
    let label = if args.quick {
        "QUICK subset (CI-sized), not the full sweep"
    } else {
        "full sweep"
    };
    let md = format!(
        "# Tracker evaluation ({label}, seed {})\n\n{frames} frames, 1920×1080 stereo, distortion on.\n\nWorking range (30–120 mm, 30–90°, default noise, blur on): detected {found}/{in_range}, mean position error {mean_p:.3} mm, mean orientation error {mean_o:.3}° (goal ≤ 0.20 mm, ≤ 0.40°; the paper measured 0.65 mm / 1.05° on real images).\n\n{}",
        args.seed,
        markdown(&results)
    );
    std::fs::create_dir_all(&args.out)?;
    std::fs::write(args.out.join("tracker_eval.md"), &md)?;
    std::fs::write(
        args.out.join("tracker_eval.json"),
        serde_json::to_string_pretty(&json!({
            "sweep": label,
            "seed": args.seed,
            "frames": frames,
            "working_range": {
                "detected": found,
                "in_range": in_range,
                "mean_position_mm": mean_p,
                "mean_orientation_deg": mean_o,
            },
            "cells": results,
        }))?,
    )?;
    println!("{md}");
    println!("wrote {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}
