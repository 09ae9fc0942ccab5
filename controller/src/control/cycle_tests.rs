//! The control cycle through the driver traits alone, on frames ray-cast without the renderer
//! (`tracker::synthetic`): an ideal manipulator whose true geometry differs from the model, a
//! camera that draws the marker where the true tip is. Closed loop removes the model's error;
//! stale frames are dropped, missing frames are bridged by the prediction, two arms keep their
//! markers apart.

use super::cycle::*;
use super::{ArmGoal, ArmSetup, ControllerConfig, Mode};
use crate::driver::{
    InMemoryManipulator, ManipulatorDriver, RayCastCamera, StereoFrame, StereoFrameSource,
};
use crate::driver::{JointState, Timestamp};
use crate::error::{CycleError, DriverError};
use crate::kinematics::{Configuration, ManipulatorGeometry, forward_kinematics, solve_ik};
use ctwin_assets::catalog::{Catalog, MarkerDesign};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::Rect;
use ctwin_tracker::TrackerConfig;
use nalgebra::Vector3;

const DT: f64 = 1.0 / 60.0;

/// 3 % longer segments and a 1 mm longer tip than the model: what open loop cannot see.
fn plant_geometry() -> ManipulatorGeometry {
    let mut g = ManipulatorGeometry::default();
    g.segment1_length *= 1.03;
    g.segment2_length *= 1.03;
    g.tip_offset += 1e-3;
    g
}

/// The endoscope 50 mm to the −x side of the workspace looking along +x_tc, image-down +y_tc:
/// the marker's axis lies across the line of sight.
fn tc_t_ll() -> Pose {
    Pose::looking_at(
        Vector3::new(-0.035, 0.0, 0.1),
        Vector3::new(0.025, 0.0, 0.1),
        Vector3::y(),
    )
    .unwrap()
}

fn wm_t_tip() -> Pose {
    Pose::translation_z(0.0105)
}

fn marker(id: u32) -> MarkerDesign {
    Catalog::committed().unwrap().marker(id).unwrap()
}

fn setup(name: &str, id: u32) -> ArmSetup {
    ArmSetup {
        name: name.into(),
        marker: marker(id),
        geometry: ManipulatorGeometry::default(),
        tc_t_ll: tc_t_ll(),
        wm_t_tip: wm_t_tip(),
        config: ControllerConfig::default(),
        controller: None,
    }
}

fn target(y: f64) -> Pose {
    Pose::from_translation(Vector3::new(0.0167, y, 0.1175))
}

/// A camera that shows, in its next frame, each marker where the true tip of its arm is; it
/// honours the regions asked for (a region read-out), as the twin's renderer does.
struct SyntheticCamera {
    rig: StereoRig,
    camera: RayCastCamera,
}

impl SyntheticCamera {
    fn new() -> Self {
        Self {
            rig: StereoRig::default_endoscope(),
            camera: RayCastCamera::new(StereoRig::default_endoscope()),
        }
    }

    fn requests(&self) -> &[[Rect; 2]] {
        self.camera.requests()
    }

    fn expose(
        &mut self,
        stamp: Timestamp,
        sequence: u64,
        arms: &[(&Configuration, &MarkerDesign)],
    ) {
        let plant = plant_geometry();
        let ll_t_wm = arms
            .iter()
            .map(|(q, d)| {
                let tip = forward_kinematics(&plant, q).tc_t_tip;
                (
                    tc_t_ll().inverse() * tip * wm_t_tip().inverse(),
                    (*d).clone(),
                )
            })
            .collect();
        self.camera.expose(stamp, sequence, ll_t_wm);
    }
}

impl StereoFrameSource for SyntheticCamera {
    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    fn request_regions(&mut self, regions: &[Rect; 2]) {
        self.camera.request_regions(regions);
    }

    fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError> {
        self.camera.next_stereo_frame()
    }
}

fn arm_at(target: &Pose) -> InMemoryManipulator {
    let g = ManipulatorGeometry::default();
    let start = solve_ik(
        &g,
        target,
        &Configuration::default_start(),
        &Default::default(),
    )
    .unwrap()
    .configuration;
    InMemoryManipulator::new("arm", g.limits, start).unwrap()
}

fn position(js: &JointState) -> Configuration {
    js.position
}

fn true_error(arm: &mut InMemoryManipulator, target: &Pose) -> f64 {
    let q = position(&arm.measured_js().unwrap());
    (forward_kinematics(&plant_geometry(), &q)
        .tc_t_tip
        .translation
        - target.translation)
        .norm()
}

