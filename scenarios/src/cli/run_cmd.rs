//! `ctwin run`: one closed-loop (or open-loop) scenario on the twin, with its summary.

use crate::runner::robot::{RobotTarget, TruthSource, is_no_robot, run_robot};
use crate::runner::scenario::load_scenario;
use crate::runner::{
    ArmRecord, Recording, following_error, following_error_max, run_with, vision_error,
    vision_error_max,
};
use clap::Args;
use ctwin_controller::control::Mode;
use ctwin_controller::tracker::LossReason;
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
    /// Run the identical control cycle on a robot process over Zenoh at this endpoint
    /// (`tcp/127.0.0.1:7447`, e.g. a `ctwin serve` of the same scenario) instead of the
    /// in-process twin. No robot there, or a robot lost mid-run, exits with 3.
    #[arg(long, value_name = "ENDPOINT")]
    pub robot: Option<String>,
    /// The robot's ROS namespace (with `--robot`).
    #[arg(long, default_value = crate::cli::serve_cmd::DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// The ROS domain (with `--robot`).
    #[arg(long, default_value_t = 0)]
    pub domain: u32,
}

/// Exit status of a run whose robot was not found or was lost.
pub const EXIT_ROBOT: u8 = 3;

/// A suite file: `name` and the scenario files it runs (relative to itself).
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Suite {
    name: String,
    runs: Vec<String>,
}

/// The paper's Table I: (row, mean ε_P mm, σ mm, mean ε_R deg, σ deg).
const PAPER_TABLE_I: [(&str, f64, f64, f64, f64); 4] = [
    ("OC-20g", 7.58, 3.27, 5.36, 2.28),
    ("CC-20g", 0.73, 0.38, 1.30, 0.83),
    ("OC-120g", 14.81, 5.21, 7.48, 2.59),
    ("CC-120g", 0.78, 0.41, 1.46, 0.93),
];

/// The Table I row the default plant is identified from.
const FITTED_ROW: &str = "OC-120g";

/// A suite that is not Table I: one line per run (load, mode, errors, frame rate).
fn write_runs_table(
    out: &std::path::Path,
    suite: &Suite,
    summaries: &[serde_json::Value],
    label: &str,
) -> anyhow::Result<ExitCode> {
    let mut table = format!(
        "\n{} ({label})\n\n| run | load g | loop | ε_P mm | ε_R ° | vision mm | vision ° | frames/s |\n|---|---|---|---|---|---|---|---|\n",
        suite.name
    );
    for v in summaries {
        let num = |a: &str, b: &str, c: &str| v[a][b][c].as_f64().unwrap_or(f64::NAN);
        table.push_str(&format!(
            "| {} | {:.0} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.3} | {:.2} | {:.1} |\n",
            v["scenario"].as_str().unwrap_or("?"),
            v["load_g"].as_f64().unwrap_or(f64::NAN),
            if v["closed_loop"] == true {
                "closed"
            } else {
                "open"
            },
            num("following_error", "position_mm", "mean"),
            num("following_error", "position_mm", "std"),
            num("following_error", "orientation_deg", "mean"),
            num("following_error", "orientation_deg", "std"),
            num("vision_error", "position_mm", "mean"),
            num("vision_error", "orientation_deg", "mean"),
            v["frames_per_wall_second"].as_f64().unwrap_or(f64::NAN),
        ));
    }
    write_suite(out, suite, summaries, label, "suite.md", &table)
}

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
    let scenario = match load_scenario(&args.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    if args.robot.is_some() && scenario.suture.is_some() {
        eprintln!(
            "error: {}: the suture runs in process only for now (its needle, grasps and grape live in the twin's task world)",
            args.scenario.display()
        );
        return Ok(ExitCode::from(2));
    }
    let robot = args.robot.as_ref().map(|endpoint| RobotTarget {
        endpoint: endpoint.clone(),
        namespace: args.namespace.clone(),
        domain: args.domain,
    });
    match run_one_on(&scenario, args.fast, &args.out, robot.as_ref()) {
        Ok((_, None)) => Ok(ExitCode::SUCCESS),
        Ok((_, Some(why))) => {
            eprintln!("error: robot lost: {why} (the outputs hold the run up to there)");
            Ok(ExitCode::from(EXIT_ROBOT))
        }
        Err(e) if is_no_robot(&e) => {
            eprintln!("error: {e}");
            Ok(ExitCode::from(EXIT_ROBOT))
        }
        Err(e) => Err(e),
    }
}

