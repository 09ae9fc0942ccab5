//! `ctwin run` on a suite file: each of its scenarios in turn, their table (Table I beside the
//! paper's, the suture's, the faults') and the suite's summary.

use crate::run_args::RunArgs;
use crate::single_run::run_one;
use ctwin_scenarios::scenario::load_scenario;
use ctwin_scenarios::summary::{ArmSummary, RunSummary, SettledStats};
use std::process::ExitCode;

/// A suite file: `name` and the scenario files it runs (relative to itself); with
/// `handoff_dwell_s`, each suture among them runs once at each of those hand-over dwells (s).
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Suite {
    name: String,
    runs: Vec<String>,
    #[serde(default)]
    handoff_dwell_s: Option<Vec<f64>>,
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
    summaries: &[RunSummary],
    label: &str,
) -> anyhow::Result<ExitCode> {
    let mut table = format!(
        "\n{} ({label})\n\n| run | load g | loop | ε_P mm | ε_R ° | vision mm | vision ° | frames/s |\n|---|---|---|---|---|---|---|---|\n",
        suite.name
    );
    for v in summaries {
        let Some(a) = v.first_arm() else { continue };
        let f = &a.following_error;
        table.push_str(&format!(
            "| {} | {:.0} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.3} | {:.2} | {:.1} |\n",
            v.scenario,
            a.load_g,
            if a.closed_loop { "closed" } else { "open" },
            f.position_mm.mean,
            f.position_mm.std,
            f.orientation_deg.mean,
            f.orientation_deg.std,
            a.vision_error.position_mm.mean,
            a.vision_error.orientation_deg.mean,
            v.frames_per_wall_second,
        ));
    }
    write_suite(out, suite, summaries, label, "suite.md", &table)
}

