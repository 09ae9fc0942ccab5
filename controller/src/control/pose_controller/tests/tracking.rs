//! The `tracking` law against the same mismatched kinematic plant: every safety property of
//! the paper's law has its own test here too, beside what the law adds (the offset learnt and
//! inherited, the latency compensated, the target's velocity fed forward).

use super::*;
use crate::control::{ControlLaw, TrackingConfig};

fn tracking() -> ControllerConfig {
    ControllerConfig {
        law: ControlLaw::Tracking,
        ..ControllerConfig::default()
    }
}

fn angle(l: &Loop, t: &Pose) -> f64 {
    ctwin_geometry::pose::angle_error(&l.true_tip().rotation, &t.rotation).norm()
}

#[test]
fn tracking_removes_the_mismatch_past_the_papers_dead_zone() {
    let t = target();
    let (mut paper, mut ours) = (
        Loop::new(ControllerConfig::default()),
        Loop::new(tracking()),
    );
    for _ in 0..600 {
        paper.step(&t, true);
        ours.step(&t, true);
    }
    let (e_paper, e_ours) = (position_error(&paper, &t), position_error(&ours, &t));
    eprintln!(
        "after 10 s: paper_pd {:.3} mm, tracking {:.3} mm / {:.3}°",
        e_paper * 1e3,
        e_ours * 1e3,
        angle(&ours, &t).to_degrees()
    );
    // Within its own dead-zone (0.05 mm, 0.1°) and a cycle's motion.
    assert!(e_ours < 0.1e-3, "{e_ours}");
    assert!(angle(&ours, &t) < 0.15f64.to_radians());
    assert_eq!(ours.controller.mode(), Mode::ClosedLoop);
}

#[test]
fn losing_vision_predicts_then_opens_the_loop_keeping_the_learnt_offset() {
    let t = target();
    let config = ControllerConfig {
        vision_timeout: 0.5,
        ..tracking()
    };
    let (mut l, mut paper) = (
        Loop::new(config),
        Loop::new(ControllerConfig {
            vision_timeout: 0.5,
            ..ControllerConfig::default()
        }),
    );
    let mut events = Vec::new();
    for _ in 0..240 {
        events.extend(l.step(&t, true).events);
        paper.step(&t, true);
    }
    let mut modes = Vec::new();
    let mut last = Vector6::zeros();
    for _ in 0..60 {
        let out = l.step(&t, false);
        paper.step(&t, false);
        modes.push(out.mode);
        last = out.rate;
        events.extend(out.events);
    }
    assert!(
        modes[..30].iter().all(|m| *m == Mode::Predicted),
        "{modes:?}"
    );
    assert_eq!(*modes.last().unwrap(), Mode::OpenLoop);
    // Open loop half a second on: the paper's law drives the nominal model (the mismatch
    // shows, millimetres), tracking the model corrected by the offset it learnt.
    let (blind_ours, blind_paper) = (position_error(&l, &t), position_error(&paper, &t));
    eprintln!(
        "open loop after vision: tracking {:.3} mm, paper_pd {:.3} mm",
        blind_ours * 1e3,
        blind_paper * 1e3
    );
    assert!(blind_paper > 2e-3, "{blind_paper}");
    assert!(blind_ours < 0.2e-3, "{blind_ours}");
    let mut worst_change: f64 = 0.0;
    for _ in 0..120 {
        let out = l.step(&t, true);
        let change = (out.rate - last).abs();
        for k in 0..6 {
            worst_change =
                worst_change.max(change[k] / (config.limits.max_rate_change[k] * config.dt));
        }
        last = out.rate;
        events.extend(out.events);
    }
    assert!(
        worst_change <= 1.0 + 1e-9,
        "rate changed {worst_change}× its bound"
    );
    let switches: Vec<_> = events
        .iter()
        .filter(|e| e.from != e.to)
        .map(|e| (e.to, e.cause))
        .collect();
    assert_eq!(
        switches,
        vec![
            (Mode::ClosedLoop, ModeCause::VisionAvailable),
            (Mode::Predicted, ModeCause::VisionLost),
            (Mode::OpenLoop, ModeCause::VisionTimeout),
            (Mode::ClosedLoop, ModeCause::VisionAvailable),
        ]
    );
}

#[test]
fn an_operation_transition_forces_open_loop_and_freezes_the_offset() {
    let t = target();
    let mut l = Loop::new(tracking());
    for _ in 0..300 {
        l.step(&t, true);
    }
    let settled = position_error(&l, &t);
    l.controller.set_operation_transition(true);
    let out = l.step(&t, true);
    assert_eq!(out.mode, Mode::OpenLoop);
    assert!(
        out.events
            .iter()
            .any(|e| e.cause == ModeCause::OperationTransition)
    );
    // While open, vision says the tip is 0.8 mm off (what holding the needle might pull):
    // the offset does not learn it, so open loop does not chase it.
    for _ in 0..120 {
        let pulled = l.vision() * Pose::translation_z(0.8e-3);
        let out = l.controller.step(l.time, &l.q, Some(&pulled), &t).unwrap();
        assert_eq!(out.mode, Mode::OpenLoop);
        l.q = Configuration::from_vector(l.q.as_vector() + out.rate * l.controller.config().dt);
        l.time += l.controller.config().dt;
    }
    let held = position_error(&l, &t);
    assert!(held < settled + 0.05e-3, "{held} after {settled}");
    l.controller.set_operation_transition(false);
    assert_eq!(l.step(&t, true).mode, Mode::ClosedLoop);
}

