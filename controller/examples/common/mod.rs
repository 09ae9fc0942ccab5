//! The plug-in examples' bench: one arm whose true geometry differs from the model (3 % longer
//! segments, a 1 mm longer tip), an in-memory driver, a ray-cast stereo camera, and ctwin's
//! identical control cycle between them — the controller crate alone, as the cycle's own tests
//! run it. A square path with a 30° turn on one side, optionally a stretch in which the camera
//! does not see the marker.

use ctwin_assets::catalog::Catalog;
use ctwin_controller::control::{ArmGoal, ArmSetup, ControlCycle, ControllerConfig, Mode};
use ctwin_controller::driver::{InMemoryManipulator, ManipulatorDriver, RayCastCamera, Timestamp};
use ctwin_controller::kinematics::{
    Configuration, ManipulatorGeometry, forward_kinematics, solve_ik,
};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_tracker::MarkerPoseSource;
use nalgebra::{Rotation3, Vector3};

/// Control period (s).
pub const DT: f64 = 1.0 / 60.0;

/// What a demo run measured against the true tip (after its first half second).
#[derive(Debug)]
pub struct DemoFigures {
    /// Mean and largest position error (m).
    pub position: [f64; 2],
    /// Mean and largest orientation error (rad).
    pub orientation: [f64; 2],
    /// Frames fed back from vision (closed loop).
    pub closed_loop_frames: usize,
    /// Frames the controller said it ran in open loop.
    pub open_loop_frames: usize,
    /// The law the cycle's controller named.
    pub law: String,
}

/// The bench's arm: marker 3, the default model, the endoscope 60 mm to the side.
pub fn arm_setup(controller: Option<&str>) -> ArmSetup {
    ArmSetup {
        name: "arm".into(),
        marker: Catalog::committed()
            .expect("the committed catalog")
            .marker(3)
            .expect("marker 3"),
        geometry: ManipulatorGeometry::default(),
        tc_t_ll: tc_t_ll(),
        wm_t_tip: Pose::translation_z(0.0105),
        config: ControllerConfig::default(),
        controller: controller.map(str::to_string),
    }
}

fn tc_t_ll() -> Pose {
    Pose::looking_at(
        Vector3::new(-0.035, 0.0, 0.1),
        Vector3::new(0.025, 0.0, 0.1),
        Vector3::y(),
    )
    .expect("a valid camera pose")
}

fn plant() -> ManipulatorGeometry {
    let mut g = ManipulatorGeometry::default();
    g.segment1_length *= 1.03;
    g.segment2_length *= 1.03;
    g.tip_offset += 1e-3;
    g
}

/// The target at time `t` (s): a 6 mm square in the y–z plane at 6 mm/s (once round in 4 s),
/// the tip turning 30° about x_tc along its second side and back along its fourth.
pub fn target(t: f64) -> Pose {
    let side = 0.006;
    let s = (t * 0.006).rem_euclid(4.0 * side);
    let (leg, along) = ((s / side) as usize, (s % side) / side);
    let (y, z, turn) = match leg {
        0 => (along, 0.0, 0.0),
        1 => (1.0, along, along),
        2 => (1.0 - along, 1.0, 1.0),
        _ => (0.0, 1.0 - along, 1.0 - along),
    };
    Pose::new(
        Rotation3::from_axis_angle(&Vector3::x_axis(), 30f64.to_radians() * turn),
        Vector3::new(0.0167, -0.003 + y * side, 0.1145 + z * side),
    )
}

/// Run the bench for `seconds` with the cycle's marker source `source` (`None`: ctwin's
/// tracker) and the controller `setup` names; the camera misses the marker in `blind` (s).
pub fn run(
    setup: ArmSetup,
    source: Option<Box<dyn MarkerPoseSource>>,
    seconds: f64,
    blind: std::ops::Range<f64>,
) -> Result<DemoFigures, Box<dyn std::error::Error>> {
    let rig = StereoRig::default_endoscope();
    let marker = setup.marker.clone();
    let (tc_t_ll, wm_t_tip) = (setup.tc_t_ll, setup.wm_t_tip);
    let model = setup.geometry;
    let mut cycle = match source {
        Some(source) => ControlCycle::with_marker_source(vec![setup], source)?,
        None => ControlCycle::new(rig.clone(), vec![setup], Default::default())?,
    };
    let start = solve_ik(
        &model,
        &target(0.0),
        &Configuration::default_start(),
        &Default::default(),
    )?
    .configuration;
    let mut arm = InMemoryManipulator::new("arm", model.limits, start)?;
    let mut camera = RayCastCamera::new(rig);
    let plant = plant();
    let (mut p, mut r) = (Vec::new(), Vec::new());
    let (mut closed, mut open) = (0, 0);
    let frames = (seconds / DT).round() as u64;
    for k in 0..frames {
        let t = k as f64 * DT;
        let q = arm.measured_js()?.position;
        let tip = forward_kinematics(&plant, &q).tc_t_tip;
        let seen = if blind.contains(&t) {
            Vec::new()
        } else {
            vec![(tc_t_ll.inverse() * tip * wm_t_tip.inverse(), marker.clone())]
        };
        camera.expose(Timestamp((t * 1e9).round() as u64), k, seen);
        let goal = ArmGoal {
            target: target(t),
            operation_transition: false,
        };
        let report = cycle.step(&mut camera, &mut [&mut arm], &[goal])?;
        if t >= 0.5 {
            let truth = forward_kinematics(&plant, &q).tc_t_tip;
            p.push((truth.translation - goal.target.translation).norm());
            r.push(
                ctwin_geometry::pose::angle_error(&truth.rotation, &goal.target.rotation).norm(),
            );
            match report.arms[0].output.mode {
                Mode::ClosedLoop => closed += 1,
                Mode::OpenLoop => open += 1,
                Mode::Predicted => {}
            }
        }
        arm.advance(DT);
    }
    let stats = |v: &[f64]| {
        [
            v.iter().sum::<f64>() / v.len() as f64,
            v.iter().copied().fold(0.0, f64::max),
        ]
    };
    Ok(DemoFigures {
        position: stats(&p),
        orientation: stats(&r),
        closed_loop_frames: closed,
        open_loop_frames: open,
        law: cycle
            .controller(0)
            .map_or(String::new(), |c| c.law_name().to_string()),
    })
}

/// One line of figures.
pub fn line(f: &DemoFigures) -> String {
    format!(
        "{:<14} ε_P {:.3} mm (max {:.3}), ε_R {:.2}° (max {:.2}), {} closed-loop and {} open-loop frames",
        f.law,
        f.position[0] * 1e3,
        f.position[1] * 1e3,
        f.orientation[0].to_degrees(),
        f.orientation[1].to_degrees(),
        f.closed_loop_frames,
        f.open_loop_frames
    )
}
