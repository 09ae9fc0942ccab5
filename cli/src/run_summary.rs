//! The figures of one run: `summary.json` and the lines `ctwin run` prints.

use ctwin_controller::control::Mode;
use ctwin_scenarios::record::ArmRecord;
use ctwin_scenarios::record::FaultCounts;
use ctwin_scenarios::record::LoopRecord;
use ctwin_scenarios::runner::robot::LinkFigures;
use ctwin_scenarios::runner::robot::TruthSource;
use ctwin_scenarios::scenario::{ArmScenario, Scenario};
use ctwin_scenarios::stats::{
    following_error, following_error_max, following_error_quantile, vision_error, vision_error_max,
};
use ctwin_scenarios::summary::{
    ArmSummary, CameraTimingSummary, ControllerSummary, FaultSummary, FollowingError,
    FollowingErrorAfter, LossAt, ModeCounts, OcclusionSummary, RenderSummary, RobotSummary,
    RunSummary, SUMMARY_VERSION, SettledStats, SingleArm, StageMs, Stats, SutureSummary,
    TrackerLosses, TrackerMs, VisionError, Window,
};
use ctwin_tracker::LossReason;
use std::path::{Path, PathBuf};

/// One finished run as the summary and the printout see it.
pub(crate) struct RunFigures<'a> {
    pub(crate) scenario: &'a Scenario,
    pub(crate) record: &'a LoopRecord,
    /// Each arm's summary and printed figures.
    pub(crate) per_arm: &'a [(ArmSummary, ArmFigures)],
    /// "FAST (CI-sized) run" or "full run".
    pub(crate) label: &'a str,
    pub(crate) frames: usize,
    /// Frames of the settling hold, left out of the following errors.
    pub(crate) settle: usize,
    pub(crate) link: Option<&'a LinkFigures>,
    pub(crate) lost: Option<&'a str>,
}

/// `summary.json` of a run (and its `suture.csv`, for a suture, into `dir`).
pub(crate) fn run_summary(
    run: &RunFigures<'_>,
    dir: &Path,
    mcap_written: Option<&str>,
    plots: &[PathBuf],
) -> anyhow::Result<RunSummary> {
    let RunFigures {
        scenario,
        record,
        per_arm,
        label,
        frames,
        settle,
        link,
        lost,
    } = *run;
    let st = &record.stages;
    let pixels = record
        .samples()
        .iter()
        .map(|s| s.pixels as f64)
        .sum::<f64>()
        / record.samples().len().max(1) as f64;
    let suture = match &record.suture {
        Some(s) => {
            let csv = dir.join("suture.csv");
            std::fs::write(&csv, ctwin_scenarios::record::frames_csv(&s.frames))?;
            Some(suture_summary(&s.outcome, scenario, &csv))
        }
        None => None,
    };
    Ok(RunSummary {
        version: SUMMARY_VERSION,
        scenario: scenario.name.clone(),
        run: label.to_string(),
        law: scenario.law(),
        frames,
        frame_rate_hz: 1.0 / scenario.dt,
        render: RenderSummary {
            supersampling: scenario.render.supersampling,
            msaa_samples: scenario.render.msaa_samples,
        },
        occlusion: scenario.occlusion.map(|o| OcclusionSummary {
            arm: scenario.arms[o.arm].name.clone(),
            start_s: o.start,
            end_s: o.end,
        }),
        settling_frames_excluded: settle,
        arms: per_arm.iter().map(|(a, _)| a.clone()).collect(),
        frames_missing: record.counters.missing_frames,
        frames_stale: record.counters.stale_frames,
        mcap: mcap_written.map(str::to_string),
        plots: plots.iter().map(|p| p.display().to_string()).collect(),
        wall_s_per_frame: record.wall_per_frame,
        frames_per_wall_second: 1.0 / record.wall_per_frame,
        wall_ms_per_frame_by_stage: StageMs {
            scene: st.scene * 1e3,
            render: st.render * 1e3,
            track: st.track * 1e3,
            control: st.control * 1e3,
            record: st.record * 1e3,
            sim: st.sim * 1e3,
        },
        tracker_ms_per_frame: TrackerMs {
            follow: st.tracker.follow * 1e3,
            followed_share: st.tracker.followed_share,
            corner_maps: st.tracker.corner_maps.map(|t| t * 1e3),
            detect: st.tracker.detect.map(|t| t * 1e3),
            fuse: st.tracker.fuse * 1e3,
        },
        mean_pixels_rendered_per_frame: pixels,
        single_arm: (!scenario.multi_arm).then(|| single_arm(scenario, record, &per_arm[0].0)),
        faults: record
            .faults
            .as_ref()
            .map(|f| fault_summary(f, record, settle)),
        robot: link.map(|l| RobotSummary::new(l, lost)),
        suture,
        converged: per_arm.iter().all(|(a, _)| a.convergence.converged),
        camera_timing: record.camera_timing.map(|t| CameraTimingSummary {
            rate_hz: t.rate_hz(),
            latency_ms: t.latency * 1e3,
            latency_jitter_ms: t.jitter * 1e3,
        }),
        frames_too_old: record.counters.too_old_frames,
        frames_superseded: record.frames_superseded,
    })
}