#[test]
fn a_vision_jump_is_rejected_not_followed_under_tracking() {
    let t = target();
    let mut l = Loop::new(tracking());
    for _ in 0..30 {
        l.step(&t, true);
    }
    let bad = l.vision() * Pose::translation_z(0.02);
    let out = l.controller.step(l.time, &l.q, Some(&bad), &t).unwrap();
    assert!(out.vision.is_none());
    assert_eq!(out.mode, Mode::Predicted);
    assert!(
        out.events
            .iter()
            .any(|e| e.cause == ModeCause::VisionRejected && e.detail.contains("gate"))
    );
    // One cycle later the gate is the tight one: 1.5 mm off is an outlier, not a new offset.
    l.time += l.controller.config().dt;
    let off = l.vision() * Pose::translation_z(1.5e-3);
    let out = l.controller.step(l.time, &l.q, Some(&off), &t).unwrap();
    assert!(out.vision.is_none(), "{:?}", out.events);
    let nan = Pose::from_translation(Vector3::new(f64::NAN, 0.0, 0.0));
    let next = l.time + l.controller.config().dt;
    assert!(
        l.controller
            .step(next, &l.q, Some(&nan), &t)
            .unwrap()
            .vision
            .is_none()
    );
}

#[test]
fn limits_hold_whatever_the_target_under_tracking() {
    let config = tracking();
    let lim = config.limits;
    let geometry = ManipulatorGeometry::default();
    let bounds = geometry.limits.bounds();
    for (k, target) in [
        Pose::from_translation(Vector3::new(0.3, -0.2, 0.5)),
        Pose::from_rpy(3.0, 1.0, -2.0, Vector3::new(0.0, 0.0, -0.1)),
        Pose::from_rpy(0.0, 1.5, 0.0, Vector3::new(0.05, 0.05, 0.2)),
    ]
    .iter()
    .enumerate()
    {
        let mut l = Loop::new(config);
        let mut last = Vector6::<f64>::zeros();
        for i in 0..400 {
            let out = l.step(target, (i / 50) % 3 != 2);
            let twist = jacobian(
                &geometry,
                &Configuration::from_vector(l.q.as_vector() - out.rate * config.dt),
            ) * out.rate;
            assert!(twist.fixed_rows::<3>(0).norm() <= lim.max_tip_speed * (1.0 + 1e-9));
            assert!(twist.fixed_rows::<3>(3).norm() <= lim.max_tip_angular_speed * (1.0 + 1e-9));
            for j in 0..6 {
                assert!(
                    out.rate[j].abs() <= lim.max_rate[j] * (1.0 + 1e-9),
                    "target {k} cycle {i} joint {j}"
                );
                let [lo, hi] = bounds[j];
                // Away from a stop (where stopping comes before smoothness, as for the
                // paper's law), the change of each rate keeps its bound.
                let v = l.q.as_vector()[j];
                let near_a_stop = (v - lo).abs() < 1e-3 || (hi - v).abs() < 1e-3;
                assert!(
                    near_a_stop
                        || (out.rate[j] - last[j]).abs()
                            <= lim.max_rate_change[j] * config.dt * (1.0 + 1e-9),
                    "target {k} cycle {i} joint {j}: rate change"
                );
                assert!(l.q.as_vector()[j] >= lo - 1e-12 && l.q.as_vector()[j] <= hi + 1e-12);
            }
            last = out.rate;
        }
    }
}

#[test]
fn without_joints_tracking_holds_by_braking_within_the_rate_change_bound() {
    let config = tracking();
    let start = target();
    let mut l = Loop::new(config);
    for _ in 0..120 {
        l.step(&start, true);
    }
    // Moving: a target 10 mm away.
    let far = Pose::new(
        start.rotation,
        start.translation + Vector3::new(0.01, 0.0, 0.0),
    );
    let mut last = Vector6::zeros();
    for _ in 0..10 {
        last = l.step(&far, true).rate;
    }
    assert!(last.norm() > 0.0);
    for k in 0..60 {
        let t = l.time + k as f64 * config.dt;
        let out = l.controller.hold(t).unwrap();
        for j in 0..6 {
            assert!(
                (out.rate[j] - last[j]).abs()
                    <= config.limits.max_rate_change[j] * config.dt * (1.0 + 1e-9)
            );
            assert!(
                out.rate[j].abs() <= last[j].abs() + 1e-15,
                "a hold never speeds up"
            );
        }
        last = out.rate;
    }
    assert_eq!(last, Vector6::zeros(), "at rest within a second");
}

