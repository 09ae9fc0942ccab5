//! `ctwin eval tracker`: the tracker's accuracy on a seeded sweep of rendered frames.

use clap::{Args, Subcommand};
use ctwin_eval::sequences::{
    crossing_markdown, crossing_specs, occlusion_markdown, occlusion_specs, run_crossing,
    run_occlusion,
};
use ctwin_eval::{Benches, CellResult, markdown, run_cell, sweep_cells};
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
    /// Marker-free frames (rendered instruments without markers, tissue, checkerboards,
    /// stripes, scattered corners) through the tracker: it must report no identity in any.
    FalsePositives(FalsePositiveArgs),
    /// Markers of the catalog (all, or a seeded sample) rendered at seeded poses, noise, blur
    /// and occlusion, tracked with the whole catalog deployed: each must read as itself and
    /// never as another marker.
    Identity(IdentityArgs),
}

/// Arguments of `ctwin eval identity`.
#[derive(Debug, Args)]
pub struct IdentityArgs {
    /// Which markers to draw: `all` (every id, each once before any twice) or a count (a
    /// seeded sample of the catalog).
    #[arg(long, default_value = "all")]
    pub markers: ctwin_eval::identity::MarkerChoice,
    /// Frames to render (one marker each); default: one per marker drawn, at least 5000.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Seed of the markers drawn, the poses and the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Threads (default: this machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Folder for identity.json, identity.md and frames.csv (every frame's draw and outcome).
    #[arg(long, default_value = "runs/identity")]
    pub out: PathBuf,
    /// Run only these frames of the sweep (comma-separated indices, as the report lists
    /// them), each the same frame as in the whole sweep; their read-out regions are written
    /// to --out as PNGs.
    #[arg(long, value_delimiter = ',')]
    pub only: Option<Vec<usize>>,
}

/// Arguments of `ctwin eval false-positives`.
#[derive(Debug, Args)]
pub struct FalsePositiveArgs {
    /// Frames to track (the kinds cycle).
    #[arg(long, default_value_t = 10_000)]
    pub frames: usize,
    /// Seed of the scenes and patterns.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The endoscope's resolution scale (1: 1920×1080 per lens; 0.5: 960×540).
    #[arg(long, default_value_t = 0.5)]
    pub scale: f64,
    /// Threads (default: this machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Folder for false_positives.json and false_positives.md.
    #[arg(long, default_value = "runs/false-positives")]
    pub out: PathBuf,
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
    /// Which parts to run (comma-separated).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [Part::Sweep, Part::Occlusion, Part::Crossing])]
    pub parts: Vec<Part>,
}

/// Parts of the tracker evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Part {
    /// Single frames over depth × tilt × roll, noise × blur, and a hex key (a first
    /// detection each).
    Sweep,
    /// Tracked sequences with a needle, the other instrument's shaft or a tissue flap in
    /// front of the marker, hiding 0–60 % of its visible face.
    Occlusion,
    /// Two instruments' markers crossing in the image.
    Crossing,
}

/// `--jobs`, or every core of this machine; at least 1.
fn jobs_or_cores(jobs: Option<usize>) -> usize {
    jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1)
}

/// A progress bar of `n` steps on a terminal, a hidden one otherwise (logs stay clean).
fn progress(n: u64) -> indicatif::ProgressBar {
    if std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(n)
    } else {
        indicatif::ProgressBar::hidden()
    }
}

/// Run `ctwin eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<ExitCode> {
    match args.what {
        EvalWhat::Tracker(a) => tracker(a),
        EvalWhat::FalsePositives(a) => false_positives(a),
        EvalWhat::Identity(a) => identity(a),
    }
}