/// The single-arm form's top level: its arm's figures with the controller's settings.
fn single_arm(scenario: &Scenario, record: &LoopRecord, figures: &ArmSummary) -> SingleArm {
    let arm = &scenario.arms[0];
    SingleArm {
        load_g: arm.load_kg * 1e3,
        closed_loop: arm.closed_loop,
        mismatch: arm.has_mismatch(),
        marker_id: arm.marker_id,
        controller: ControllerSummary {
            law: law_name(arm),
            vision_timeout_s: arm.control.vision_timeout,
            feed_forward: arm.control.feed_forward,
        },
        operation_transitions: arm
            .operation_transitions
            .iter()
            .map(|&(start_s, end_s)| Window { start_s, end_s })
            .collect(),
        following_error: figures.following_error,
        vision_error: figures.vision_error,
        tracker_losses: figures.tracker_losses.clone(),
        modes: figures.modes,
        events: record.arms[0].events.clone(),
        convergence: figures.convergence.clone(),
    }
}

/// The faults' counts with the worst following error of any arm after the settling hold.
fn fault_summary(f: &FaultCounts, record: &LoopRecord, settle: usize) -> FaultSummary {
    let worst = record
        .arms
        .iter()
        .map(|a| following_error_max(&a.samples[settle.min(a.samples.len().saturating_sub(1))..]))
        .fold([0.0f64; 2], |w, [p, r]| [w[0].max(p), w[1].max(r)]);
    FaultSummary {
        counts: f.clone(),
        worst_position_mm: worst[0] * 1e3,
        worst_rotation_deg: worst[1].to_degrees(),
    }
}

/// The run's lines on stdout: errors, modes, tracker losses, faults, frame rate.
pub(crate) fn print_run(run: &RunFigures<'_>) {
    let RunFigures {
        scenario,
        record,
        per_arm,
        label,
        link,
        ..
    } = *run;
    let st = &record.stages;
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
            "{who}following error ({}) ε_P {:.3} ± {:.3} mm (p99 {:.3}, max {:.3}), ε_R {:.3} ± {:.3}° (p99 {:.2}, max {:.2})",
            law_name(arm),
            p[0] * 1e3,
            p[1] * 1e3,
            f.following_p99[0] * 1e3,
            f.following_max[0] * 1e3,
            r[0].to_degrees(),
            r[1].to_degrees(),
            f.following_p99[1].to_degrees(),
            f.following_max[1].to_degrees()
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
}

/// One arm's figures: the summary's and the printout's.
pub(crate) fn arm_summary(
    arm: &ArmRecord,
    setup: &ArmScenario,
    settle: usize,
) -> (ArmSummary, ArmFigures) {
    let samples = &arm.samples;
    let settle = settle.min(samples.len().saturating_sub(1));
    let (p, r) = following_error(&samples[settle..]);
    let fmax = following_error_max(&samples[settle..]);
    let f99 = following_error_quantile(&samples[settle..], 0.99);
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
    let stats_mm = |[mean, std, max]: [f64; 3]| Stats {
        mean: mean * 1e3,
        std: std * 1e3,
        max: max * 1e3,
    };
    let stats_deg = |[mean, std, max]: [f64; 3]| Stats {
        mean: mean.to_degrees(),
        std: std.to_degrees(),
        max: max.to_degrees(),
    };
    let modes = ModeCounts {
        closed_loop_frames: count(Mode::ClosedLoop),
        predicted_frames: count(Mode::Predicted),
        open_loop_frames: count(Mode::OpenLoop),
        switches,
        rejected_measurements: rejected,
    };
    let summary = ArmSummary {
        name: arm.name.clone(),
        following_error: FollowingError {
            position_mm: SettledStats {
                mean: p[0] * 1e3,
                std: p[1] * 1e3,
                p99: f99[0] * 1e3,
                max: fmax[0] * 1e3,
            },
            orientation_deg: SettledStats {
                mean: r[0].to_degrees(),
                std: r[1].to_degrees(),
                p99: f99[1].to_degrees(),
                max: fmax[1].to_degrees(),
            },
        },
        vision_error: VisionError {
            position_mm: stats_mm([vp[0], vp[1], vmax[0]]),
            orientation_deg: stats_deg([vr[0], vr[1], vmax[1]]),
            frames_with_vision: seen,
        },
        tracker_losses: TrackerLosses {
            frames: lost.len(),
            by_reason: by_reason
                .iter()
                .map(|(r, n)| (r.name().to_string(), *n))
                .collect(),
            per_frame: lost
                .iter()
                .map(|(t, r)| LossAt {
                    time_s: *t,
                    reason: r.name().to_string(),
                })
                .collect(),
        },
        modes,
        marker_id: setup.marker_id,
        load_g: setup.load_kg * 1e3,
        closed_loop: setup.closed_loop,
        law: law_name(setup),
        following_error_after_5s: following_error_after(arm, 5.0),
        convergence: ctwin_scenarios::record::convergence(arm, setup.closed_loop),
    };
    let figures = ArmFigures {
        following: (p, r),
        following_max: fmax,
        following_p99: f99,
        vision: (vp, vr),
        vision_max: vmax,
        losses: by_reason,
        seen,
        modes: [
            modes.closed_loop_frames,
            modes.predicted_frames,
            modes.open_loop_frames,
        ],
        switches,
        rejected,
    };
    (summary, figures)
}