#[test]
fn the_frames_latency_is_compensated_from_the_joints_measured_since() {
    // The arm turns its stem at a steady 0.5 rad/s; every frame is 100 ms old when handled.
    let latency = 0.1;
    let run = |tell: bool| {
        let mut l = Loop::new(tracking());
        let (tc_t_ll, wm_t_tip) = registration();
        let rate = Vector6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
        let dt = l.controller.config().dt;
        let mut worst: f64 = 0.0;
        for k in 0..120 {
            let then = Configuration::from_vector(l.q.as_vector() - rate * latency);
            let seen = tc_t_ll.inverse()
                * forward_kinematics(&l.plant, &then).tc_t_tip
                * wm_t_tip.inverse();
            let out = l
                .controller
                .step_with(
                    l.time,
                    if tell { latency } else { 0.0 },
                    &l.q,
                    Some(Seen {
                        ll_t_wm: seen,
                        std: [f64::NAN; 2],
                        then: if tell { then } else { l.q },
                    }),
                    true,
                    dt,
                    &l.true_tip(),
                )
                .unwrap();
            if k > 60 {
                // The pose fed back against where the tip is now.
                let (now, fed) = (l.true_tip(), out.current);
                worst = worst.max((now.translation - fed.translation).norm());
            }
            l.q = Configuration::from_vector(l.q.as_vector() + rate * dt);
            l.time += dt;
        }
        worst
    };
    let (told, untold) = (run(true), run(false));
    eprintln!(
        "pose fed back vs now: latency told {:.3} mm, not told {:.3} mm",
        told * 1e3,
        untold * 1e3
    );
    // Not told, the pose fed back is the frame's: 100 ms of 0.5 rad/s behind. Told, what is
    // left is the filter's lag behind an offset that turns with the stem.
    assert!(untold > 1e-3, "{untold}");
    assert!(told < untold / 10.0 && told < 0.1e-3, "{told}");
}

#[test]
fn tracking_follows_a_moving_target_without_the_papers_lag() {
    let start = target();
    let moving = |k: usize| {
        let t = k as f64 / 60.0;
        Pose::new(
            nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), 20f64.to_radians() * t)
                * start.rotation,
            start.translation + Vector3::new(0.005 * t, 0.0, 0.0),
        )
    };
    let lag = |config: ControllerConfig| {
        let mut l = Loop::new(config);
        for _ in 0..300 {
            l.step(&start, true);
        }
        let (mut p, mut r) = (0.0f64, 0.0f64);
        for k in 0..180 {
            let t = moving(k);
            l.step(&t, true);
            if k >= 120 {
                p = p.max(position_error(&l, &t));
                r = r.max(angle(&l, &t));
            }
        }
        (p, r)
    };
    let (p0, r0) = lag(ControllerConfig::default());
    let (p1, r1) = lag(tracking());
    eprintln!(
        "lag in the last second: paper_pd {:.3} mm / {:.2}°, tracking {:.3} mm / {:.2}°",
        p0 * 1e3,
        r0.to_degrees(),
        p1 * 1e3,
        r1.to_degrees()
    );
    // The paper's law lags by v/P (3°); what tracking leaves is its dead-zone (0.1°) and the
    // offset filter's lag behind a sag that changes as the arm turns.
    assert!(
        r1 < r0 / 5.0 && r1 < 0.5f64.to_radians(),
        "{}",
        r1.to_degrees()
    );
    assert!(p1 < 0.15e-3 && p1 < p0 / 3.0, "{p1} vs {p0}");
}

#[test]
fn bad_tracking_settings_and_latencies_are_errors() {
    let (tc_t_ll, wm_t_tip) = registration();
    let g = ManipulatorGeometry::default();
    for (bad, field) in [
        (
            TrackingConfig {
                p_v: 70.0,
                ..TrackingConfig::default()
            },
            "tracking.p_v",
        ),
        (
            TrackingConfig {
                offset_walk: [0.0, 0.01],
                ..TrackingConfig::default()
            },
            "tracking.offset_walk",
        ),
        (
            TrackingConfig {
                feed_forward: -0.5,
                ..TrackingConfig::default()
            },
            "tracking.feed_forward",
        ),
    ] {
        // Gains as given: derived gains are capped at what the timing allows instead.
        let config = ControllerConfig {
            tracking: bad,
            gains: crate::control::GainMode::Fixed,
            ..tracking()
        };
        match PoseController::new(config, g, tc_t_ll, wm_t_tip) {
            Err(ControlError::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {:?}", other.err()),
        }
    }
    let mut c = PoseController::new(tracking(), g, tc_t_ll, wm_t_tip).unwrap();
    let q = Configuration::default_start();
    let dt = c.config().dt;
    assert!(
        c.step_with(0.0, -0.1, &q, None, true, dt, &target())
            .is_err()
    );
    assert!(
        c.step_with(0.0, f64::NAN, &q, None, true, dt, &target())
            .is_err()
    );
    assert!(
        c.step_with(0.0, 0.0, &q, None, true, 0.0, &target())
            .is_err()
    );
}
