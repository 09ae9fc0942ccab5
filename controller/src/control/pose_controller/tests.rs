//! The controller against a kinematic plant whose geometry differs from the model (3 % longer
//! segments, 1 mm longer tip): open loop keeps the mismatch, closed loop removes it.

use super::*;
use crate::control::ModeCause;
use crate::kinematics::forward_kinematics;

fn plant_geometry() -> ManipulatorGeometry {
    let mut g = ManipulatorGeometry::default();
    g.segment1_length *= 1.03;
    g.segment2_length *= 1.03;
    g.tip_offset += 1e-3;
    g
}

/// The endoscope 60 mm in front of the trocar looking back at it, the marker 8 mm behind the tip.
fn registration() -> (Pose, Pose) {
    let tc_t_ll = Pose::from_rpy(std::f64::consts::PI, 0.0, 0.0, Vector3::new(0.0, 0.0, 0.16));
    let wm_t_tip = Pose::translation_z(0.008);
    (tc_t_ll, wm_t_tip)
}

struct Loop {
    controller: PoseController,
    q: Configuration,
    plant: ManipulatorGeometry,
    time: f64,
}

impl Loop {
    fn new(config: ControllerConfig) -> Self {
        let (tc_t_ll, wm_t_tip) = registration();
        Self {
            controller: PoseController::new(
                config,
                ManipulatorGeometry::default(),
                tc_t_ll,
                wm_t_tip,
            )
            .unwrap(),
            q: Configuration::new(0.0, 0.04, 0.3, 0.0, 0.3, 0.0),
            plant: plant_geometry(),
            time: 0.0,
        }
    }

    fn true_tip(&self) -> Pose {
        forward_kinematics(&self.plant, &self.q).tc_t_tip
    }

    /// What a perfect tracker would report: `ll_T_wm` of the true tip.
    fn vision(&self) -> Pose {
        let (tc_t_ll, wm_t_tip) = registration();
        tc_t_ll.inverse() * self.true_tip() * wm_t_tip.inverse()
    }

    fn step(&mut self, target: &Pose, see: bool) -> ControlOutput {
        let v = see.then(|| self.vision());
        let out = self
            .controller
            .step(self.time, &self.q, v.as_ref(), target)
            .unwrap();
        let dt = self.controller.config().dt;
        self.q = Configuration::from_vector(self.q.as_vector() + out.rate * dt);
        self.time += dt;
        out
    }
}

fn target() -> Pose {
    let q = Configuration::new(0.2, 0.05, 0.5, 0.4, 0.6, -1.0);
    forward_kinematics(&ManipulatorGeometry::default(), &q).tc_t_tip
}

fn position_error(l: &Loop, t: &Pose) -> f64 {
    (l.true_tip().translation - t.translation).norm()
}

#[test]
fn closed_loop_removes_the_model_mismatch_that_open_loop_keeps() {
    let t = target();
    let mut open = Loop::new(ControllerConfig::default());
    open.controller.set_operation_transition(true);
    let mut closed = Loop::new(ControllerConfig::default());
    for _ in 0..600 {
        open.step(&t, true);
        closed.step(&t, true);
    }
    let (e_open, e_closed) = (position_error(&open, &t), position_error(&closed, &t));
    let r_closed =
        ctwin_geometry::pose::angle_error(&closed.true_tip().rotation, &t.rotation).norm();
    eprintln!(
        "after 10 s: open loop {:.3} mm, closed loop {:.3} mm / {:.3}°",
        e_open * 1e3,
        e_closed * 1e3,
        r_closed.to_degrees()
    );
    assert!(
        e_open > 2e-3,
        "the mismatch should show open loop: {e_open}"
    );
    // Within the dead-zone (0.35 mm) plus what one cycle moves.
    assert!(e_closed < 0.5e-3, "{e_closed}");
    assert!(r_closed < 0.6f64.to_radians(), "{r_closed}");
    assert_eq!(closed.controller.mode(), Mode::ClosedLoop);
}