pub(crate) fn run_suite(args: &RunArgs, suite: &Suite) -> anyhow::Result<ExitCode> {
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
    if let Some(dwells) = &suite.handoff_dwell_s {
        if let Some(bad) = dwells
            .iter()
            .find(|d| !(d.is_finite() && (0.0..=60.0).contains(*d)))
        {
            eprintln!("error: handoff_dwell_s: {bad} s is not within 0–60 s");
            return Ok(ExitCode::from(2));
        }
        let mut swept = Vec::new();
        for s in &scenarios {
            if s.suture.is_none() {
                swept.push(s.clone());
                continue;
            }
            for d in dwells {
                let mut at = s.clone();
                if let Some(suture) = at.suture.as_mut() {
                    suture.plan.handoff_dwell = *d;
                }
                at.name = format!("{}-dwell-{d}s", s.name);
                swept.push(at);
            }
        }
        scenarios = swept;
    }
    // --law: on Table I the paper's rows keep the paper's law and its closed-loop runs go
    // again under the law named, beside them; on any other suite it is every run's law.
    let table_i = is_table_i(&scenarios);
    if let Some(law) = &args.law {
        let mut extra = Vec::new();
        for s in &mut scenarios {
            if !table_i {
                if let Err(why) = s.set_law(law) {
                    eprintln!("error: --law: {why}");
                    return Ok(ExitCode::from(2));
                }
            } else if law != "paper_pd" && s.arms.iter().all(|a| a.closed_loop && paper_law(a)) {
                let mut again = s.clone();
                if let Err(why) = again.set_law(law) {
                    eprintln!("error: --law: {why}");
                    return Ok(ExitCode::from(2));
                }
                again.name = format!("{}-{law}", s.name);
                extra.push(again);
            }
        }
        scenarios.extend(extra);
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
    if summaries.iter().any(|v| v.suture.is_some()) {
        return write_suture_table(&out, suite, &summaries, label);
    }
    if summaries.iter().any(|v| v.faults.is_some()) {
        return write_faults_table(&out, suite, &summaries, label);
    }
    // A run of the paper's kind: no occluder, the paper's control law.
    let paper_row = |v: &RunSummary| {
        v.occlusion.is_none()
            && v.single_arm
                .as_ref()
                .is_some_and(|a| a.controller.feed_forward == 0.0 && a.controller.law == "paper_pd")
    };
    // The same row under the other law, when it ran: `--law`'s, or the law of a closed-loop
    // run of the suite's own that is not the paper's (the demo's `tracking` cube).
    let suite_law = summaries.iter().find_map(|v| {
        let a = v.single_arm.as_ref()?;
        let law = a.controller.law.as_str();
        (a.closed_loop && v.occlusion.is_none() && law != "paper_pd").then_some(law)
    });
    let other_law = args
        .law
        .as_deref()
        .filter(|l| *l != "paper_pd")
        .or(suite_law);
    // The run of Table I's `row` (its loop and load) that `kind` accepts.
    let run_of = |row: &str, kind: &dyn Fn(&RunSummary) -> bool| {
        let (closed, grams) = (
            row.starts_with("CC"),
            if row.ends_with("120g") { 120.0 } else { 20.0 },
        );
        summaries.iter().find(|v| {
            v.single_arm
                .as_ref()
                .is_some_and(|a| a.closed_loop == closed && (a.load_g - grams).abs() < 1e-9)
                && kind(v)
        })
    };
    let ours_of = |row: &str| run_of(row, &paper_row);
    let theirs_of = |row: &str| {
        run_of(row, &|v: &RunSummary| {
            v.occlusion.is_none()
                && other_law
                    .is_some_and(|l| v.single_arm.as_ref().is_some_and(|a| a.controller.law == l))
        })
    };
    if PAPER_TABLE_I.iter().all(|row| ours_of(row.0).is_none()) {
        return write_runs_table(&out, suite, &summaries, label);
    }
    let mut table = match other_law {
        None => format!(
            "\nTable I, trajectory-following error ({label}; paper beside ctwin)\n\n| run | paper ε_P mm | ctwin ε_P mm | paper ε_R ° | ctwin ε_R ° |\n|---|---|---|---|---|\n"
        ),
        Some(law) => format!(
            "\nTable I, trajectory-following error ({label}; paper beside ctwin under the paper's law and under {law})\n\n| run | paper ε_P mm | ctwin paper_pd ε_P mm | ctwin {law} ε_P mm | paper ε_R ° | ctwin paper_pd ε_R ° | ctwin {law} ε_R ° | ctwin {law} ε_R max ° |\n|---|---|---|---|---|---|---|---|\n"
        ),
    };
    for (row, pp, ps, rp, rs) in PAPER_TABLE_I {
        let ours = ours_of(row);
        // A suite that holds only some of the table's rows (the demo's) shows those.
        if !table_i && ours.is_none() && theirs_of(row).is_none() {
            continue;
        }
        let cell = |v: Option<&RunSummary>, k: fn(&ArmSummary) -> SettledStats| {
            v.and_then(RunSummary::first_arm)
                .map_or("—".to_string(), |a| {
                    format!("{:.2} ± {:.2}", k(a).mean, k(a).std)
                })
        };
        // The default plant is identified from the paper's OC-120g means: that row is a fit,
        // the others are predictions.
        let mark = if row == FITTED_ROW { " (fitted)" } else { "" };
        if other_law.is_some() {
            // Open loop has no feedback law: its row is the same under either.
            let theirs = theirs_of(row);
            let worst = theirs
                .and_then(RunSummary::first_arm)
                .map_or("—".to_string(), |a| {
                    format!("{:.2}", a.following_error.orientation_deg.max)
                });
            table.push_str(&format!(
                "| {row}{mark} | {pp:.2} ± {ps:.2} | {} | {} | {rp:.2} ± {rs:.2} | {} | {} | {worst} |\n",
                cell(ours, position),
                cell(theirs, position),
                cell(ours, orientation),
                cell(theirs, orientation),
            ));
            continue;
        }
        table.push_str(&format!(
            "| {row}{mark} | {pp:.2} ± {ps:.2} | {} | {rp:.2} ± {rs:.2} | {} |\n",
            cell(ours, position),
            cell(ours, orientation)
        ));
    }
    // Table I holds every row; a partial suite notes the fit only where it shows that row.
    if ours_of(FITTED_ROW).is_some() {
        table.push_str(&format!(
        "\n{FITTED_ROW} (fitted): the default plant's segment stiffness and stem compliance are identified from this row's two means (sim/src/manipulator/params.rs); every other row is a prediction.\n"
    ));
    }
    for v in summaries.iter().filter(|v| !paper_row(v)) {
        let Some(a) = v.first_arm() else { continue };
        let mut what = Vec::new();
        if let Some(o) = &v.occlusion {
            what.push(format!("key over the marker {}–{} s", o.start_s, o.end_s));
        }
        let ff = v
            .single_arm
            .as_ref()
            .map_or(0.0, |a| a.controller.feed_forward);
        if ff > 0.0 {
            what.push(format!("feed-forward {ff}"));
        }
        if let Some(c) = v.single_arm.as_ref().map(|a| &a.controller)
            && c.law != "paper_pd"
        {
            what.push(format!("law {}", c.law));
        }
        let f = &a.following_error;
        table.push_str(&format!(
            "\n{} ({}): ε_P {:.2} ± {:.2} mm, ε_R {:.2} ± {:.2}°, {} switches, {} predicted frames\n",
            v.scenario,
            what.join(", "),
            f.position_mm.mean,
            f.position_mm.std,
            f.orientation_deg.mean,
            f.orientation_deg.std,
            a.modes.switches,
            a.modes.predicted_frames,
        ));
    }
    let vision: Vec<String> = summaries
        .iter()
        .filter_map(|v| v.first_arm().filter(|a| a.closed_loop).map(|a| (v, a)))
        .map(|(v, a)| {
            format!(
                "{} {:.3} mm / {:.2}°",
                v.scenario, a.vision_error.position_mm.mean, a.vision_error.orientation_deg.mean
            )
        })
        .collect();
    table.push_str(&format!(
        "\nVision error (tracker vs truth; paper 0.65 mm / 1.05°): {}\n",
        vision.join(", ")
    ));
    let fps: Vec<String> = summaries
        .iter()
        .map(|v| format!("{:.1}", v.frames_per_wall_second))
        .collect();
    table.push_str(&format!(
        "Frames per wall second: {} (goal 60)\n",
        fps.join(", ")
    ));
    write_suite(&out, suite, &summaries, label, "table1.md", &table)
}

/// A suite's `summary.json`: every run's summary.
#[derive(serde::Serialize)]
struct SuiteSummary<'a> {
    suite: &'a str,
    run: &'a str,
    runs: &'a [RunSummary],
}