fn run_suite(args: &RunArgs, suite: &Suite) -> anyhow::Result<ExitCode> {
    let base = args.scenario.parent().unwrap_or(std::path::Path::new("."));
    let mut scenarios = Vec::new();
    for r in &suite.runs {
        match load_scenario(&base.join(r)) {
            Ok(s) => scenarios.push(s),
            Err(e) => {
                eprintln!("error: {e}");
                return Ok(ExitCode::from(2));
            }
        }
    }
    let out = args.out.join(&suite.name);
    let mut summaries = Vec::new();
    for s in &scenarios {
        summaries.push(run_one(s, args.fast, &out)?);
    }
    let label = if args.fast {
        "FAST (CI-sized) runs"
    } else {
        "full runs"
    };
    if summaries.iter().any(|v| !v["suture"].is_null()) {
        return write_suture_table(&out, suite, &summaries, label);
    }
    if summaries.iter().any(|v| !v["faults"].is_null()) {
        return write_faults_table(&out, suite, &summaries, label);
    }
    // A run of the paper's kind: no occluder, the paper's control law.
    let paper_row = |v: &serde_json::Value| {
        v["occlusion"].is_null() && v["controller"]["feed_forward"].as_f64() == Some(0.0)
    };
    let ours_of = |row: &str| {
        let (closed, grams) = (
            row.starts_with("CC"),
            if row.ends_with("120g") { 120.0 } else { 20.0 },
        );
        summaries.iter().find(|v| {
            v["closed_loop"] == closed
                && (v["load_g"].as_f64().unwrap_or(-1.0) - grams).abs() < 1e-9
                && paper_row(v)
        })
    };
    if PAPER_TABLE_I.iter().all(|row| ours_of(row.0).is_none()) {
        return write_runs_table(&out, suite, &summaries, label);
    }
    let mut table = format!(
        "\nTable I, trajectory-following error ({label}; paper beside ctwin)\n\n| run | paper ε_P mm | ctwin ε_P mm | paper ε_R ° | ctwin ε_R ° |\n|---|---|---|---|---|\n"
    );
    for (row, pp, ps, rp, rs) in PAPER_TABLE_I {
        let ours = ours_of(row);
        let cell = |v: Option<&serde_json::Value>, k: &str| {
            v.map_or("—".to_string(), |v| {
                format!(
                    "{:.2} ± {:.2}",
                    v["following_error"][k]["mean"].as_f64().unwrap_or(f64::NAN),
                    v["following_error"][k]["std"].as_f64().unwrap_or(f64::NAN)
                )
            })
        };
        // The default plant is identified from the paper's OC-120g means: that row is a fit,
        // the others are predictions.
        let mark = if row == FITTED_ROW { " (fitted)" } else { "" };
        table.push_str(&format!(
            "| {row}{mark} | {pp:.2} ± {ps:.2} | {} | {rp:.2} ± {rs:.2} | {} |\n",
            cell(ours, "position_mm"),
            cell(ours, "orientation_deg")
        ));
    }
    table.push_str(&format!(
        "\n{FITTED_ROW} (fitted): the default plant's segment stiffness and stem compliance are identified from this row's two means (sim/src/manipulator/params.rs); every other row is a prediction.\n"
    ));
    for v in summaries.iter().filter(|v| !paper_row(v)) {
        let mut what = Vec::new();
        if !v["occlusion"].is_null() {
            what.push(format!(
                "key over the marker {}–{} s",
                v["occlusion"]["start_s"], v["occlusion"]["end_s"]
            ));
        }
        let ff = v["controller"]["feed_forward"].as_f64().unwrap_or(0.0);
        if ff > 0.0 {
            what.push(format!("feed-forward {ff}"));
        }
        let num = |a: &str, b: &str, c: &str| v[a][b][c].as_f64().unwrap_or(f64::NAN);
        table.push_str(&format!(
            "\n{} ({}): ε_P {:.2} ± {:.2} mm, ε_R {:.2} ± {:.2}°, {} switches, {} predicted frames\n",
            v["scenario"].as_str().unwrap_or("?"),
            what.join(", "),
            num("following_error", "position_mm", "mean"),
            num("following_error", "position_mm", "std"),
            num("following_error", "orientation_deg", "mean"),
            num("following_error", "orientation_deg", "std"),
            v["modes"]["switches"],
            v["modes"]["predicted_frames"],
        ));
    }
    let vision: Vec<String> = summaries
        .iter()
        .filter(|v| v["closed_loop"] == true)
        .map(|v| {
            format!(
                "{} {:.3} mm / {:.2}°",
                v["scenario"].as_str().unwrap_or("?"),
                v["vision_error"]["position_mm"]["mean"]
                    .as_f64()
                    .unwrap_or(f64::NAN),
                v["vision_error"]["orientation_deg"]["mean"]
                    .as_f64()
                    .unwrap_or(f64::NAN)
            )
        })
        .collect();
    table.push_str(&format!(
        "\nVision error (tracker vs truth; paper 0.65 mm / 1.05°): {}\n",
        vision.join(", ")
    ));
    let fps: Vec<String> = summaries
        .iter()
        .map(|v| {
            format!(
                "{:.1}",
                v["frames_per_wall_second"].as_f64().unwrap_or(f64::NAN)
            )
        })
        .collect();
    table.push_str(&format!(
        "Frames per wall second: {} (goal 60)\n",
        fps.join(", ")
    ));
    write_suite(&out, suite, &summaries, label, "table1.md", &table)
}

