//! Open loop without the camera: the simulated arm driven by the controller in open loop,
//! frame by frame, exactly as `ctwin run` drives it (same controller, same stamps, same
//! driver calls), but nothing rendered or tracked — open loop never looks at the images. It
//! gives a plant's open-loop figures in seconds instead of minutes, which is what comparing
//! an identified plant with the true one, or calibrating the default plant against the
//! paper's Table I, needs many times over.

use anyhow::Context;
use ctwin_controller::control::{ControllerConfig, PoseController};
use ctwin_controller::driver::{ManipulatorDriver, Timestamp};
use ctwin_controller::kinematics::ConfigurationRate;
use ctwin_scenarios::spec::ArmSpec;
use ctwin_scenarios::stats::{following_error, pose_gap};
use ctwin_twin::{TwinArm, wm_t_tip};

/// Open-loop following error of one arm over its targets after `settle` frames: mean and
/// standard deviation of position (m) and orientation (rad), as `ctwin run` reports them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OpenLoopFigures {
    /// ε_P mean and std (m).
    pub position: [f64; 2],
    /// ε_R mean and std (rad).
    pub orientation: [f64; 2],
    /// Largest position error (m).
    pub max_position: f64,
}

/// Run `arm` open loop at period `dt` over its targets; statistics from frame `settle` on.
pub fn open_loop_figures(arm: &ArmSpec, dt: f64, settle: usize) -> anyhow::Result<OpenLoopFigures> {
    let first = arm
        .targets
        .first()
        .context("the arm needs at least one target")?;
    let mut twin_arm = TwinArm::new(&arm.name, &arm.params, arm.marker_id, arm.load_kg, first)?;
    // Open loop ignores the registration; any pose does.
    let mut controller = PoseController::new(
        ControllerConfig { dt, ..arm.control },
        arm.params.geometry,
        ctwin_geometry::Pose::identity(),
        wm_t_tip(&arm.params),
    )?;
    controller.set_operation_transition(true);
    let mut samples = Vec::with_capacity(arm.targets.len());
    for (k, target) in arm.targets.iter().enumerate() {
        let truth = twin_arm.true_tip()?;
        // The stamps and seconds of the twin's camera and the control cycle.
        let stamp = Timestamp((k as f64 * dt * 1e9).round() as u64);
        let time = stamp.0 as f64 * 1e-9;
        let driver = twin_arm.driver();
        let measured = driver.measured_js()?;
        let out = controller.step(time, &measured.position, None, target)?;
        driver.servo_jv(&ConfigurationRate(out.rate))?;
        twin_arm.advance(dt)?;
        samples.push(ctwin_scenarios::record::Sample {
            time,
            target: *target,
            truth,
            vision: None,
            mode: out.mode,
            pixels: 0,
            configuration: measured.position,
            rate: out.rate.into(),
            loss: None,
            truth_at_frame: None,
        });
    }
    let after = samples
        .get(settle..)
        .filter(|s| !s.is_empty())
        .unwrap_or(&samples);
    let (position, orientation) = following_error(after);
    let max_position = after
        .iter()
        .map(|s| pose_gap(&s.target, &s.truth).0)
        .fold(0.0, f64::max);
    Ok(OpenLoopFigures {
        position,
        orientation,
        max_position,
    })
}