/// A Table I cell's figures.
fn position(a: &ArmSummary) -> SettledStats {
    a.following_error.position_mm
}

/// See [`position`].
fn orientation(a: &ArmSummary) -> SettledStats {
    a.following_error.orientation_deg
}

/// Print a suite's `table` and write it (`table_file`) with the suite's `summary.json` into
/// `out`.
fn write_suite(
    out: &std::path::Path,
    suite: &Suite,
    summaries: &[RunSummary],
    label: &str,
    table_file: &str,
    table: &str,
) -> anyhow::Result<ExitCode> {
    println!("{table}");
    std::fs::create_dir_all(out)?;
    std::fs::write(out.join(table_file), table)?;
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&SuiteSummary {
            suite: &suite.name,
            run: label,
            runs: summaries,
        })?,
    )?;
    println!("wrote {}", out.display());
    Ok(ExitCode::SUCCESS)
}

/// The side-by-side table of a suite of suture runs (printed, and `suture.md` with the suite's
/// `summary.json`).
fn write_suture_table(
    out: &std::path::Path,
    suite: &Suite,
    summaries: &[RunSummary],
    label: &str,
) -> anyhow::Result<ExitCode> {
    let mut table = format!(
        "\nDual-arm grape suture ({label})\n\n| run | switch | dwell s | result | entry mm | exit mm | tear mm | peak hand-off N | rms hand-off N | time s | frames per wall s |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
    );
    for v in summaries {
        let Some(s) = &v.suture else { continue };
        let num = |x: Option<f64>, digits: usize| {
            x.map_or("—".to_string(), |x| format!("{x:.digits$}"))
        };
        let result = if s.success {
            "success".to_string()
        } else {
            s.reason.clone().unwrap_or_else(|| "failed".into())
        };
        table.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.1} |\n",
            v.scenario,
            if s.switch { "yes" } else { "no" },
            num(s.handoff_dwell_s, 1),
            result,
            num(s.entry_error_mm, 2),
            num(s.exit_error_mm, 2),
            num(Some(s.tissue_tear_mm), 3),
            num(s.handoff_peak_force_n, 3),
            num(s.handoff_rms_force_n, 3),
            num(s.completion_s, 1),
            v.frames_per_wall_second,
        ));
    }
    let mut runs = Vec::new();
    for v in summaries {
        if let Some(s) = &v.suture {
            runs.push(crate::plots::read_handoff(
                std::path::Path::new(&s.frames_csv),
                &v.scenario,
                s.switch,
            )?);
        }
    }
    std::fs::create_dir_all(out)?;
    match crate::plots::write_handoff_plot(out, &runs, &suite.name) {
        Ok(path) => println!("wrote {}", path.display()),
        Err(crate::plots::PlotError::Empty) => {}
        Err(e) => return Err(e.into()),
    }
    write_suite(out, suite, summaries, label, "suture.md", &table)
}