/// Print a suite's `table` and write it (`table_file`) with the suite's `summary.json` into
/// `out`.
fn write_suite(
    out: &std::path::Path,
    suite: &Suite,
    summaries: &[serde_json::Value],
    label: &str,
    table_file: &str,
    table: &str,
) -> anyhow::Result<ExitCode> {
    println!("{table}");
    std::fs::create_dir_all(out)?;
    std::fs::write(out.join(table_file), table)?;
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(
            &json!({ "suite": suite.name, "run": label, "runs": summaries }),
        )?,
    )?;
    println!("wrote {}", out.display());
    Ok(ExitCode::SUCCESS)
}

/// One arm's figures in the summary's shapes (`following_error`, `vision_error`, `modes`).
fn arm_summary(arm: &ArmRecord, settle: usize) -> (serde_json::Value, ArmFigures) {
    let samples = &arm.samples;
    let settle = settle.min(samples.len().saturating_sub(1));
    let (p, r) = following_error(&samples[settle..]);
    let (vp, vr) = vision_error(samples);
    let vmax = vision_error_max(samples);
    let lost: Vec<(f64, LossReason)> = samples
        .iter()
        .filter_map(|s| s.loss.map(|r| (s.time, r)))
        .collect();
    let by_reason: Vec<(LossReason, usize)> = LossReason::ALL
        .iter()
        .map(|r| (*r, lost.iter().filter(|(_, l)| l == r).count()))
        .filter(|(_, n)| *n > 0)
        .collect();
    let count = |m: Mode| samples.iter().filter(|s| s.mode == m).count();
    let switches = arm.events.iter().filter(|e| e.from != e.to).count();
    let rejected = arm.events.len() - switches;
    let seen = samples.iter().filter(|s| s.vision.is_some()).count();
    let value = json!({
        "name": arm.name,
        "following_error": {
            "position_mm": { "mean": p[0] * 1e3, "std": p[1] * 1e3 },
            "orientation_deg": { "mean": r[0].to_degrees(), "std": r[1].to_degrees() },
        },
        "vision_error": {
            "position_mm": { "mean": vp[0] * 1e3, "std": vp[1] * 1e3, "max": vmax[0] * 1e3 },
            "orientation_deg": {
                "mean": vr[0].to_degrees(),
                "std": vr[1].to_degrees(),
                "max": vmax[1].to_degrees(),
            },
            "frames_with_vision": seen,
        },
        // Every frame the tracker did not report the marker, with the stage that gave up.
        "tracker_losses": {
            "frames": lost.len(),
            "by_reason": by_reason
                .iter()
                .map(|(r, n)| (r.name().to_string(), json!(n)))
                .collect::<serde_json::Map<_, _>>(),
            "per_frame": lost
                .iter()
                .map(|(t, r)| json!({ "time_s": t, "reason": r.name() }))
                .collect::<Vec<_>>(),
        },
        "modes": {
            "closed_loop_frames": count(Mode::ClosedLoop),
            "predicted_frames": count(Mode::Predicted),
            "open_loop_frames": count(Mode::OpenLoop),
            "switches": switches,
            "rejected_measurements": rejected,
        },
    });
    let figures = ArmFigures {
        following: (p, r),
        vision: (vp, vr),
        vision_max: vmax,
        losses: by_reason,
        seen,
        modes: [
            count(Mode::ClosedLoop),
            count(Mode::Predicted),
            count(Mode::OpenLoop),
        ],
        switches,
        rejected,
    };
    (value, figures)
}