fn stamp(k: u64) -> Timestamp {
    Timestamp((k as f64 * DT * 1e9).round() as u64)
}

/// One arm of marker 3 at the nominal IK of `t`, the camera, and their cycle.
fn one_arm(t: &Pose) -> (InMemoryManipulator, SyntheticCamera, ControlCycle) {
    let camera = SyntheticCamera::new();
    let cycle = ControlCycle::new(
        camera.rig.clone(),
        vec![setup("arm", 3)],
        TrackerConfig::default(),
    )
    .unwrap();
    (arm_at(t), camera, cycle)
}

#[test]
fn the_cycle_closes_the_loop_through_the_traits_alone() {
    let t = target(0.0);
    let design = marker(3);
    let (mut arm, mut camera, mut cycle) = one_arm(&t);
    let open_error = true_error(&mut arm, &t);
    let goal = [ArmGoal {
        target: t,
        operation_transition: false,
    }];
    for k in 0..45 {
        let q = position(&arm.measured_js().unwrap());
        camera.expose(stamp(k), k, &[(&q, &design)]);
        let report = cycle.step(&mut camera, &mut [&mut arm], &goal).unwrap();
        assert_eq!(report.outcome, CycleOutcome::Stepped);
        assert_eq!(report.sequence, Some(k));
        assert!((report.time - k as f64 * DT).abs() < 1e-9);
        arm.advance(DT);
    }
    let closed_error = true_error(&mut arm, &t);
    eprintln!(
        "cycle on synthetic frames: {:.2} mm open loop, {:.3} mm after 0.75 s closed loop",
        open_error * 1e3,
        closed_error * 1e3
    );
    assert!(open_error > 2e-3, "{open_error}");
    assert!(closed_error < 0.5e-3, "{closed_error}");
    assert_eq!(cycle.controller(0).unwrap().mode(), Mode::ClosedLoop);
    assert_eq!(cycle.counters().stepped, 45);
    // After the first frame the cycle asks only for the marker's region.
    let first = camera.requests()[0][0];
    let later = camera.requests()[44][0];
    assert_eq!((first.width(), first.height()), (1920, 1080));
    assert!(later.width() < 400 && later.height() < 400, "{later:?}");
}

#[test]
fn two_arms_keep_their_markers_and_converge() {
    let (ta, tb) = (target(-0.009), target(0.009));
    let (da, db) = (marker(3), marker(59));
    let (mut a, mut b) = (arm_at(&ta), arm_at(&tb));
    let mut camera = SyntheticCamera::new();
    let mut cycle = ControlCycle::new(
        camera.rig.clone(),
        vec![setup("left", 3), setup("right", 59)],
        TrackerConfig::default(),
    )
    .unwrap();
    let goals = [
        ArmGoal {
            target: ta,
            operation_transition: false,
        },
        ArmGoal {
            target: tb,
            operation_transition: false,
        },
    ];
    let plant = plant_geometry();
    for k in 0..45 {
        let (qa, qb) = (
            position(&a.measured_js().unwrap()),
            position(&b.measured_js().unwrap()),
        );
        camera.expose(stamp(k), k, &[(&qa, &da), (&qb, &db)]);
        let r = cycle
            .step(&mut camera, &mut [&mut a, &mut b], &goals)
            .unwrap();
        // Each arm's vision is its own true tip, never the other's.
        for (arm, q) in r.arms.iter().zip([qa, qb]) {
            if let Some(v) = arm.output.vision {
                let truth = forward_kinematics(&plant, &q).tc_t_tip;
                assert!(
                    (v.translation - truth.translation).norm() < 0.5e-3,
                    "frame {k}"
                );
            }
        }
        assert_eq!(r.arms[0].estimate.as_ref().unwrap().id, 3);
        assert_eq!(r.arms[1].estimate.as_ref().unwrap().id, 59);
        a.advance(DT);
        b.advance(DT);
    }
    assert!(true_error(&mut a, &ta) < 0.5e-3);
    assert!(true_error(&mut b, &tb) < 0.5e-3);
    assert_eq!(cycle.arm_names().collect::<Vec<_>>(), vec!["left", "right"]);
}