#[test]
fn losing_vision_predicts_then_opens_the_loop_and_returns_without_a_jerk() {
    let t = target();
    let config = ControllerConfig {
        vision_timeout: 0.5,
        ..ControllerConfig::default()
    };
    let mut l = Loop::new(config);
    let mut events = Vec::new();
    for _ in 0..240 {
        events.extend(l.step(&t, true).events);
    }
    // 0.3 s blind: predicted mode; 1 s blind: open loop after 0.5 s.
    let mut modes = Vec::new();
    let mut last = Vector6::zeros();
    for _ in 0..60 {
        let out = l.step(&t, false);
        modes.push(out.mode);
        last = out.rate;
        events.extend(out.events);
    }
    assert!(
        modes[..30].iter().all(|m| *m == Mode::Predicted),
        "{modes:?}"
    );
    assert_eq!(*modes.last().unwrap(), Mode::OpenLoop);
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
    let lost_at = events
        .iter()
        .find(|e| e.to == Mode::Predicted)
        .unwrap()
        .time;
    let opened_at = events
        .iter()
        .find(|e| e.cause == ModeCause::VisionTimeout)
        .unwrap()
        .time;
    assert!(
        (opened_at - lost_at - 0.5).abs() < 2.0 * config.dt,
        "{lost_at} {opened_at}"
    );
    assert!(position_error(&l, &t) < 0.6e-3);
}

#[test]
fn an_operation_transition_forces_open_loop_and_is_logged() {
    let t = target();
    let mut l = Loop::new(ControllerConfig::default());
    for _ in 0..10 {
        l.step(&t, true);
    }
    l.controller.set_operation_transition(true);
    let out = l.step(&t, true);
    assert_eq!(out.mode, Mode::OpenLoop);
    assert!(
        out.events
            .iter()
            .any(|e| e.cause == ModeCause::OperationTransition)
    );
    l.controller.set_operation_transition(false);
    assert_eq!(l.step(&t, true).mode, Mode::ClosedLoop);
}

#[test]
fn a_vision_jump_is_rejected_not_followed() {
    let t = target();
    let mut l = Loop::new(ControllerConfig::default());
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
            .any(|e| e.cause == ModeCause::VisionRejected && e.detail.contains("mm"))
    );
    let nan = Pose::from_translation(Vector3::new(f64::NAN, 0.0, 0.0));
    let next = l.time + l.controller.config().dt;
    let out = l.controller.step(next, &l.q, Some(&nan), &t).unwrap();
    assert!(out.vision.is_none());
}

#[test]
fn the_jump_gate_is_tight_one_frame_after_vision_and_opens_with_blindness() {
    let t = target();
    let config = ControllerConfig::default();
    let mut l = Loop::new(config);
    for _ in 0..30 {
        l.step(&t, true);
    }
    // 1.5 mm off the truth one cycle after the last measurement: an outlier (the gate is
    // 1 mm + 5 mm/s · 1/60 s).
    let (gate, _) = l.controller.vision_gates(l.time);
    assert!((gate - (1e-3 + 5e-3 / 60.0)).abs() < 1e-9, "{gate}");
    let off = l.vision() * Pose::translation_z(1.5e-3);
    let out = l.controller.step(l.time, &l.q, Some(&off), &t).unwrap();
    assert!(out.vision.is_none(), "accepted one frame after vision");
    assert!(
        out.events
            .iter()
            .any(|e| e.cause == ModeCause::VisionRejected && e.detail.contains("gate"))
    );
    l.q = Configuration::from_vector(l.q.as_vector() + out.rate * config.dt);
    l.time += config.dt;
    // Half a second blind: the gate has opened to 3.5 mm, and the same offset is taken.
    for _ in 0..29 {
        l.step(&t, false);
    }
    let (gate, _) = l.controller.vision_gates(l.time);
    assert!((gate - 3.5e-3).abs() < 1e-4, "{gate}");
    let off = l.vision() * Pose::translation_z(1.5e-3);
    let out = l.controller.step(l.time, &l.q, Some(&off), &t).unwrap();
    assert!(out.vision.is_some(), "{:?}", out.events);
    // Before any vision, and after long blindness, the gate is the maximum.
    let fresh = Loop::new(config);
    assert_eq!(
        fresh.controller.vision_gates(0.0),
        (
            config.max_vision_jump_position,
            config.max_vision_jump_angle
        )
    );
}