/// The side-by-side table of a suite of suture runs (printed, and `suture.md` with the suite's
/// `summary.json`).
fn write_suture_table(
    out: &std::path::Path,
    suite: &Suite,
    summaries: &[serde_json::Value],
    label: &str,
) -> anyhow::Result<ExitCode> {
    let mut table = format!(
        "\nDual-arm grape suture ({label})\n\n| run | switch | result | entry mm | exit mm | tear mm | peak hand-off N | time s | frames per wall s |\n|---|---|---|---|---|---|---|---|---|\n"
    );
    for v in summaries {
        let s = &v["suture"];
        let num = |k: &str, digits: usize| {
            s[k].as_f64()
                .map_or("—".to_string(), |x| format!("{x:.digits$}"))
        };
        let result = if s["success"] == true {
            "success".to_string()
        } else {
            s["reason"].as_str().unwrap_or("failed").to_string()
        };
        table.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.1} |\n",
            v["scenario"].as_str().unwrap_or("?"),
            if s["switch"] == true { "yes" } else { "no" },
            result,
            num("entry_error_mm", 2),
            num("exit_error_mm", 2),
            num("tissue_tear_mm", 3),
            num("handoff_peak_force_n", 3),
            num("completion_s", 1),
            v["frames_per_wall_second"].as_f64().unwrap_or(f64::NAN),
        ));
    }
    write_suite(out, suite, summaries, label, "suture.md", &table)
}

