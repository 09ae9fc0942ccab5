//! The twin of a run and the controller's view of its arms.

use crate::spec::{LoopSpec, OCCLUDER_TRANSIT_S};
use anyhow::Context;
use ctwin_assets::catalog::Catalog;
use ctwin_controller::control::{ArmSetup, ControllerConfig};
use ctwin_twin::{KeyOverMarker, Twin, TwinArm, TwinCamera, TwinTask, wm_t_tip};
use std::ops::Range;

/// Lateral offset (m) of the occluding key in frame `k`: 0 over the window, sliding from (and
/// back to) 20 mm to the side during `transit` frames before and after; `None` when it is out
/// of view.
fn occluder_offset(window: &Range<usize>, transit: usize, k: usize) -> Option<f64> {
    const SPAN: f64 = 0.02;
    let t = transit.max(1) as f64;
    if window.contains(&k) {
        Some(0.0)
    } else if k < window.start && window.start - k <= transit {
        Some(-SPAN * (window.start - k) as f64 / t)
    } else if k >= window.end && k - window.end < transit {
        Some(SPAN * (k - window.end + 1) as f64 / t)
    } else {
        None
    }
}

/// The controller's view of each arm of `spec`: marker, model, registration, settings (its
/// period the run's).
pub fn arm_setups(spec: &LoopSpec) -> anyhow::Result<Vec<ArmSetup>> {
    let catalog = Catalog::committed()?;
    spec.arms
        .iter()
        .enumerate()
        .map(|(k, a)| {
            Ok(ArmSetup {
                name: a.name.clone(),
                marker: catalog.marker(a.marker_id)?,
                geometry: a.params.geometry,
                tc_t_ll: spec.registration(k).context("arm index")?,
                wm_t_tip: wm_t_tip(&a.params),
                config: ControllerConfig {
                    dt: spec.dt,
                    ..a.control
                },
                controller: a.controller.clone(),
            })
        })
        .collect()
}

/// The twin of `spec` (each arm settled at the IK of its first target, the suture's task
/// world when there is one) and the controller's setups of its arms.
pub fn build_twin(spec: &LoopSpec) -> anyhow::Result<(Twin, Vec<ArmSetup>)> {
    build_twin_on(spec, None)
}

/// [`build_twin`], its camera rendering on `gpu` when given (a window's device).
pub fn build_twin_on(
    spec: &LoopSpec,
    gpu: Option<ctwin_render::GpuContext>,
) -> anyhow::Result<(Twin, Vec<ArmSetup>)> {
    anyhow::ensure!(!spec.arms.is_empty(), "a run needs at least one arm");
    let mut twin_arms = Vec::with_capacity(spec.arms.len());
    for a in &spec.arms {
        let first = a
            .targets
            .first()
            .with_context(|| format!("arm \"{}\" needs at least one target", a.name))?;
        let arm = TwinArm::new(&a.name, &a.params, a.marker_id, a.load_kg, first)?;
        twin_arms.push(if spec.suture.is_some() {
            arm.with_gripper()
        } else {
            arm
        });
    }
    let setups = arm_setups(spec)?;
    let camera = match gpu {
        Some(gpu) => {
            TwinCamera::with_gpu(gpu, spec.rig.clone(), spec.tracker_rig.clone(), spec.render)?
        }
        None => TwinCamera::new(spec.rig.clone(), spec.tracker_rig.clone(), spec.render)?,
    };
    let mut twin = Twin::new(twin_arms, camera, spec.world_t_ll, spec.dt, spec.seed);
    if let Some(clock) = spec.camera_clock {
        twin = twin.with_camera_clock(clock)?;
    }
    if let Some(s) = &spec.suture {
        anyhow::ensure!(spec.arms.len() == 2, "a suture needs two arms");
        let world =
            ctwin_sim::task::TaskWorld::new(s.physics, &s.world_t_nd_start(), 2)?.with_stand();
        twin = twin.with_task(TwinTask::new(world));
    }
    Ok((twin, setups))
}

/// The hex key over a marker in frame `k` of `spec`, if any.
pub fn occluder_in_frame(spec: &LoopSpec, k: usize) -> Option<KeyOverMarker> {
    let transit = (OCCLUDER_TRANSIT_S / spec.dt).round() as usize;
    spec.occlusion.as_ref().and_then(|o| {
        occluder_offset(&o.frames, transit, k).map(|offset| KeyOverMarker { arm: o.arm, offset })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_key_slides_in_covers_the_window_and_slides_out() {
        let window = 100..160;
        assert_eq!(occluder_offset(&window, 15, 84), None);
        assert_eq!(occluder_offset(&window, 15, 85), Some(-0.02));
        assert!((occluder_offset(&window, 15, 92).unwrap() + 0.02 * 8.0 / 15.0).abs() < 1e-15);
        assert!(
            window
                .clone()
                .all(|k| occluder_offset(&window, 15, k) == Some(0.0))
        );
        assert!((occluder_offset(&window, 15, 160).unwrap() - 0.02 / 15.0).abs() < 1e-15);
        assert_eq!(occluder_offset(&window, 15, 174), Some(0.02));
        assert_eq!(occluder_offset(&window, 15, 175), None);
    }
}