#[test]
fn limits_hold_whatever_the_target() {
    let config = ControllerConfig::default();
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
        for i in 0..400 {
            // Alternate blind stretches so every mode is exercised.
            let out = l.step(target, (i / 50) % 3 != 2);
            let twist = jacobian(
                &geometry,
                &Configuration::from_vector(l.q.as_vector() - out.rate * config.dt),
            ) * out.rate;
            assert!(
                twist.fixed_rows::<3>(0).norm() <= lim.max_tip_speed * (1.0 + 1e-9),
                "target {k} cycle {i}"
            );
            assert!(twist.fixed_rows::<3>(3).norm() <= lim.max_tip_angular_speed * (1.0 + 1e-9));
            for j in 0..6 {
                assert!(
                    out.rate[j].abs() <= lim.max_rate[j] * (1.0 + 1e-9),
                    "target {k} cycle {i} joint {j}"
                );
                let [lo, hi] = bounds[j];
                assert!(
                    l.q.as_vector()[j] >= lo - 1e-12 && l.q.as_vector()[j] <= hi + 1e-12,
                    "joint {j} left its limits"
                );
            }
        }
    }
}

#[test]
fn bad_settings_and_inputs_are_errors() {
    let (tc_t_ll, wm_t_tip) = registration();
    let g = ManipulatorGeometry::default();
    let bad = ControllerConfig {
        dt: 0.0,
        ..ControllerConfig::default()
    };
    assert!(matches!(
        PoseController::new(bad, g, tc_t_ll, wm_t_tip),
        Err(ControlError::Config { field: "dt", .. })
    ));
    // P·dt = 1.67: as given, a loop that overshoots every cycle is refused, naming the
    // numbers; derived, the gain is capped at what the period allows (P·dt = 0.5).
    let bad = ControllerConfig {
        p_v: 100.0,
        gains: crate::control::GainMode::Fixed,
        ..ControllerConfig::default()
    };
    match PoseController::new(bad, g, tc_t_ll, wm_t_tip) {
        Err(e @ ControlError::Config { field: "p_v", .. }) => {
            let e = e.to_string();
            assert!(e.contains("P 100.0/s") && e.contains("60.0 Hz"), "{e}");
        }
        other => panic!("{:?}", other.err()),
    }
    let capped = PoseController::new(
        ControllerConfig {
            gains: crate::control::GainMode::Derived,
            ..bad
        },
        g,
        tc_t_ll,
        wm_t_tip,
    )
    .unwrap();
    assert!(
        (capped.gains().p_v - 30.0).abs() < 1e-9,
        "{:?}",
        capped.gains()
    );
    assert_eq!(capped.gains().p_w, 6.0);
    // A camera the loop cannot hold is refused with its numbers.
    let late = ControllerConfig {
        camera: Some(crate::control::CameraTiming {
            period: 0.1,
            latency: 2.5,
            jitter: 0.0,
        }),
        ..ControllerConfig::default()
    };
    assert!(matches!(
        PoseController::new(late, g, tc_t_ll, wm_t_tip),
        Err(ControlError::Timing(_))
    ));
    let bad = ControllerConfig {
        min_vision_jump_position: 6e-3,
        ..ControllerConfig::default()
    };
    assert!(matches!(
        PoseController::new(bad, g, tc_t_ll, wm_t_tip),
        Err(ControlError::Config {
            field: "min_vision_jump_position",
            ..
        })
    ));
    let bad = ControllerConfig {
        vision_jump_growth: [f64::NAN, 0.0],
        ..ControllerConfig::default()
    };
    assert!(PoseController::new(bad, g, tc_t_ll, wm_t_tip).is_err());
    let mut c = PoseController::new(ControllerConfig::default(), g, tc_t_ll, wm_t_tip).unwrap();
    let q = Configuration::default_start();
    assert!(c.step(f64::NAN, &q, None, &target()).is_err());
    let nan_target = Pose::from_translation(Vector3::new(f64::NAN, 0.0, 0.0));
    assert!(c.step(0.0, &q, None, &nan_target).is_err());
}

