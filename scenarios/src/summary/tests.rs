use super::*;

fn stats() -> SettledStats {
    SettledStats {
        mean: 0.83,
        std: 0.13,
        p99: 1.2,
        max: 1.5,
    }
}

fn arm() -> ArmSummary {
    ArmSummary {
        name: "arm".into(),
        following_error: FollowingError {
            position_mm: stats(),
            orientation_deg: stats(),
        },
        vision_error: VisionError {
            position_mm: Stats {
                mean: 0.1,
                std: 0.05,
                max: 0.3,
            },
            orientation_deg: Stats {
                mean: 0.2,
                std: 0.1,
                max: 0.9,
            },
            frames_with_vision: 1600,
        },
        tracker_losses: TrackerLosses {
            frames: 1,
            by_reason: [("no_candidates".to_string(), 1)].into(),
            per_frame: vec![LossAt {
                time_s: 0.5,
                reason: "no_candidates".into(),
            }],
        },
        modes: ModeCounts {
            closed_loop_frames: 1600,
            predicted_frames: 4,
            open_loop_frames: 0,
            switches: 3,
            rejected_measurements: 0,
        },
        marker_id: 7,
        load_g: 120.0,
        closed_loop: true,
        law: "paper_pd".into(),
        following_error_after_5s: None,
        convergence: Convergence {
            converged: true,
            frames_with_marker: 1600,
            rejected: 0,
            rejected_fraction: 0.0,
            switches: 3,
            switches_per_s: 0.1,
            reasons: vec![],
        },
    }
}

fn summary(single: bool) -> RunSummary {
    let a = arm();
    RunSummary {
        version: SUMMARY_VERSION,
        scenario: "cube".into(),
        run: "full run".into(),
        law: Some("paper_pd".into()),
        frames: 1667,
        frame_rate_hz: 60.0,
        render: RenderSummary {
            supersampling: 1,
            msaa_samples: 4,
        },
        occlusion: None,
        settling_frames_excluded: 60,
        single_arm: single.then(|| SingleArm {
            load_g: a.load_g,
            closed_loop: a.closed_loop,
            mismatch: true,
            marker_id: a.marker_id,
            controller: ControllerSummary {
                law: a.law.clone(),
                vision_timeout_s: 0.5,
                feed_forward: 0.0,
            },
            operation_transitions: vec![Window {
                start_s: 1.0,
                end_s: 2.0,
            }],
            following_error: a.following_error,
            vision_error: a.vision_error,
            tracker_losses: a.tracker_losses.clone(),
            modes: a.modes,
            events: vec![],
            convergence: a.convergence.clone(),
        }),
        arms: vec![a],
        frames_missing: 0,
        frames_stale: 0,
        mcap: None,
        plots: vec!["path.png".into()],
        wall_s_per_frame: 0.015,
        frames_per_wall_second: 66.7,
        wall_ms_per_frame_by_stage: StageMs {
            scene: 0.1,
            render: 14.0,
            track: 1.0,
            control: 0.1,
            record: 0.4,
            sim: 0.0,
        },
        tracker_ms_per_frame: TrackerMs {
            follow: 0.2,
            followed_share: 0.9,
            corner_maps: [0.3, 0.3],
            detect: [0.2, 0.2],
            fuse: 0.1,
        },
        mean_pixels_rendered_per_frame: 1e4,
        faults: None,
        robot: None,
        suture: None,
        converged: true,
        camera_timing: None,
        frames_too_old: 0,
        frames_superseded: 0,
    }
}

#[test]
fn a_summary_reads_back_as_written_in_both_forms() {
    for single in [true, false] {
        let s = summary(single);
        let text = serde_json::to_string_pretty(&s).unwrap();
        assert_eq!(RunSummary::from_json(&text).unwrap(), s);
        // The single-arm form keeps its arm's figures at the top level, the other does not.
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["load_g"].is_number(), single, "{v}");
        assert_eq!(v["arms"][0]["law"], "paper_pd");
        // Absent parts are absent, not null; a camera timing not measured is null.
        assert!(v.get("suture").is_none() && v.get("robot").is_none());
        assert!(v["camera_timing"].is_null());
    }
}

#[test]
fn another_version_is_refused_before_its_fields() {
    let mut v = serde_json::to_value(summary(true)).unwrap();
    v["version"] = serde_json::json!(SUMMARY_VERSION + 1);
    // A field the newer version renamed: the version is what the message names.
    v.as_object_mut().unwrap().remove("frames");
    let err = RunSummary::from_json(&v.to_string()).unwrap_err();
    assert!(matches!(err, SummaryError::Version { found, .. } if found == SUMMARY_VERSION + 1));
    // One written before the version field existed reads as version 0.
    v.as_object_mut().unwrap().remove("version");
    let err = RunSummary::from_json(&v.to_string()).unwrap_err();
    assert!(
        matches!(err, SummaryError::Version { found: 0, .. }),
        "{err}"
    );
}

#[test]
fn a_missing_field_names_itself_and_the_file() {
    let dir = std::env::temp_dir().join(format!("ctwin-summary-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("summary.json");
    let mut v = serde_json::to_value(summary(false)).unwrap();
    v.as_object_mut().unwrap().remove("frames_stale");
    std::fs::write(&path, v.to_string()).unwrap();
    let err = RunSummary::read(&path).unwrap_err().to_string();
    assert!(
        err.contains("summary.json") && err.contains("frames_stale"),
        "{err}"
    );
    // And written then read through the file.
    summary(true).write(&path).unwrap();
    assert_eq!(RunSummary::read(&path).unwrap(), summary(true));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_figure_over_no_samples_reads_back_as_nan() {
    // A robot lost before its first frame: no following error to take the mean of. JSON has
    // no NaN; the file says null and the reader gives NaN back, not an error.
    let mut s = summary(false);
    s.arms[0].following_error.position_mm.mean = f64::NAN;
    s.arms[0].convergence.switches_per_s = f64::INFINITY;
    s.tracker_ms_per_frame.detect = [f64::NAN, 0.2];
    let text = serde_json::to_string(&s).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(v["arms"][0]["following_error"]["position_mm"]["mean"].is_null());
    let back = RunSummary::from_json(&text).unwrap();
    assert!(back.arms[0].following_error.position_mm.mean.is_nan());
    assert!(back.arms[0].convergence.switches_per_s.is_nan());
    assert!(back.tracker_ms_per_frame.detect[0].is_nan());
    assert_eq!(back.tracker_ms_per_frame.detect[1], 0.2);
    // A figure the file lacks altogether is still an error.
    let mut v = v;
    v["arms"][0]["following_error"]["position_mm"]
        .as_object_mut()
        .unwrap()
        .remove("mean");
    assert!(RunSummary::from_json(&v.to_string()).is_err());
}