/// The table of a suite of fault runs: per fault, what happened, the worst error, the
/// longest recovery to closed loop and the limit violations (`faults.md`).
fn write_faults_table(
    out: &std::path::Path,
    suite: &Suite,
    summaries: &[serde_json::Value],
    label: &str,
) -> anyhow::Result<ExitCode> {
    let mut table = format!(
        "\n{} ({label})\n\n| run | injected | ε_P mean / worst mm | ε_R mean / worst ° | predicted / open-loop frames | longest recovery s | unrecovered | limit violations |\n|---|---|---|---|---|---|---|---|\n",
        suite.name
    );
    let mut violations = 0;
    for v in summaries {
        let f = &v["faults"];
        let n = |k: &str| f[k].as_u64().unwrap_or(0);
        let x = |k: &str| f[k].as_f64().unwrap_or(f64::NAN);
        let mut what = Vec::new();
        for (k, label) in [
            ("frames_dropped", "dropped"),
            ("frames_late", "late"),
            ("frames_late_missed_cycle", "missed cycle"),
            ("frames_frozen", "frozen"),
            ("frozen_frames_detected", "frozen detected"),
            ("frames_rows_lost", "rows lost"),
            ("frames_flashed", "flashed"),
            ("offset_reads", "offset reads"),
            ("servo_refused", "servo_jv refused"),
            ("measured_timeouts", "measured_js timeouts"),
        ] {
            if n(k) > 0 {
                what.push(format!("{} {label}", n(k)));
            }
        }
        if x("drift_final_mm") > 0.0 || x("drift_final_deg") > 0.0 {
            what.push(format!(
                "drift {:.2} mm / {:.2}°",
                x("drift_final_mm"),
                x("drift_final_deg")
            ));
        }
        let v_all = n("rate_violations")
            + n("acceleration_violations")
            + n("joint_limit_violations")
            + n("non_finite_commands");
        violations += v_all;
        let num = |a: &str, b: &str, c: &str| v[a][b][c].as_f64().unwrap_or(f64::NAN);
        table.push_str(&format!(
            "| {} | {} | {:.2} / {:.2} | {:.2} / {:.2} | {} / {} | {:.2} | {} | {} of {} commands |\n",
            v["scenario"].as_str().unwrap_or("?"),
            if what.is_empty() { "—".to_string() } else { what.join(", ") },
            num("following_error", "position_mm", "mean"),
            x("worst_position_mm"),
            num("following_error", "orientation_deg", "mean"),
            x("worst_rotation_deg"),
            v["modes"]["predicted_frames"],
            v["modes"]["open_loop_frames"],
            x("worst_recovery_s"),
            n("unrecovered"),
            v_all,
            n("commands_checked"),
        ));
    }
    table.push_str(&format!(
        "\nLimit violations over the suite: {violations} (rates, rate changes, joint limits, non-finite commands; must be 0).\n"
    ));
    write_suite(out, suite, summaries, label, "faults.md", &table)
}

/// `summary.json`'s `suture`.
fn suture_summary(
    o: &crate::runner::suture::SutureOutcome,
    scenario: &crate::runner::scenario::Scenario,
) -> serde_json::Value {
    let mut v = serde_json::to_value(o).unwrap_or(serde_json::Value::Null);
    v["reason"] = o
        .reason
        .map_or(serde_json::Value::Null, |r| json!(failure_text(&r)));
    v["reason_detail"] = json!(o.reason);
    v["switch"] = json!(scenario.suture.as_ref().is_some_and(|s| s.switch));
    v
}

/// A failure in words.
fn failure_text(f: &ctwin_controller::task::SutureFailure) -> String {
    use ctwin_controller::task::SutureFailure as F;
    match f {
        F::MissedGrasp { arm } => format!("missed grasp (arm {})", arm + 1),
        F::Dropped { arm } => format!("dropped (arm {} lost the needle)", arm + 1),
        F::EntryBeyondTolerance { error } => {
            format!("entry beyond tolerance ({:.2} mm)", error * 1e3)
        }
        F::Timeout { phase } => format!("timeout in {phase:?}"),
        F::NoTipPose { arm } => format!("no tip pose (arm {})", arm + 1),
    }
}

/// One line of a suture's figures.
fn suture_line(o: &crate::runner::suture::SutureOutcome) -> String {
    let mm = |v: Option<f64>| v.map_or("—".into(), |v| format!("{v:.2} mm"));
    format!(
        "{}; entry {}, exit {}, tear {:.3} mm, peak hand-off force {}, {}, {} drops",
        if o.success {
            "success".to_string()
        } else {
            format!(
                "FAILED: {}",
                o.reason.as_ref().map_or("?".into(), failure_text)
            )
        },
        mm(o.entry_error_mm),
        mm(o.exit_error_mm),
        o.tissue_tear_mm,
        o.handoff_peak_force_n
            .map_or("—".into(), |f| format!("{f:.3} N")),
        o.completion_s
            .map_or("not completed".into(), |t| format!("done in {t:.1} s")),
        o.drops
    )
}

