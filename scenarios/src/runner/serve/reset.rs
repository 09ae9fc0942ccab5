//! The twin-only reset over the transport: what a client may ask for (`/<ns>/twin/reset`,
//! JSON in a `crtk_msgs/StringStamped`) and what the twin answers (`/<ns>/twin/reset_done`):
//! the scenario's start as it now stands, with what a controller in another language needs to
//! follow the path (registration, marker offset, geometry, limits, the targets).
//!
//! Units are SI throughout; poses are `[x, y, z, qx, qy, qz, qw]` (m, unit quaternion).

use crate::spec::LoopSpec;
use ctwin_controller::control::ArmSetup;
use ctwin_controller::driver::Timestamp;
use ctwin_geometry::Pose;
use serde::{Deserialize, Serialize};

/// The heaviest tip load a reset may ask for (kg): beyond it the rod model leaves the range it
/// was identified over.
pub const MAX_RESET_LOAD_KG: f64 = 0.5;

/// A reset request. Every field is optional: `{}` goes back to the scenario's start as served.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResetRequest {
    /// The seed of every random source (the camera's noise, the faults); the scenario's own
    /// when absent.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Every arm's tip load (kg, 0–[`MAX_RESET_LOAD_KG`]); the scenario's when absent.
    #[serde(default)]
    pub load_kg: Option<f64>,
    /// Send each arm's whole path of targets (`tc_T_tip` per frame) with the answer.
    #[serde(default)]
    pub with_targets: bool,
}

impl ResetRequest {
    /// From the request's JSON (an empty string is `{}`); a bad field is named.
    pub fn parse(json: &str) -> Result<Self, String> {
        let json = if json.trim().is_empty() { "{}" } else { json };
        let r: Self =
            serde_json::from_str(json).map_err(|e| format!("reset request \"{json}\": {e}"))?;
        if let Some(load) = r.load_kg
            && !(load.is_finite() && (0.0..=MAX_RESET_LOAD_KG).contains(&load))
        {
            return Err(format!(
                "reset request: load_kg {load} is outside 0–{MAX_RESET_LOAD_KG} kg"
            ));
        }
        Ok(r)
    }

    /// `base` with this request's seed and load.
    pub fn apply(&self, base: &LoopSpec) -> Result<LoopSpec, String> {
        let mut spec = base.clone();
        if let Some(seed) = self.seed {
            spec.seed = seed;
        }
        if let Some(load) = self.load_kg {
            for arm in &mut spec.arms {
                arm.load_kg = load;
            }
        }
        Ok(spec)
    }
}

/// The twin's answer to a reset.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ResetAnswer {
    /// The seed now in use.
    pub seed: u64,
    /// The stamp of the first state after the reset (ns on the twin's clock).
    pub stamp_ns: u64,
    /// The period (s).
    pub dt: f64,
    /// Frames of the longest arm's path (after it, the last target is held).
    pub frames: usize,
    /// Each arm, in the layout's order.
    pub arms: Vec<ArmAnswer>,
}

/// One arm as the twin now plays it, and what its controller believes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ArmAnswer {
    /// The arm's name.
    pub name: String,
    /// Its wrist marker's id.
    pub marker_id: u32,
    /// Its tip load (kg).
    pub load_kg: f64,
    /// The registration the controller believes, `tc_T_ll`.
    pub tc_t_ll: [f64; 7],
    /// The marker-to-tip offset, `wm_T_tip`.
    pub wm_t_tip: [f64; 7],
    /// The constant-curvature model's lengths (m).
    pub geometry: GeometryAnswer,
    /// Lower and upper bound of each joint of `ψ = [φ, d, θ1, δ1, θ2, δ2]` (rad, m; `null`
    /// for an unbounded bending direction).
    pub joint_bounds: [[Option<f64>; 2]; 6],
    /// The controller's rate limit of each joint (rad/s, m/s).
    pub max_rate: [f64; 6],
    /// The path: `tc_T_tip` per frame (only when asked for).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub targets: Option<Vec<[f64; 7]>>,
}

/// The model's lengths (m).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GeometryAnswer {
    /// First bending segment.
    pub segment1_length: f64,
    /// The rigid link between the segments.
    pub rigid_link_length: f64,
    /// Second bending segment.
    pub segment2_length: f64,
    /// From the second segment's end ring to the tip.
    pub tip_offset: f64,
}

/// `[x, y, z, qx, qy, qz, qw]`.
fn pose7(p: &Pose) -> [f64; 7] {
    let t = p.translation;
    let [qx, qy, qz, qw] = p.quaternion_xyzw();
    [t.x, t.y, t.z, qx, qy, qz, qw]
}

impl ResetAnswer {
    /// The answer for `spec` as built, its controller's view `setups`, its first stamp.
    pub fn of(spec: &LoopSpec, setups: &[ArmSetup], stamp: Timestamp, with_targets: bool) -> Self {
        let arms = spec
            .arms
            .iter()
            .zip(setups)
            .map(|(a, s)| ArmAnswer {
                name: a.name.clone(),
                marker_id: a.marker_id,
                load_kg: a.load_kg,
                tc_t_ll: pose7(&s.tc_t_ll),
                wm_t_tip: pose7(&s.wm_t_tip),
                geometry: GeometryAnswer {
                    segment1_length: s.geometry.segment1_length,
                    rigid_link_length: s.geometry.rigid_link_length,
                    segment2_length: s.geometry.segment2_length,
                    tip_offset: s.geometry.tip_offset,
                },
                joint_bounds: s
                    .geometry
                    .limits
                    .bounds()
                    .map(|b| b.map(|v| v.is_finite().then_some(v))),
                max_rate: s.config.limits.max_rate,
                targets: with_targets.then(|| a.targets.iter().map(pose7).collect()),
            })
            .collect();
        Self {
            seed: spec.seed,
            stamp_ns: stamp.0,
            dt: spec.dt,
            frames: spec.arms.iter().map(|a| a.targets.len()).max().unwrap_or(0),
            arms,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_request_is_the_scenario_as_served() {
        assert_eq!(ResetRequest::parse("").unwrap(), ResetRequest::default());
        assert_eq!(ResetRequest::parse("{}").unwrap(), ResetRequest::default());
        let r =
            ResetRequest::parse(r#"{"seed": 7, "load_kg": 0.05, "with_targets": true}"#).unwrap();
        assert_eq!(r.seed, Some(7));
        assert_eq!(r.load_kg, Some(0.05));
        assert!(r.with_targets);
    }

    #[test]
    fn bad_requests_say_what_is_wrong() {
        let e = ResetRequest::parse(r#"{"sead": 7}"#).unwrap_err();
        assert!(e.contains("unknown field `sead`"), "{e}");
        let e = ResetRequest::parse(r#"{"load_kg": 3.0}"#).unwrap_err();
        assert!(e.contains("load_kg 3"), "{e}");
        let e = ResetRequest::parse(r#"{"seed": -1}"#).unwrap_err();
        assert!(e.contains("seed"), "{e}");
        assert!(ResetRequest::parse("not json").is_err());
    }
}