#[test]
fn target_feed_forward_removes_the_lag_behind_a_moving_target() {
    // The target turns at 20°/s about x_tc and moves at 5 mm/s for 3 s.
    let start = target();
    let moving = |k: usize| {
        let t = k as f64 / 60.0;
        Pose::new(
            nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), 20f64.to_radians() * t)
                * start.rotation,
            start.translation + Vector3::new(0.005 * t, 0.0, 0.0),
        )
    };
    let lag = |feed_forward: f64| {
        let mut l = Loop::new(ControllerConfig {
            feed_forward,
            ..ControllerConfig::default()
        });
        for _ in 0..300 {
            l.step(&start, true);
        }
        let (mut p, mut r) = (0.0f64, 0.0f64);
        for k in 0..180 {
            let t = moving(k);
            l.step(&t, true);
            if k >= 120 {
                p = p.max(position_error(&l, &t));
                r = r.max(
                    ctwin_geometry::pose::angle_error(&l.true_tip().rotation, &t.rotation).norm(),
                );
            }
        }
        (p, r)
    };
    let (p0, r0) = lag(0.0);
    let (p1, r1) = lag(1.0);
    eprintln!(
        "lag in the last second: eq. (9) {:.3} mm / {:.2}°, with feed-forward {:.3} mm / {:.2}°",
        p0 * 1e3,
        r0.to_degrees(),
        p1 * 1e3,
        r1.to_degrees()
    );
    // Eq. (9) lags by v/P: 20°/s / 6/s ≈ 3.3°, 5 mm/s / 6/s ≈ 0.8 mm (less the dead-zones).
    assert!(r0 > 2f64.to_radians(), "{}", r0.to_degrees());
    assert!(
        r1 < r0 / 3.0 && r1 < 1f64.to_radians(),
        "{}",
        r1.to_degrees()
    );
    assert!(p1 < p0, "{p1} vs {p0}");
    assert!(
        PoseController::new(
            ControllerConfig {
                feed_forward: 1.5,
                ..ControllerConfig::default()
            },
            ManipulatorGeometry::default(),
            registration().0,
            registration().1,
        )
        .is_err()
    );
}