/// The mean error over everything `after_s` or more after the start (a hold's convergence;
/// the timing map reads it), when the run lasted that long.
fn following_error_after(arm: &ArmRecord, after_s: f64) -> Option<FollowingErrorAfter> {
    let t0 = arm.samples.first().map_or(0.0, |s| s.time);
    let late: Vec<_> = arm
        .samples
        .iter()
        .filter(|s| s.time - t0 >= after_s)
        .cloned()
        .collect();
    (!late.is_empty()).then(|| {
        let (p, r) = following_error(&late);
        FollowingErrorAfter {
            position_mm: p[0] * 1e3,
            orientation_deg: r[0].to_degrees(),
        }
    })
}

/// `summary.json`'s `suture`, its frames written to `csv`.
pub(crate) fn suture_summary(
    o: &ctwin_scenarios::record::SutureOutcome,
    scenario: &Scenario,
    csv: &Path,
) -> SutureSummary {
    SutureSummary {
        success: o.success,
        reason: o.reason.as_ref().map(failure_text),
        reason_detail: o.reason,
        entry_error_mm: o.entry_error_mm,
        exit_error_mm: o.exit_error_mm,
        tissue_tear_mm: o.tissue_tear_mm,
        jaw_bruise_mm: o.jaw_bruise_mm,
        jaw_on_grape_peak_n: o.jaw_on_grape_peak_n,
        handoff_peak_force_n: o.handoff_peak_force_n,
        handoff_rms_force_n: o.handoff_rms_force_n,
        coupling: o.coupling,
        completion_s: o.completion_s,
        drops: o.drops,
        phases: o.phases.clone(),
        events: o.events.clone(),
        switch: scenario.suture.as_ref().is_some_and(|s| s.switch),
        handoff_dwell_s: scenario.suture.as_ref().map(|s| s.plan.handoff_dwell),
        frames_csv: csv.display().to_string(),
    }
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
        F::NotThrough { punctured: false } => "needle not through (no puncture)".into(),
        F::NotThrough { punctured: true } => "needle not through (no exit)".into(),
    }
}

/// One line of a suture's figures.
pub(crate) fn suture_line(o: &ctwin_scenarios::record::SutureOutcome) -> String {
    let mm = |v: Option<f64>| v.map_or("—".into(), |v| format!("{v:.2} mm"));
    format!(
        "{}; entry {}, exit {}, tear {:.3} mm, peak hand-off force {} (rms {}), {}, {} drops",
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
        o.handoff_rms_force_n
            .map_or("—".into(), |f| format!("{f:.3} N")),
        o.completion_s
            .map_or("not completed".into(), |t| format!("done in {t:.1} s")),
        o.drops
    )
}

/// What the printed summary needs of one arm.
pub(crate) struct ArmFigures {
    following: ([f64; 2], [f64; 2]),
    /// Largest following errors after the settling hold (m, rad).
    following_max: [f64; 2],
    /// Their 99th percentiles (m, rad).
    following_p99: [f64; 2],
    vision: ([f64; 2], [f64; 2]),
    vision_max: [f64; 2],
    losses: Vec<(LossReason, usize)>,
    seen: usize,
    modes: [usize; 3],
    switches: usize,
    rejected: usize,
}

/// The law an arm runs under, by name (a registered controller's, or the built-in one's).
pub(crate) fn law_name(arm: &ArmScenario) -> String {
    arm.controller
        .clone()
        .unwrap_or_else(|| arm.control.law.name().to_string())
}
