//! What the controller side needs before its first cycle on a robot: its client settings and
//! layout (from the robot-connection file or ctwin's own twin), the rig of the robot's
//! `camera_info`, and the suture task's session.

use super::super::suture::SutureSession;
use super::RobotTarget;
use crate::spec::{LoopSpec, SutureSpec};
use ctwin_geometry::camera::StereoRig;
use ctwin_hil::client::{ClientConfig, RobotClient};
use ctwin_hil::layout::RobotLayout;
use std::time::Duration;

/// The controller side's layout, client settings and which arms to enable and home: from
/// the robot-connection file when there is one, else ctwin's own twin under the namespace
/// and domain given.
pub(super) fn client_side(
    spec: &LoopSpec,
    target: &RobotTarget,
) -> anyhow::Result<(RobotLayout, ClientConfig, Vec<bool>)> {
    let arm_names: Vec<String> = spec.arms.iter().map(|a| a.name.clone()).collect();
    Ok(match &target.config {
        None => (
            RobotLayout::new(&target.namespace, arm_names)?,
            ClientConfig {
                domain: target.domain,
                ..ClientConfig::default()
            },
            vec![false; spec.arms.len()],
        ),
        Some(c) => {
            let arms = c.for_arms(&arm_names).map_err(anyhow::Error::msg)?;
            (
                RobotLayout::configured(c, &arm_names)?,
                ClientConfig {
                    domain: c.transport.domain,
                    mode: c.transport.mode,
                    frame_timeout: c.transport.lost_after,
                    sync_slop: c.camera.sync_slop,
                    lock_step: c.camera.lock_step,
                    // Free-running, the cycle takes the frames that have come and keeps
                    // its own period (see `RobotLoop::pace`).
                    cycle_period: Some(Duration::ZERO),
                    commands: arms.iter().map(|a| a.command).collect(),
                    tls: c.transport.tls.clone(),
                    ..ClientConfig::default()
                },
                arms.iter().map(|a| a.enable).collect(),
            )
        }
    })
}

/// The rig of the robot's `camera_info`, and how it differs from the scenario's (each
/// difference printed).
pub(super) fn wire_rig(
    spec: &LoopSpec,
    client: &RobotClient,
    timeout: Duration,
) -> anyhow::Result<(StereoRig, Vec<String>)> {
    let wire = client.camera_info_rig(timeout)?;
    let differ = spec.tracker_rig.disagreements(&wire);
    for d in &differ {
        eprintln!("calibration: the robot's camera_info and the scenario's rig differ: {d}");
    }
    Ok((wire, differ))
}

/// The suture task's session on the controller's side (two arms).
pub(super) fn suture_session(spec: &LoopSpec, s: &SutureSpec) -> anyhow::Result<SutureSession> {
    anyhow::ensure!(
        spec.arms.len() == 2,
        "the suture needs two arms, the scenario has {}",
        spec.arms.len()
    );
    SutureSession::new(
        s,
        [
            spec.arms[0].params.world_t_tc,
            spec.arms[1].params.world_t_tc,
        ],
        [spec.arms[0].params.geometry, spec.arms[1].params.geometry],
    )
}
