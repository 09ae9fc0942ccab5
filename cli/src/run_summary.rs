//! The figures of one run: `summary.json` and the lines `ctwin run` prints.

use ctwin_controller::control::Mode;
use ctwin_scenarios::record::ArmRecord;
use ctwin_scenarios::record::LoopRecord;
use ctwin_scenarios::runner::robot::LinkFigures;
use ctwin_scenarios::runner::robot::TruthSource;
use ctwin_scenarios::scenario::Scenario;
use ctwin_scenarios::stats::{
    following_error, following_error_max, following_error_quantile, vision_error, vision_error_max,
};
use ctwin_tracker::LossReason;
use serde_json::json;
use std::path::{Path, PathBuf};

/// One finished run as the summary and the printout see it.
pub(crate) struct RunFigures<'a> {
    pub(crate) scenario: &'a Scenario,
    pub(crate) record: &'a LoopRecord,
    /// Each arm's summary (JSON) and printed figures.
    pub(crate) per_arm: &'a [(serde_json::Value, ArmFigures)],
    /// "FAST (CI-sized) run" or "full run".
    pub(crate) label: &'a str,
    pub(crate) frames: usize,
    /// Frames of the settling hold, left out of the following errors.
    pub(crate) settle: usize,
    pub(crate) link: Option<&'a LinkFigures>,
    pub(crate) lost: Option<&'a str>,
}

/// `summary.json` of a run (and its `suture.csv`, for a suture, into `dir`).
pub(crate) fn summary_json(
    run: &RunFigures<'_>,
    dir: &Path,
    mcap_written: Option<&str>,
    plots: &[PathBuf],
) -> anyhow::Result<serde_json::Value> {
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
    let mut summary = json!({
        "scenario": scenario.name,
        "run": label,
        "law": scenario.law(),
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
            v["law"] = json!(law_name(a));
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
                    "law": law_name(arm),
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
        std::fs::write(&csv, ctwin_scenarios::record::frames_csv(&s.frames))?;
        summary["suture"]["frames_csv"] = json!(csv.display().to_string());
    }
    Ok(summary)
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

/// One arm's figures in the summary's shapes (`following_error`, `vision_error`, `modes`).
pub(crate) fn arm_summary(arm: &ArmRecord, settle: usize) -> (serde_json::Value, ArmFigures) {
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
    let value = json!({
        "name": arm.name,
        "following_error": {
            "position_mm": {
                "mean": p[0] * 1e3,
                "std": p[1] * 1e3,
                "p99": f99[0] * 1e3,
                "max": fmax[0] * 1e3,
            },
            "orientation_deg": {
                "mean": r[0].to_degrees(),
                "std": r[1].to_degrees(),
                "p99": f99[1].to_degrees(),
                "max": fmax[1].to_degrees(),
            },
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
        following_max: fmax,
        following_p99: f99,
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

/// `summary.json`'s `suture`.
pub(crate) fn suture_summary(
    o: &ctwin_scenarios::record::SutureOutcome,
    scenario: &ctwin_scenarios::scenario::Scenario,
) -> serde_json::Value {
    let mut v = serde_json::to_value(o).unwrap_or(serde_json::Value::Null);
    v["reason"] = o
        .reason
        .map_or(serde_json::Value::Null, |r| json!(failure_text(&r)));
    v["reason_detail"] = json!(o.reason);
    v["switch"] = json!(scenario.suture.as_ref().is_some_and(|s| s.switch));
    v["handoff_dwell_s"] = json!(scenario.suture.as_ref().map(|s| s.plan.handoff_dwell));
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
pub(crate) fn law_name(arm: &ctwin_scenarios::scenario::ArmScenario) -> String {
    arm.controller
        .clone()
        .unwrap_or_else(|| arm.control.law.name().to_string())
}