#[test]
fn bad_cycles_are_errors() {
    let rig = StereoRig::default_endoscope();
    assert_eq!(
        ControlCycle::new(rig.clone(), vec![], TrackerConfig::default()).err(),
        Some(CycleError::NoArms)
    );
    assert!(matches!(
        ControlCycle::new(
            rig.clone(),
            vec![setup("a", 3), setup("a", 4)],
            TrackerConfig::default()
        ),
        Err(CycleError::DuplicateArm(_))
    ));
    assert!(matches!(
        ControlCycle::new(
            rig.clone(),
            vec![setup("a", 3), setup("b", 3)],
            TrackerConfig::default()
        ),
        Err(CycleError::Tracker(_))
    ));
    let mut slow = setup("b", 4);
    slow.config.dt = 0.02;
    assert!(matches!(
        ControlCycle::new(
            rig.clone(),
            vec![setup("a", 3), slow],
            TrackerConfig::default()
        ),
        Err(CycleError::Periods { .. })
    ));
    let mut cycle =
        ControlCycle::new(rig.clone(), vec![setup("a", 3)], TrackerConfig::default()).unwrap();
    let mut camera = SyntheticCamera::new();
    assert!(matches!(
        cycle.step(&mut camera, &mut [], &[]),
        Err(CycleError::ArmCount { .. })
    ));
    // The end of the stream is the source's error.
    let mut ended = crate::driver::InMemoryStereoSource::new(rig, []);
    let mut arm = arm_at(&target(0.0));
    let goal = [ArmGoal {
        target: target(0.0),
        operation_transition: false,
    }];
    assert_eq!(
        cycle.step(&mut ended, &mut [&mut arm], &goal).err(),
        Some(CycleError::Source(DriverError::EndOfStream))
    );
}

/// A driver whose next `measured_js` or `servo_jv` fails once, as the faults say.
struct Flaky<'a> {
    arm: &'a mut InMemoryManipulator,
    fail_measured: Option<DriverError>,
    fail_servo: Option<DriverError>,
    sent: Vec<nalgebra::Vector6<f64>>,
}

impl ManipulatorDriver for Flaky<'_> {
    fn name(&self) -> &str {
        "flaky"
    }
    fn measured_js(&mut self) -> Result<JointState, DriverError> {
        match self.fail_measured.take() {
            Some(e) => Err(e),
            None => self.arm.measured_js(),
        }
    }
    fn servo_jp(&mut self, goal: &Configuration) -> Result<(), DriverError> {
        self.arm.servo_jp(goal)
    }
    fn servo_jv(&mut self, rate: &crate::kinematics::ConfigurationRate) -> Result<(), DriverError> {
        self.sent.push(rate.0);
        match self.fail_servo.take() {
            Some(e) => Err(e),
            None => self.arm.servo_jv(rate),
        }
    }
}

/// Every command's change from the one before it within the rate-change limit over `cycles`
/// periods (the stamps are whole nanoseconds, so a period is DT to 3e-8).
fn within_rate_change_over(rates: &[nalgebra::Vector6<f64>], cycles: &[f64]) -> bool {
    let limit = ControllerConfig::default().limits.max_rate_change;
    rates.windows(2).enumerate().all(|(i, w)| {
        let dt = DT * cycles.get(i).copied().unwrap_or(1.0);
        let ok = (0..6).all(|k| (w[1][k] - w[0][k]).abs() <= limit[k] * dt * (1.0 + 1e-6));
        if !ok {
            eprintln!("command {i} → {}: {:?} → {:?}", i + 1, w[0], w[1]);
        }
        ok
    })
}

/// [`within_rate_change_over`] one period apart.
fn within_rate_change(rates: &[nalgebra::Vector6<f64>]) -> bool {
    within_rate_change_over(rates, &[])
}

#[test]
fn a_transient_read_failure_is_held_within_the_limits_and_a_device_failure_stops() {
    let t = target(0.0);
    let design = marker(3);
    let (mut arm, mut camera, mut cycle) = one_arm(&t);
    // A target 8 mm away, so that the arm is moving when its read fails.
    let goal = [ArmGoal {
        target: target(0.008),
        operation_transition: false,
    }];
    let mut rates = Vec::new();
    for k in 0..40u64 {
        let q = position(&arm.measured_js().unwrap());
        camera.expose(stamp(k), k, &[(&q, &design)]);
        let mut flaky = Flaky {
            arm: &mut arm,
            fail_measured: (k == 20 || k == 21)
                .then(|| DriverError::Transient("measured_js timed out".into())),
            fail_servo: None,
            sent: Vec::new(),
        };
        let report = cycle.step(&mut camera, &mut [&mut flaky], &goal).unwrap();
        rates.extend(flaky.sent);
        let fault = report.arms[0].driver_fault.clone();
        assert_eq!(fault.is_some(), k == 20 || k == 21, "cycle {k}: {fault:?}");
        arm.advance(DT);
    }
    assert!(rates[19].norm() > 0.0, "the arm was moving");
    assert!(within_rate_change(&rates), "a held cycle jumped");
    // Held: slowing down, not sped up.
    assert!(rates[21].norm() < rates[19].norm());
    assert_eq!(cycle.counters().driver_faults, 2);
    assert!(true_error(&mut arm, &target(0.008)) < 1e-3);
    // A device that is gone still ends the cycle.
    let q = position(&arm.measured_js().unwrap());
    camera.expose(stamp(40), 40, &[(&q, &design)]);
    let mut gone = Flaky {
        arm: &mut arm,
        fail_measured: Some(DriverError::Device("robot lost".into())),
        fail_servo: None,
        sent: Vec::new(),
    };
    assert!(matches!(
        cycle.step(&mut camera, &mut [&mut gone], &goal),
        Err(CycleError::Driver { .. })
    ));
}