/// What the printed summary needs of one arm.
struct ArmFigures {
    following: ([f64; 2], [f64; 2]),
    vision: ([f64; 2], [f64; 2]),
    vision_max: [f64; 2],
    losses: Vec<(LossReason, usize)>,
    seen: usize,
    modes: [usize; 3],
    switches: usize,
    rejected: usize,
}

/// Run one scenario in process, print its summary and write `OUT/NAME/summary.json`; returns
/// the summary.
fn run_one(
    scenario: &crate::runner::scenario::Scenario,
    fast: bool,
    out: &std::path::Path,
) -> anyhow::Result<serde_json::Value> {
    Ok(run_one_on(scenario, fast, out, None)?.0)
}

/// Run one scenario in process, or on `robot` over the transport; print its summary and write
/// `OUT/NAME/summary.json` (also when the robot was lost mid-run: then with what came, and why
/// it ended). Returns the summary and, when the robot was lost, why.
fn run_one_on(
    scenario: &crate::runner::scenario::Scenario,
    fast: bool,
    out: &std::path::Path,
    robot: Option<&RobotTarget>,
) -> anyhow::Result<(serde_json::Value, Option<String>)> {
    let dir = out.join(&scenario.name);
    std::fs::create_dir_all(&dir)?;
    let mcap = dir.join("run.mcap");
    if mcap.exists() {
        std::fs::remove_file(&mcap)?;
    }
    let record_to = scenario.output.mcap.then(|| Recording {
        path: mcap.clone(),
        images: scenario.output.images,
        scenario: scenario.name.clone(),
    });
    let spec = scenario.loop_spec(fast, record_to);
    let frames = spec.frames();
    let bar = if std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(frames as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} frames, ETA {eta} {msg}")
            .expect("valid template"),
    );
    let mut progress = |_, samples: &[crate::runner::Sample]| {
        let msg: Vec<String> = samples
            .iter()
            .map(|s| format!("ε_P {:.2} mm ({:?})", s.following_gap().0 * 1e3, s.mode))
            .collect();
        bar.set_message(msg.join(", "));
        bar.inc(1);
    };
    let (record, link, lost) = match robot {
        None => (run_with(&spec, &mut progress)?, None, None),
        Some(target) => {
            let run = run_robot(&spec, target, &mut progress)?;
            (run.record, Some(run.link), run.lost)
        }
    };
    bar.finish_and_clear();
    let label = if fast {
        "FAST (CI-sized) run"
    } else {
        "full run"
    };
    // Following errors over the path proper (after the settling hold); vision errors over
    // every frame with vision.
    let settle = scenario.settle_frames();
    let per_arm: Vec<(serde_json::Value, ArmFigures)> =
        record.arms.iter().map(|a| arm_summary(a, settle)).collect();
    let plots = if scenario.output.plots {
        let title = format!("{} ({label})", scenario.name);
        let mut plots = crate::runner::plots::write_plots(&dir, &record.arms, &title)?;
        if let Some(s) = &record.suture {
            plots.push(crate::runner::plots::write_suture_plot(
                &dir,
                &record.arms,
                &s.frames,
                &title,
            )?);
        }
        plots
    } else {
        Vec::new()
    };
    let mcap_written = scenario.output.mcap.then(|| mcap.display().to_string());
    let st = &record.stages;
    let pixels = record
        .samples()
        .iter()
        .map(|s| s.pixels as f64)
        .sum::<f64>()
        / record.samples().len().max(1) as f64;
    let mut summary = json!({
        "scenario": scenario.name,
        "run": label,
        "frames": frames,
        "frame_rate_hz": 1.0 / scenario.dt,
        "render": {
            "supersampling": scenario.render.supersampling,
            "msaa_samples": scenario.render.msaa_samples,
        },
        "occlusion": scenario.occlusion.map(|o| json!({
            "arm": scenario.arms[o.arm].name,
            "start_s": o.start,
            "end_s": o.end,
        })),
        "settling_frames_excluded": settle,
        "arms": per_arm.iter().zip(&scenario.arms).map(|((v, _), a)| {
            let mut v = v.clone();
            v["marker_id"] = json!(a.marker_id);
            v["load_g"] = json!(a.load_kg * 1e3);
            v["closed_loop"] = json!(a.closed_loop);
            v
        }).collect::<Vec<_>>(),
        "frames_missing": record.counters.missing_frames,
        "frames_stale": record.counters.stale_frames,
        "mcap": mcap_written,
        "plots": plots.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "wall_s_per_frame": record.wall_per_frame,
        "frames_per_wall_second": 1.0 / record.wall_per_frame,
        "wall_ms_per_frame_by_stage": {
            "scene": st.scene * 1e3,
            "render": st.render * 1e3,
            "track": st.track * 1e3,
            "control": st.control * 1e3,
            "record": st.record * 1e3,
            "sim": st.sim * 1e3,
        },
        // Inside `track`: the follow, then per lens (at the same time) the search's corner
        // maps and detection, then the fusion.
        "tracker_ms_per_frame": {
            "follow": st.tracker.follow * 1e3,
            "followed_share": st.tracker.followed_share,
            "corner_maps": st.tracker.corner_maps.map(|t| t * 1e3),
            "detect": st.tracker.detect.map(|t| t * 1e3),
            "fuse": st.tracker.fuse * 1e3,
        },
        "mean_pixels_rendered_per_frame": pixels,
    });
    if !scenario.multi_arm {
        // The single-arm form keeps its arm's figures at the top level.
        let arm = &scenario.arms[0];
        let (v, _) = &per_arm[0];
        let fields = [
            ("load_g", json!(arm.load_kg * 1e3)),
            ("closed_loop", json!(arm.closed_loop)),
            ("mismatch", json!(arm.has_mismatch())),
            ("marker_id", json!(arm.marker_id)),
            (
                "controller",
                json!({
                    "vision_timeout_s": arm.control.vision_timeout,
                    "feed_forward": arm.control.feed_forward,
                }),
            ),
            (
                "operation_transitions",
                json!(
                    arm.operation_transitions
                        .iter()
                        .map(|(a, b)| json!({ "start_s": a, "end_s": b }))
                        .collect::<Vec<_>>()
                ),
            ),
            ("following_error", v["following_error"].clone()),
            ("vision_error", v["vision_error"].clone()),
            ("tracker_losses", v["tracker_losses"].clone()),
            ("modes", v["modes"].clone()),
            ("events", json!(record.arms[0].events)),
        ];
        for (k, value) in fields {
            summary[k] = value;
        }
    }
    if let Some(f) = &record.faults {
        summary["faults"] = json!(f);
        let worst = record
            .arms
            .iter()
            .map(|a| {
                following_error_max(&a.samples[settle.min(a.samples.len().saturating_sub(1))..])
            })
            .fold([0.0f64; 2], |w, [p, r]| [w[0].max(p), w[1].max(r)]);
        summary["faults"]["worst_position_mm"] = json!(worst[0] * 1e3);
        summary["faults"]["worst_rotation_deg"] = json!(worst[1].to_degrees());
    }
    if let Some(link) = &link {
        summary["robot"] = json!(link);
        summary["robot"]["lost"] = json!(lost);
    }
    if let Some(s) = &record.suture {
        summary["suture"] = suture_summary(&s.outcome, scenario);
        let csv = dir.join("suture.csv");
        std::fs::write(&csv, crate::runner::suture::frames_csv(&s.frames))?;
        summary["suture"]["frames_csv"] = json!(csv.display().to_string());
    }
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    println!(
        "{} ({label}, {} frames at {:.0} Hz{})",
        scenario.name,
        record.samples().len(),
        1.0 / scenario.dt,
        link.as_ref().map_or(String::new(), |l| format!(
            ", on the robot at {} {}, truth from {}",
            l.endpoint,
            l.namespace,
            match l.truth_source {
                TruthSource::Twin => "the twin's topic",
                TruthSource::Vision => "vision (no ground truth)",
            }
        ))
    );
    if let Some(s) = &record.suture {
        println!("  suture: {}", suture_line(&s.outcome));
    }
    if let Some(f) = &record.faults {
        println!(
            "  faults: {} dropped, {} late ({} missed their cycle), {} frozen ({} detected), {} rows lost, {} flashed, {} offset reads, {} servo_jv refused, {} measured_js timeouts, drift {:.2} mm / {:.2}°",
            f.frames_dropped,
            f.frames_late,
            f.frames_late_missed_cycle,
            f.frames_frozen,
            f.frozen_frames_detected,
            f.frames_rows_lost,
            f.frames_flashed,
            f.offset_reads,
            f.servo_refused,
            f.measured_timeouts,
            f.drift_final_mm,
            f.drift_final_deg
        );
        println!(
            "  limits over {} commands: {} rate, {} rate-change, {} joint-limit, {} non-finite violations; {} recoveries to closed loop (longest {:.2} s), {} unrecovered",
            f.commands_checked,
            f.rate_violations,
            f.acceleration_violations,
            f.joint_limit_violations,
            f.non_finite_commands,
            f.recoveries,
            f.worst_recovery_s,
            f.unrecovered
        );
    }
    for ((_, f), arm) in per_arm.iter().zip(&scenario.arms) {
        let ((p, r), (vp, vr)) = (f.following, f.vision);
        let who = if scenario.multi_arm {
            format!("  [{}] ", arm.name)
        } else {
            "  ".to_string()
        };
        println!(
            "{who}following error ε_P {:.3} ± {:.3} mm, ε_R {:.3} ± {:.3}°",
            p[0] * 1e3,
            p[1] * 1e3,
            r[0].to_degrees(),
            r[1].to_degrees()
        );
        println!(
            "{who}vision error {:.3} ± {:.3} mm (max {:.3}), {:.3} ± {:.3}° (max {:.2}) over {} frames",
            vp[0] * 1e3,
            vp[1] * 1e3,
            f.vision_max[0] * 1e3,
            vr[0].to_degrees(),
            vr[1].to_degrees(),
            f.vision_max[1].to_degrees(),
            f.seen
        );
        let lost: usize = f.losses.iter().map(|(_, n)| n).sum();
        let reasons: Vec<String> = f
            .losses
            .iter()
            .map(|(r, n)| format!("{} {n}", r.name()))
            .collect();
        println!(
            "{who}tracker: {lost} frames without the marker{}",
            if reasons.is_empty() {
                String::new()
            } else {
                format!(" ({})", reasons.join(", "))
            }
        );
        println!(
            "{who}modes: {} closed-loop, {} predicted, {} open-loop frames; {} switches, {} rejected measurements",
            f.modes[0], f.modes[1], f.modes[2], f.switches, f.rejected
        );
    }
    println!(
        "  {:.1} frames per wall second ({:.0} ms per frame: render {:.0}, track {:.1}, sim {:.1}, record {:.1}, scene {:.1}, control {:.2})",
        1.0 / record.wall_per_frame,
        record.wall_per_frame * 1e3,
        st.render * 1e3,
        st.track * 1e3,
        st.sim * 1e3,
        st.record * 1e3,
        st.scene * 1e3,
        st.control * 1e3,
    );
    let mut written = vec![dir.join("summary.json").display().to_string()];
    written.extend(mcap_written);
    written.extend(plots.iter().map(|p| p.display().to_string()));
    if let Some(l) = &link {
        println!(
            "  transport: {} frames, {:.0} bytes of image and camera info per frame, {} payloads dropped, first frame after {:.2} s",
            l.frames, l.frame_bytes_per_frame, l.dropped, l.first_frame_s
        );
    }
    println!("  wrote {}", written.join(", "));
    Ok((summary, lost))
}