#[test]
fn after_an_open_loop_vision_is_judged_against_vision_not_the_nominal_model() {
    // A strict jump gate (1 mm) that the plant's mismatch exceeds in open loop.
    let config = ControllerConfig {
        max_vision_jump_position: 1e-3,
        ..ControllerConfig::default()
    };
    let t = target();
    let mut l = Loop::new(config);
    for _ in 0..300 {
        l.step(&t, true);
    }
    // An operation transition that sees the marker until its last few cycles: open loop
    // drives the nominal model, millimetres from the truth.
    l.controller.set_operation_transition(true);
    for k in 0..180 {
        l.step(&t, k < 170);
    }
    let nominal = forward_kinematics(&ManipulatorGeometry::default(), &l.q).tc_t_tip;
    let gap = (nominal.translation - l.true_tip().translation).norm();
    assert!(gap > 2e-3, "the model is off by {gap}");
    assert!(
        l.controller.anchor().is_some(),
        "anchored on the last vision"
    );
    // Back to closed loop, still blind for two cycles: predicted from the last vision; then
    // vision is accepted (judged against the nominal model it would be a 'jump').
    l.controller.set_operation_transition(false);
    for _ in 0..2 {
        assert_eq!(l.step(&t, false).mode, Mode::Predicted);
    }
    let out = l.step(&t, true);
    assert_eq!(out.mode, Mode::ClosedLoop, "{:?}", out.events);
    assert!(
        out.events
            .iter()
            .all(|e| e.cause != ModeCause::VisionRejected)
    );
    // A real jump is still refused.
    let mut far = l.vision();
    far.translation.x += 3e-3;
    let out = l.controller.step(l.time, &l.q, Some(&far), &t).unwrap();
    l.time += l.controller.config().dt;
    assert!(
        out.events
            .iter()
            .any(|e| e.cause == ModeCause::VisionRejected)
    );
    // Blind past the timeout, the anchor is gone and the next vision starts afresh.
    l.controller.set_operation_transition(true);
    for _ in 0..180 {
        l.step(&t, false);
    }
    assert!(l.controller.anchor().is_none());
    l.controller.set_operation_transition(false);
    let out = l.step(&t, true);
    assert_eq!(out.mode, Mode::ClosedLoop);
    assert!(
        out.events
            .iter()
            .all(|e| e.cause != ModeCause::VisionRejected)
    );
}

#[test]
fn a_late_cycle_predicts_over_the_time_that_really_passed() {
    // Two identical loops, moving towards a far target, then one cycle without vision: on
    // time (Δt) for one, three periods late for the other.
    let far = Pose::new(
        target().rotation,
        target().translation + Vector3::new(0.0, 0.01, 0.0),
    );
    // Eq. (10) as published, uncompensated (with delay compensation the prediction follows
    // the joints measured, not the clock).
    let run = || {
        let mut l = Loop::new(ControllerConfig {
            delay_compensation: false,
            ..ControllerConfig::default()
        });
        for _ in 0..60 {
            l.step(&target(), true);
        }
        for _ in 0..5 {
            l.step(&far, true);
        }
        l
    };
    let (mut on_time, mut late) = (run(), run());
    let anchor = *on_time.controller.anchor().unwrap();
    let dt = on_time.controller.config().dt;
    let q = on_time.q;
    let a = on_time
        .controller
        .step(on_time.time, &q, None, &far)
        .unwrap();
    let b = late
        .controller
        .step(late.time + 2.0 * dt, &q, None, &far)
        .unwrap();
    assert_eq!((a.mode, b.mode), (Mode::Predicted, Mode::Predicted));
    let moved_a = (a.current.translation - anchor.translation).norm();
    let moved_b = (b.current.translation - anchor.translation).norm();
    assert!(moved_a > 1e-5, "the arm is moving: {moved_a}");
    assert!(
        (moved_b / moved_a - 3.0).abs() < 1e-6,
        "{moved_b} vs 3 × {moved_a}"
    );
    // A cycle at or before the last one's time is refused.
    assert!(matches!(
        late.controller.step(late.time + 2.0 * dt, &q, None, &far),
        Err(ControlError::TimeNotAfter { .. })
    ));
}

#[test]
fn settings_written_before_the_gates_grew_read_as_the_fixed_gate() {
    let text = toml::to_string(&ControllerConfig::default()).unwrap();
    let mut map: toml::Table = toml::from_str(&text).unwrap();
    for key in [
        "min_vision_jump_position",
        "min_vision_jump_angle",
        "vision_jump_growth",
    ] {
        assert!(map.remove(key).is_some(), "{key}");
    }
    let old: ControllerConfig = toml::from_str(&toml::to_string(&map).unwrap()).unwrap();
    assert_eq!(old.min_vision_jump_position, old.max_vision_jump_position);
    assert_eq!(old.min_vision_jump_angle, old.max_vision_jump_angle);
    assert_eq!(old.vision_jump_growth, [0.0, 0.0]);
}

/// The same properties under the `tracking` law.
mod tracking;
