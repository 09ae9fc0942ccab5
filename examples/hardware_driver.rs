//! A skeleton of the two drivers a lab writes to run ctwin's control cycle on its own robot:
//! a [`ManipulatorDriver`] for the continuum arm's controller box and a [`StereoFrameSource`]
//! for the endoscope's capture card. Only `ctwin-controller` is used: no simulator, no
//! renderer, no wgpu — this is what runs next to the hardware.
//!
//! Replace the `todo`-marked bodies with your device's I/O. As shipped, the "device" is an
//! in-process stand-in (the arm holds still, the camera sends blank frames) so that the
//! example builds and runs end to end:
//!
//! ```sh
//! cargo run --release -p ctwin-controller --example hardware_driver
//! ```
//!
//! It prints what each cycle did: with no marker in view the tracker reports it lost and the
//! controller runs open loop (the nominal inverse kinematics of the target), as it would on
//! the robot until the marker comes into view.

use ctwin_assets::catalog::Catalog;
use ctwin_controller::DriverError;
use ctwin_controller::control::{ArmGoal, ArmSetup, ControlCycle, ControllerConfig};
use ctwin_controller::driver::{
    JointState, ManipulatorDriver, StereoFrame, StereoFrameSource, Timestamp,
    check_position_command,
};
use ctwin_controller::kinematics::{Configuration, ConfigurationRate, ManipulatorGeometry};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::{GreyImage, Rect};
use ctwin_tracker::TrackerConfig;
use nalgebra::Vector3;
use std::time::{Duration, Instant};

/// The arm's controller box. A real driver holds the connection (CAN, EtherCAT, a serial
/// port, a ROS 2 client) and converts between the box's units and ctwin's SI configuration
/// `ψ = [φ, d, θ1, δ1, θ2, δ2]` (rad, m).
struct ArmBox {
    name: String,
    geometry: ManipulatorGeometry,
    /// Stand-in for the encoders.
    position: Configuration,
    started: Instant,
}

impl ManipulatorDriver for ArmBox {
    fn name(&self) -> &str {
        &self.name
    }

    /// Read the encoders. Stamp with the clock the camera's frames use (or one you convert
    /// to it): the cycle's time comes from the frames, and `measured_js` is read right after.
    fn measured_js(&mut self) -> Result<JointState, DriverError> {
        // todo: read the box; map its errors to DriverError::Device.
        Ok(JointState {
            stamp: Timestamp(self.started.elapsed().as_nanos() as u64),
            position: self.position,
            velocity: None,
        })
    }

    /// A position set-point. Refuse what is not finite or outside the limits; never clamp
    /// silently.
    fn servo_jp(&mut self, goal: &Configuration) -> Result<(), DriverError> {
        check_position_command(&self.geometry.limits, goal)?;
        // todo: send the set-point.
        self.position = *goal;
        Ok(())
    }

    /// A velocity set-point, held until the next command: the cycle commands one every frame.
    /// A real box should also stop the arm when commands stop coming (a watchdog).
    fn servo_jv(&mut self, rate: &ConfigurationRate) -> Result<(), DriverError> {
        if !rate.0.iter().all(|v| v.is_finite()) {
            return Err(DriverError::NonFinite { what: "servo_jv" });
        }
        // todo: send the rate.
        Ok(())
    }
}

/// The endoscope's capture card.
struct CaptureCard {
    /// The calibration of this endoscope (load yours with `ctwin_geometry::camera::load_rig`).
    rig: StereoRig,
    sequence: u64,
    started: Instant,
}

impl StereoFrameSource for CaptureCard {
    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    /// A camera with a region-of-interest read-out can honour this and send only these
    /// pixels; most send whole frames and ignore it, as this one does.
    fn request_regions(&mut self, _regions: &[Rect; 2]) {}

    /// Wait for the next synchronised pair, at most one period: `Ok(None)` when it did not
    /// come in time (the cycle then runs on the prediction), never a stale frame twice.
    fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError> {
        // todo: grab both lenses, convert to grey once (GreyImage::from_luma for a mono
        // sensor, from_rgb for a colour one) and stamp at mid-exposure.
        std::thread::sleep(Duration::from_millis(5));
        let (w, h) = (self.rig.left.width, self.rig.left.height);
        let blank = GreyImage::new(
            w,
            h,
            Rect {
                x0: 0,
                y0: 0,
                x1: w as i32,
                y1: h as i32,
            },
            vec![0.5; (w * h) as usize],
        )
        .map_err(|e| DriverError::Device(e.to_string()))?;
        let frame = StereoFrame::new(
            Timestamp(self.started.elapsed().as_nanos() as u64),
            self.sequence,
            blank.clone(),
            blank,
        )?;
        self.sequence += 1;
        Ok(Some(frame))
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let started = Instant::now();
    let geometry = ManipulatorGeometry::default();
    let mut arm = ArmBox {
        name: "psm1".into(),
        geometry,
        position: Configuration::new(0.0, 0.04, 0.3, 0.0, 0.3, std::f64::consts::PI),
        started,
    };
    let mut camera = CaptureCard {
        rig: StereoRig::default_endoscope(),
        sequence: 0,
        started,
    };
    // What the cycle needs to know of the arm: its marker, the model, the registration
    // `tc_T_ll` of the endoscope to the trocar (measured, e.g. with an optical tracker, or
    // identified) and the marker's installation `wm_T_tip`.
    let setup = ArmSetup {
        name: arm.name.clone(),
        marker: Catalog::committed()?.marker(3)?,
        geometry,
        tc_t_ll: Pose::looking_at(
            Vector3::new(-0.035, 0.0, 0.1),
            Vector3::new(0.025, 0.0, 0.1),
            Vector3::y(),
        )
        .ok_or("degenerate camera pose")?,
        wm_t_tip: Pose::translation_z(0.0105),
        config: ControllerConfig::default(),
        controller: None,
    };
    let mut cycle = ControlCycle::new(camera.rig.clone(), vec![setup], TrackerConfig::default())?;
    let goal = [ArmGoal {
        target: Pose::from_translation(Vector3::new(0.0167, 0.0, 0.1175)),
        operation_transition: false,
    }];
    for _ in 0..5 {
        let report = cycle.step(&mut camera, &mut [&mut arm], &goal)?;
        let a = &report.arms[0];
        println!(
            "t = {:.3} s, frame {:?}: {:?}, marker {:?}, mode {:?}, ψ̇ = {:.3?}",
            report.time,
            report.sequence,
            report.outcome,
            a.estimate.as_ref().map(|e| e.status),
            a.output.mode,
            a.output.rate.as_slice()
        );
    }
    Ok(())
}
