//! One scenario of `ctwin run`, in process or on a robot over the transport: its run, its
//! summary on the terminal and in `summary.json`, its MCAP and plots.

use crate::run_summary::{RunFigures, arm_summary, print_run, run_summary};
use ctwin_scenarios::record::{LoopRecord, Sample};
use ctwin_scenarios::runner::robot::{LinkFigures, RobotTarget, run_robot};
use ctwin_scenarios::runner::run_with;
use ctwin_scenarios::scenario::Scenario;
use ctwin_scenarios::spec::{LoopSpec, Recording};
use ctwin_scenarios::summary::RunSummary;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Run one scenario in process, print its summary and write `OUT/NAME/summary.json`; returns
/// the summary.
pub(crate) fn run_one(
    scenario: &ctwin_scenarios::scenario::Scenario,
    fast: bool,
    out: &std::path::Path,
) -> anyhow::Result<RunSummary> {
    Ok(run_one_on(scenario, fast, out, None)?.0)
}

/// Run one scenario in process, or on `robot` over the transport; print its summary and write
/// `OUT/NAME/summary.json` (also when the robot was lost mid-run: then with what came, and why
/// it ended). Returns the summary and, when the robot was lost, why.
pub(crate) fn run_one_on(
    scenario: &Scenario,
    fast: bool,
    out: &Path,
    robot: Option<&RobotTarget>,
) -> anyhow::Result<(RunSummary, Option<String>)> {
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
    let (record, link, lost) = execute(&spec, robot)?;
    let label = if fast {
        "FAST (CI-sized) run"
    } else {
        "full run"
    };
    // Following errors over the path proper (after the settling hold); vision errors over
    // every frame with vision.
    let settle = scenario.settle_frames();
    // A free-running robot's frames come at its camera's rate, not the path's: the settling
    // hold is then the samples of its first seconds.
    let settle = match &link {
        Some(l) if l.free_running => {
            let hold_s = settle as f64 * spec.dt - 1e-9;
            record.arms.first().map_or(0, |a| {
                let t0 = a.samples.first().map_or(0.0, |s| s.time);
                a.samples
                    .iter()
                    .take_while(|s| s.time - t0 < hold_s)
                    .count()
            })
        }
        _ => settle,
    };
    let per_arm: Vec<_> = record
        .arms
        .iter()
        .zip(&scenario.arms)
        .map(|(a, setup)| arm_summary(a, setup, settle))
        .collect();
    let plots = write_plots(scenario, &record, &dir, label)?;
    let run = RunFigures {
        scenario,
        record: &record,
        per_arm: &per_arm,
        label,
        frames: spec.frames(),
        settle,
        link: link.as_ref(),
        lost: lost.as_deref(),
    };
    let mcap_written = scenario.output.mcap.then(|| mcap.display().to_string());
    let summary = run_summary(&run, &dir, mcap_written.as_deref(), &plots)?;
    summary.write(&dir.join("summary.json"))?;
    print_run(&run);
    for (a, _) in &per_arm {
        if !a.convergence.converged {
            println!(
                "  NOT CONVERGED ({}): {}",
                a.name,
                a.convergence.reasons.join("; ")
            );
        }
    }
    if let Some(t) = record.camera_timing {
        println!(
            "  camera as measured: {:.1} Hz, {:.0} ms latency (+{:.0} ms jitter); {} frames too old to judge",
            t.rate_hz(),
            t.latency * 1e3,
            t.jitter * 1e3,
            record.counters.too_old_frames
        );
    }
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

/// Run `spec` in process, or on `robot`, with a progress bar on a terminal: the record, the
/// transport's figures and why the robot was lost (on a robot).
fn execute(
    spec: &LoopSpec,
    robot: Option<&RobotTarget>,
) -> anyhow::Result<(LoopRecord, Option<LinkFigures>, Option<String>)> {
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
    let mut progress = |_, samples: &[Sample]| {
        let msg: Vec<String> = samples
            .iter()
            .map(|s| format!("ε_P {:.2} mm ({:?})", s.following_gap().0 * 1e3, s.mode))
            .collect();
        bar.set_message(msg.join(", "));
        bar.inc(1);
    };
    let (record, link, lost) = match robot {
        None => (run_with(spec, &mut progress)?, None, None),
        Some(target) => {
            let run = run_robot(spec, target, &mut progress)?;
            (run.record, Some(run.link), run.lost)
        }
    };
    bar.finish_and_clear();
    Ok((record, link, lost))
}

/// `path.png` and `errors.png` (per arm with several), and `suture.png` for a suture, when
/// the scenario's outputs ask for plots.
fn write_plots(
    scenario: &Scenario,
    record: &LoopRecord,
    dir: &Path,
    label: &str,
) -> anyhow::Result<Vec<PathBuf>> {
    // A robot lost before its first frame leaves nothing to draw; the summary says why.
    let nothing = record.arms.iter().all(|a| a.samples.is_empty());
    Ok(if scenario.output.plots && !nothing {
        let title = format!("{} ({label})", scenario.name);
        let mut plots = crate::plots::write_plots(dir, &record.arms, &title)?;
        if let Some(s) = &record.suture {
            plots.push(crate::plots::write_suture_plot(
                dir,
                &record.arms,
                &s.frames,
                &title,
            )?);
        }
        plots
    } else {
        Vec::new()
    })
}