/// `ctwin eval identity`: exit 0 when no frame reads as another marker, 1 otherwise.
fn identity(args: IdentityArgs) -> anyhow::Result<ExitCode> {
    use ctwin_eval::identity::{self as id, MarkerChoice};
    let catalog = ctwin_assets::catalog::Catalog::committed()?;
    let drawn = match args.markers {
        MarkerChoice::All => catalog.counts.markers,
        MarkerChoice::Sample(n) => n.min(catalog.counts.markers),
    };
    let frames = args.frames.unwrap_or(drawn.max(5000));
    if frames == 0 {
        eprintln!("error: --frames must be ≥ 1");
        return Ok(ExitCode::from(2));
    }
    let jobs = jobs_or_cores(args.jobs);
    std::fs::create_dir_all(&args.out)?;
    let report = if let Some(only) = &args.only {
        if let Some(k) = only.iter().find(|&&k| k >= frames) {
            eprintln!("error: --only {k}: the sweep has frames 0–{}", frames - 1);
            return Ok(ExitCode::from(2));
        }
        id::run_frames(
            only,
            args.markers,
            args.seed,
            jobs,
            Some(&args.out),
            &|_| {},
        )?
    } else {
        let bar = progress(frames as u64);
        let r = id::run(frames, args.markers, args.seed, jobs, &|_| bar.inc(1))?;
        bar.finish_and_clear();
        r
    };
    let table = id::markdown(&report);
    println!("{table}");
    for w in report.wrong.iter().take(20) {
        println!(
            "  frame {}: marker {} drawn at {:.0} mm, {:.0}°; reported {:?}",
            w.frame, w.draw.id, w.draw.depth_mm, w.draw.tilt_deg, w.reported
        );
    }
    std::fs::create_dir_all(&args.out)?;
    std::fs::write(
        args.out.join("identity.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )?;
    std::fs::write(args.out.join("identity.md"), &table)?;
    std::fs::write(
        args.out.join("frames.csv"),
        id::frames_csv(&report.per_frame),
    )?;
    println!("wrote {}", args.out.display());
    Ok(if report.total.wrong == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// `ctwin eval false-positives`: exit 0 when no frame yields an identity, 1 otherwise.
fn false_positives(args: FalsePositiveArgs) -> anyhow::Result<ExitCode> {
    use ctwin_eval::false_positives as fp;
    if args.frames == 0 || !(args.scale > 0.0 && args.scale <= 1.0) {
        eprintln!("error: --frames must be ≥ 1 and --scale in (0, 1]");
        return Ok(ExitCode::from(2));
    }
    let jobs = jobs_or_cores(args.jobs);
    let bar = progress(args.frames as u64);
    let report = fp::run(args.frames, args.seed, args.scale, jobs, &|_| bar.inc(1))?;
    bar.finish_and_clear();
    let table = fp::markdown(&report);
    println!("{table}");
    for i in report.identities.iter().take(20) {
        println!("  frame {} ({}): reported marker {}", i.frame, i.kind, i.id);
    }
    std::fs::create_dir_all(&args.out)?;
    std::fs::write(
        args.out.join("false_positives.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )?;
    std::fs::write(args.out.join("false_positives.md"), &table)?;
    println!("wrote {}", args.out.display());
    Ok(if report.frames_with_identity == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn tracker(args: TrackerEvalArgs) -> anyhow::Result<ExitCode> {
    let cells = if args.parts.contains(&Part::Sweep) {
        sweep_cells(args.quick)
    } else {
        Vec::new()
    };
    let frames: usize = cells.iter().map(|c| c.rolls).sum();
    let bar = progress(cells.len() as u64);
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
    // Sequences: marker 3 (as the sweep), and 3 crossing 4 (same cycled unit: only the
    // distinctive units tell them apart).
    let mut occlusion = Vec::new();
    if args.parts.contains(&Part::Occlusion) {
        let bench = benches.bench(ctwin_eval::Noise::Default, true)?;
        // CTWIN_EVAL_SEQUENCE=k runs occlusion sequence k alone.
        let only: Option<usize> = std::env::var("CTWIN_EVAL_SEQUENCE")
            .ok()
            .and_then(|v| v.parse().ok());
        for (k, spec) in occlusion_specs(args.quick).iter().enumerate() {
            if only.is_some_and(|o| o != k) {
                continue;
            }
            occlusion.push(run_occlusion(
                bench,
                spec,
                ctwin_eval::SWEEP_MARKER,
                args.seed.wrapping_mul(1000).wrapping_add(500 + k as u64),
            )?);
        }
    }
    let mut crossing = Vec::new();
    if args.parts.contains(&Part::Crossing) {
        let bench = benches.bench(ctwin_eval::Noise::Default, true)?;
        for (k, spec) in crossing_specs(args.quick).iter().enumerate() {
            crossing.push(run_crossing(
                bench,
                spec,
                [ctwin_eval::SWEEP_MARKER, 4],
                args.seed.wrapping_mul(1000).wrapping_add(900 + k as u64),
            )?);
        }
    }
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
        "# Tracker evaluation ({label}, seed {})\n\n{frames} frames, 1920×1080 stereo, distortion on.\n\nWorking range (30–120 mm, 30–90°, default noise, blur on): detected {found}/{in_range}, mean position error {mean_p:.3} mm, mean orientation error {mean_o:.3}° (goal ≤ 0.20 mm, ≤ 0.40°; the paper measured 0.65 mm / 1.05° on real images).\n\n{}{}{}",
        args.seed,
        if results.is_empty() {
            String::new()
        } else {
            markdown(&results)
        },
        if occlusion.is_empty() {
            String::new()
        } else {
            format!(
                "\n## Occluded while tracked (60 mm, 80°, default noise, blur on; {} clear frames, then the occluder fixed while the marker moves at ~2 mm/s and 15°/s)\n\nIdentifiable: at least four corners and one distinctive unit in view in each lens. Wrong: reported more than 2 mm or 7.5° off.\n\n{}",
                ctwin_eval::sequences::CLEAR_FRAMES,
                occlusion_markdown(&occlusion)
            )
        },
        if crossing.is_empty() {
            String::new()
        } else {
            format!(
                "\n## Two markers crossing (3 in front of 4: the same cycled unit)\n\n{}",
                crossing_markdown(&crossing)
            )
        }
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
            "occlusion": occlusion,
            "crossing": crossing,
        }))?,
    )?;
    println!("{md}");
    println!("wrote {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}
