//! The controller's settings: gains, dead-zones, switching thresholds and limits.

use super::MotionLimits;
use crate::kinematics::IkOptions;
use serde::{Deserialize, Serialize};

/// Gains, dead-zones and switching thresholds. Defaults follow the paper where it gives them
/// (dead-zones 0.35 mm and 0.5°, γ and ξ of eq. 6), and are chosen for a 60 Hz loop otherwise.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerConfig {
    /// Control period Δt (s).
    pub dt: f64,
    /// P_v of eq. (9) (1/s).
    pub p_v: f64,
    /// D_v of eq. (9) (dimensionless: it multiplies the change of error per cycle, per cycle).
    pub d_v: f64,
    /// P_ω of eq. (9) (1/s).
    pub p_w: f64,
    /// D_ω of eq. (9).
    pub d_w: f64,
    /// Position dead-zone (m): errors below it are not corrected (paper: 0.35 mm).
    pub dead_zone_position: f64,
    /// Orientation dead-zone (rad): paper 0.5°.
    pub dead_zone_angle: f64,
    /// Time without vision after which the predicted mode gives way to open loop (s). The
    /// default, 2 s, rides out a hand or an instrument passing over the marker: the
    /// prediction (eq. 10) keeps the last measured correction and drifts only by the model's
    /// error on the motion since, while open loop drops the correction at once (centimetres
    /// under a heavy load).
    pub vision_timeout: f64,
    /// A vision pose farther than this from the prediction is rejected (m), however long
    /// vision was away.
    pub max_vision_jump_position: f64,
    /// … or turned more than this from it (rad).
    pub max_vision_jump_angle: f64,
    /// The position gate one cycle after the last accepted vision pose (m): a tip that moves
    /// at the limits' speed, predicted by eq. (10) from the last measurement, cannot be a
    /// millimetre off one frame later, so a vision pose that is is the tracker's outlier.
    /// Settings written before the gates grew (older recordings) read as the fixed 5 mm /
    /// 10° gate they ran with.
    #[serde(default = "legacy_jump_position")]
    pub min_vision_jump_position: f64,
    /// The orientation gate one cycle after the last accepted vision pose (rad).
    #[serde(default = "legacy_jump_angle")]
    pub min_vision_jump_angle: f64,
    /// How fast the gates open, from their minimum towards their maximum, with the time
    /// since the last accepted vision pose (the prediction drifts by the model's error on
    /// the motion since): position (m/s) and orientation (rad/s).
    #[serde(default)]
    pub vision_jump_growth: [f64; 2],
    /// Target-velocity feed-forward, 0 to 1: the fraction of the target's own twist (its
    /// change since the last cycle, per Δt) added to the PD twist. 0 is the paper's eq. (9),
    /// whose P term lags a moving target by v/P (7.5° behind a 45°/s turn at P = 6/s); 1
    /// removes that lag. Default 0.
    pub feed_forward: f64,
    /// Motion limits (Cartesian speed, configuration rate and its change).
    pub limits: MotionLimits,
    /// Eq. (6) and the open-loop IK.
    pub ik: IkOptions,
}

/// The fixed position gate of settings written before the gates grew (m).
fn legacy_jump_position() -> f64 {
    5e-3
}

/// The fixed orientation gate of settings written before the gates grew (rad).
fn legacy_jump_angle() -> f64 {
    10f64.to_radians()
}

impl Default for ControllerConfig {
    /// 60 Hz, P = 6/s on position and orientation (P·Δt = 0.1), D = 0.5, the paper's dead-zones, open loop
    /// after 2 s without vision, vision rejected beyond 1 mm or 2.5° from the prediction one
    /// cycle after the last accepted pose, the gates opening by 5 mm/s and 20°/s of blindness
    /// up to 5 mm and 10°.
    fn default() -> Self {
        Self {
            dt: 1.0 / 60.0,
            p_v: 6.0,
            d_v: 0.5,
            p_w: 6.0,
            d_w: 0.5,
            dead_zone_position: 0.35e-3,
            dead_zone_angle: 0.5f64.to_radians(),
            vision_timeout: 2.0,
            feed_forward: 0.0,
            max_vision_jump_position: 5e-3,
            max_vision_jump_angle: 10f64.to_radians(),
            min_vision_jump_position: 1e-3,
            min_vision_jump_angle: 2.5f64.to_radians(),
            vision_jump_growth: [5e-3, 20f64.to_radians()],
            limits: MotionLimits::default(),
            ik: IkOptions {
                restarts: 0,
                ..IkOptions::default()
            },
        }
    }
}
