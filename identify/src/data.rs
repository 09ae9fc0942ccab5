//! What identification reads from a recording: per arm, every cycle's measured configuration
//! and the tracker's marker pose, with the setup it ran under and the load it carried.

use crate::error::IdentifyError;
use ctwin_controller::kinematics::{Configuration, ManipulatorGeometry};
use ctwin_geometry::Pose;
use ctwin_scenarios::recording::records::{CycleRecord, SETUP_TOPIC, SetupRecord, cycle_topic};
use ctwin_scenarios::spec::KnownLoad;
use std::collections::BTreeMap;
use std::path::Path;

/// One cycle of one arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// Measured configuration `ψ` (rad, m): what the actuators were commanded to.
    pub measured: Configuration,
    /// The tracker's `ll_T_wm`, when it reported the marker.
    pub ll_t_wm: Option<Pose>,
}

/// One arm's recorded run.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmRun {
    /// Where it came from (`file` and arm), for messages.
    pub source: String,
    /// The nominal geometry (the controller's model).
    pub geometry: ManipulatorGeometry,
    /// `wm_T_tip`.
    pub wm_t_tip: Pose,
    /// The registration `tc_T_ll` the controller believed.
    pub believed_tc_t_ll: Pose,
    /// The known load.
    pub load: KnownLoad,
    /// Every cycle, in stamp order.
    pub observations: Vec<Observation>,
}

impl ArmRun {
    /// Cycles in which the tracker reported the marker.
    pub fn seen(&self) -> usize {
        self.observations
            .iter()
            .filter(|o| o.ll_t_wm.is_some())
            .count()
    }
}

/// Least range of the measured bending angles (rad) and feed (m) that counts as motion.
const MIN_MOTION: (f64, f64) = (0.05, 2e-3);

/// Read every arm of the recording at `path`, checked: a known load, vision in enough cycles,
/// and motion.
pub fn read_runs(path: &Path) -> Result<Vec<ArmRun>, IdentifyError> {
    let name = path.display().to_string();
    let bad = |why: String| IdentifyError::Recording {
        path: name.clone(),
        why,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(bad("not an MCAP file (no magic at its start)".into()));
    }
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| bad(e.to_string()))?;
    let mut setup: Option<SetupRecord> = None;
    let mut cycles: BTreeMap<String, BTreeMap<u64, CycleRecord>> = BTreeMap::new();
    for message in stream {
        let m = message.map_err(|e| bad(format!("cut or corrupt: {e}")))?;
        let topic = m.channel.topic.as_str();
        if topic == SETUP_TOPIC {
            setup = Some(
                serde_json::from_slice(&m.data).map_err(|e| bad(format!("{SETUP_TOPIC}: {e}")))?,
            );
        } else if topic.ends_with("/control/cycle") {
            let r: CycleRecord =
                serde_json::from_slice(&m.data).map_err(|e| bad(format!("{topic}: {e}")))?;
            cycles
                .entry(topic.to_string())
                .or_default()
                .insert(r.stamp_ns, r);
        }
    }
    let setup = setup.ok_or_else(|| bad(format!("no setup record ({SETUP_TOPIC})")))?;
    let mut runs = Vec::new();
    for arm in &setup.arms {
        let source = format!("{name} (arm \"{}\")", arm.name);
        let load = arm.load.ok_or_else(|| IdentifyError::Recording {
            path: name.clone(),
            why: format!(
                "arm \"{}\": no known load recorded (recordings before identification existed \
                 lack it); record the run again",
                arm.name
            ),
        })?;
        let records = cycles.remove(&cycle_topic(&arm.name)).unwrap_or_default();
        let observations: Vec<Observation> = records
            .values()
            .map(|r| Observation {
                measured: Configuration::from_vector(r.measured.into()),
                ll_t_wm: r.ll_t_wm.filter(Pose::is_finite),
            })
            .collect();
        let run = ArmRun {
            source,
            geometry: arm.geometry,
            wm_t_tip: arm.wm_t_tip,
            believed_tc_t_ll: arm.tc_t_ll,
            load,
            observations,
        };
        check_run(&run)?;
        runs.push(run);
    }
    if runs.is_empty() {
        return Err(bad("the setup names no arm".into()));
    }
    Ok(runs)
}