/// The table of a suite of fault runs: per fault, what happened, the worst error, the
/// longest recovery to closed loop and the limit violations (`faults.md`).
fn write_faults_table(
    out: &std::path::Path,
    suite: &Suite,
    summaries: &[RunSummary],
    label: &str,
) -> anyhow::Result<ExitCode> {
    let mut table = format!(
        "\n{} ({label})\n\n| run | injected | ε_P mean / worst mm | ε_R mean / worst ° | predicted / open-loop frames | longest recovery s | unrecovered | limit violations |\n|---|---|---|---|---|---|---|---|\n",
        suite.name
    );
    let mut violations = 0;
    for v in summaries {
        let (Some(fs), Some(a)) = (&v.faults, v.first_arm()) else {
            continue;
        };
        let f = &fs.counts;
        let mut what = Vec::new();
        for (n, label) in [
            (f.frames_dropped, "dropped"),
            (f.frames_late, "late"),
            (f.frames_late_missed_cycle, "missed cycle"),
            (f.frames_frozen, "frozen"),
            (f.frozen_frames_detected, "frozen detected"),
            (f.frames_rows_lost, "rows lost"),
            (f.frames_flashed, "flashed"),
            (f.offset_reads, "offset reads"),
            (f.servo_refused, "servo_jv refused"),
            (f.measured_timeouts, "measured_js timeouts"),
        ] {
            if n > 0 {
                what.push(format!("{n} {label}"));
            }
        }
        if f.drift_final_mm > 0.0 || f.drift_final_deg > 0.0 {
            what.push(format!(
                "drift {:.2} mm / {:.2}°",
                f.drift_final_mm, f.drift_final_deg
            ));
        }
        let v_all = f.rate_violations
            + f.acceleration_violations
            + f.joint_limit_violations
            + f.non_finite_commands;
        violations += v_all;
        table.push_str(&format!(
            "| {} | {} | {:.2} / {:.2} | {:.2} / {:.2} | {} / {} | {:.2} | {} | {} of {} commands |\n",
            v.scenario,
            if what.is_empty() { "—".to_string() } else { what.join(", ") },
            a.following_error.position_mm.mean,
            fs.worst_position_mm,
            a.following_error.orientation_deg.mean,
            fs.worst_rotation_deg,
            a.modes.predicted_frames,
            a.modes.open_loop_frames,
            f.worst_recovery_s,
            f.unrecovered,
            v_all,
            f.commands_checked,
        ));
    }
    table.push_str(&format!(
        "\nLimit violations over the suite: {violations} (rates, rate changes, joint limits, non-finite commands; must be 0).\n"
    ));
    write_suite(out, suite, summaries, label, "faults.md", &table)
}

/// The Table I row a scenario is a run of (`CC-120g`, …): one arm, no occluder, the paper's
/// law without feed-forward, 20 or 120 g.
fn paper_row_of(s: &ctwin_scenarios::scenario::Scenario) -> Option<&'static str> {
    let [arm] = s.arms.as_slice() else {
        return None;
    };
    if s.occlusion.is_some() || s.suture.is_some() || s.faults.any() || !paper_law(arm) {
        return None;
    }
    let grams = arm.load_kg * 1e3;
    PAPER_TABLE_I.iter().map(|r| r.0).find(|row| {
        let want = if row.ends_with("120g") { 120.0 } else { 20.0 };
        row.starts_with("CC") == arm.closed_loop && (grams - want).abs() < 1e-6
    })
}

/// The arm runs the paper's law of eq. (9) as the paper has it (no feed-forward).
fn paper_law(arm: &ctwin_scenarios::scenario::ArmScenario) -> bool {
    arm.controller.is_none()
        && arm.control.law == ctwin_controller::control::ControlLaw::PaperPd
        && arm.control.feed_forward == 0.0
}

/// Table I: a suite holding every row of the paper's table (a faults suite's runs are
/// closed-loop cubes too, but not the table).
fn is_table_i(scenarios: &[ctwin_scenarios::scenario::Scenario]) -> bool {
    PAPER_TABLE_I
        .iter()
        .all(|row| scenarios.iter().any(|s| paper_row_of(s) == Some(row.0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn suite_scenarios(file: &str) -> Vec<ctwin_scenarios::scenario::Scenario> {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/scenarios");
        let suite: Suite =
            toml::from_str(&std::fs::read_to_string(dir.join(file)).unwrap()).unwrap();
        suite
            .runs
            .iter()
            .map(|r| load_scenario(&dir.join(r)).unwrap())
            .collect()
    }

    #[test]
    fn only_the_table_i_suite_is_table_i() {
        let table = suite_scenarios("table1.toml");
        assert!(is_table_i(&table));
        let rows: Vec<_> = table.iter().filter_map(paper_row_of).collect();
        assert_eq!(rows, ["OC-20g", "CC-20g", "OC-120g", "CC-120g"]);
        // The faults suite's runs are 120 g closed-loop cubes, each with a fault: not rows.
        let faults = suite_scenarios("faults-suite.toml");
        assert!(faults.iter().all(|s| paper_row_of(s).is_none()));
        assert!(!is_table_i(&faults));
        assert!(!is_table_i(&suite_scenarios("suture-suite.toml")));
    }
}