#[test]
fn a_refused_command_bounds_the_next_from_the_rate_the_device_runs() {
    let t = target(0.0);
    let design = marker(3);
    let (mut arm, mut camera, mut cycle) = one_arm(&t);
    let goal = [ArmGoal {
        target: target(0.008),
        operation_transition: false,
    }];
    let mut running: Vec<(u64, nalgebra::Vector6<f64>)> = Vec::new();
    for k in 0..30u64 {
        let q = position(&arm.measured_js().unwrap());
        camera.expose(stamp(k), k, &[(&q, &design)]);
        let refused = (3..8).contains(&k);
        let mut flaky = Flaky {
            arm: &mut arm,
            fail_measured: None,
            fail_servo: refused.then(|| DriverError::Transient("servo_jv refused".into())),
            sent: Vec::new(),
        };
        let report = cycle.step(&mut camera, &mut [&mut flaky], &goal).unwrap();
        assert_eq!(report.arms[0].driver_fault.is_some(), refused);
        let sent = flaky.sent[0];
        // Every command, refused or not, is bounded from what the device runs: the last
        // accepted command, however many periods ago.
        let (at, last) = running
            .last()
            .copied()
            .unwrap_or((0, nalgebra::Vector6::zeros()));
        let periods = (k - at).max(1) as f64;
        assert!(
            within_rate_change_over(&[last, sent], &[periods]),
            "cycle {k}"
        );
        if !refused {
            running.push((k, sent));
        }
        arm.advance(DT);
    }
    assert_eq!(cycle.counters().driver_faults, 5);
}

#[test]
fn a_frozen_camera_is_recognised_and_its_repeated_frames_not_fed_back() {
    let t = target(0.0);
    let design = marker(3);
    let (mut arm, mut camera, mut cycle) = one_arm(&t);
    let goal = [ArmGoal {
        target: target(0.006),
        operation_transition: false,
    }];
    let mut held: Option<StereoFrame> = None;
    let mut modes = Vec::new();
    for k in 0..60u64 {
        let q = position(&arm.measured_js().unwrap());
        camera.expose(stamp(k), k, &[(&q, &design)]);
        let frozen = (20..35).contains(&k);
        let report = if frozen {
            // The camera repeats the frame it had at cycle 20, with new stamps.
            struct Repeat<'a>(&'a mut SyntheticCamera, &'a mut Option<StereoFrame>, u64);
            impl StereoFrameSource for Repeat<'_> {
                fn rig(&self) -> &StereoRig {
                    self.0.rig()
                }
                fn request_regions(&mut self, regions: &[Rect; 2]) {
                    self.0.request_regions(regions)
                }
                fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError> {
                    let fresh = self.0.next_stereo_frame()?.expect("exposed");
                    let first = self.1.get_or_insert(fresh).clone();
                    StereoFrame::new(
                        stamp(self.2),
                        self.2,
                        first.left().clone(),
                        first.right().clone(),
                    )
                    .map(Some)
                    .map_err(DriverError::from)
                }
            }
            let mut source = Repeat(&mut camera, &mut held, k);
            cycle.step(&mut source, &mut [&mut arm], &goal).unwrap()
        } else {
            cycle.step(&mut camera, &mut [&mut arm], &goal).unwrap()
        };
        modes.push(report.arms[0].output.mode);
        if frozen && k > 20 {
            assert!(
                report.arms[0].output.vision.is_none(),
                "cycle {k} fed a frozen frame back"
            );
        }
        arm.advance(DT);
    }
    assert!(cycle.counters().frozen_frames > 0);
    assert!(
        modes[21..35].iter().all(|m| *m == Mode::Predicted),
        "{modes:?}"
    );
    assert_eq!(
        modes[59],
        Mode::ClosedLoop,
        "back in closed loop after the freeze"
    );
    assert!(true_error(&mut arm, &target(0.006)) < 1e-3);
}

mod clock;