/// Cycles with vision a run needs at least.
pub const MIN_SEEN: usize = 20;

/// A run identification can use: vision in [`MIN_SEEN`] cycles, bending and feed that moved.
pub fn check_run(run: &ArmRun) -> Result<(), IdentifyError> {
    let seen = run.seen();
    if seen < MIN_SEEN {
        return Err(IdentifyError::Unusable {
            source_name: run.source.clone(),
            why: format!(
                "vision in {seen} of {} cycles; identification needs the marker seen in at least {MIN_SEEN}",
                run.observations.len()
            ),
        });
    }
    let range = |f: &dyn Fn(&Configuration) -> f64| {
        let values = run.observations.iter().map(|o| f(&o.measured));
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        hi - lo
    };
    let bending = range(&|q| q.theta1()).max(range(&|q| q.theta2()));
    let feed = range(&|q| q.feed());
    if bending < MIN_MOTION.0 && feed < MIN_MOTION.1 {
        return Err(IdentifyError::Unusable {
            source_name: run.source.clone(),
            why: format!(
                "no motion: bending angles span {:.2}° and the feed {:.2} mm; identification \
                 needs a path that moves the arm (e.g. scenarios/identify-excitation.toml)",
                bending.to_degrees(),
                feed * 1e3
            ),
        });
    }
    if let Some(bad) = run
        .observations
        .iter()
        .position(|o| !o.measured.is_finite())
    {
        return Err(IdentifyError::Unusable {
            source_name: run.source.clone(),
            why: format!("cycle {bad}: measured configuration not finite"),
        });
    }
    let l = &run.load;
    if !(l.tip_mass_kg.is_finite()
        && l.tip_mass_kg >= 0.0
        && l.gravity_ll.iter().all(|g| g.is_finite()))
    {
        return Err(IdentifyError::Unusable {
            source_name: run.source.clone(),
            why: "known load not finite".into(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctwin_controller::kinematics::ManipulatorGeometry;

    /// A run of `n` cycles, bending `θ1` by `sweep` rad over them, seen in the first `seen`.
    fn run(n: usize, sweep: f64, seen: usize) -> ArmRun {
        ArmRun {
            source: "test".into(),
            geometry: ManipulatorGeometry::default(),
            wm_t_tip: Pose::identity(),
            believed_tc_t_ll: Pose::identity(),
            load: KnownLoad {
                tip_mass_kg: 0.02,
                gravity_ll: [0.0, 9.81, 0.0],
            },
            observations: (0..n)
                .map(|k| Observation {
                    measured: Configuration::new(
                        0.0,
                        0.04,
                        0.3 + sweep * k as f64 / n.max(1) as f64,
                        0.0,
                        0.5,
                        0.0,
                    ),
                    ll_t_wm: (k < seen).then(|| Pose::translation_z(0.06)),
                })
                .collect(),
        }
    }

    #[test]
    fn a_run_that_moves_and_is_seen_is_usable() {
        assert!(check_run(&run(100, 0.5, 100)).is_ok());
    }

    #[test]
    fn no_vision_one_pose_and_no_motion_are_refused_with_their_reason() {
        let e = check_run(&run(100, 0.5, 3)).unwrap_err().to_string();
        assert!(e.contains("vision in 3 of 100 cycles"), "{e}");
        let e = check_run(&run(1, 0.0, 1)).unwrap_err().to_string();
        assert!(e.contains("vision in 1 of 1 cycles"), "{e}");
        let e = check_run(&run(100, 0.01, 100)).unwrap_err().to_string();
        assert!(e.contains("no motion"), "{e}");
        let mut bad = run(100, 0.5, 100);
        bad.load.gravity_ll[1] = f64::NAN;
        let e = check_run(&bad).unwrap_err().to_string();
        assert!(e.contains("not finite"), "{e}");
    }
}
