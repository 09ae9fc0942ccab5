//! The controller's settings: gains, dead-zones, switching thresholds and limits.

use super::timing::{CameraTiming, GainLimit};
use super::{ControlError, MotionLimits};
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
    /// The control law. Settings written before there was a choice read as the paper's.
    #[serde(default)]
    pub law: ControlLaw,
    /// The `tracking` law's own settings (unused by the paper's law).
    #[serde(default)]
    pub tracking: TrackingConfig,
    /// Judge each frame against the joints at its mid-exposure stamp and carry its correction
    /// to now through the kinematics (a Smith predictor), and keep the loop closed between a
    /// slow camera's frames while the last one is fresh. Off is the paper's law as published:
    /// the frame's pose taken as now's. Settings recorded before there was a choice read as
    /// off (how they ran).
    #[serde(default)]
    pub delay_compensation: bool,
    /// Whether the P gains are capped by what the camera's timing allows
    /// ([`crate::control::timing`]) or used as given. Settings recorded before read as given.
    #[serde(default)]
    pub gains: GainMode,
    /// The camera's timing as declared (a scenario's `[camera]` or a robot-connection file):
    /// the gains are derived from it until the cycle has measured its own. `None`: a
    /// lock-step camera at the control period.
    #[serde(default)]
    pub camera: Option<CameraTiming>,
    /// Motion limits (Cartesian speed, configuration rate and its change).
    pub limits: MotionLimits,
    /// Eq. (6) and the open-loop IK.
    pub ik: IkOptions,
}

impl ControllerConfig {
    /// Every setting within its range (a [`ControlError::Config`] naming the first that is
    /// not).
    pub fn validate(&self) -> Result<(), ControlError> {
        let check = |ok: bool, field: &'static str, message: &str| {
            if ok {
                Ok(())
            } else {
                Err(ControlError::Config {
                    field,
                    message: message.into(),
                })
            }
        };
        let c = self;
        check(
            c.dt > 0.0 && c.dt.is_finite(),
            "dt",
            "must be a positive time",
        )?;
        for (v, f) in [
            (c.p_v, "p_v"),
            (c.d_v, "d_v"),
            (c.p_w, "p_w"),
            (c.d_w, "d_w"),
        ] {
            check(
                v >= 0.0 && v.is_finite(),
                f,
                "gains must be finite and non-negative",
            )?;
        }
        for (v, f) in [
            (c.dead_zone_position, "dead_zone_position"),
            (c.dead_zone_angle, "dead_zone_angle"),
            (c.vision_timeout, "vision_timeout"),
            (c.max_vision_jump_position, "max_vision_jump_position"),
            (c.max_vision_jump_angle, "max_vision_jump_angle"),
            (c.min_vision_jump_position, "min_vision_jump_position"),
            (c.min_vision_jump_angle, "min_vision_jump_angle"),
            (c.vision_jump_growth[0], "vision_jump_growth"),
            (c.vision_jump_growth[1], "vision_jump_growth"),
        ] {
            check(
                v >= 0.0 && v.is_finite(),
                f,
                "must be finite and non-negative",
            )?;
        }
        check(
            c.min_vision_jump_position <= c.max_vision_jump_position
                && c.min_vision_jump_angle <= c.max_vision_jump_angle,
            "min_vision_jump_position",
            "the jump gates' minimum must not exceed their maximum",
        )?;
        check(
            (0.0..=1.0).contains(&c.feed_forward),
            "feed_forward",
            "must be between 0 and 1",
        )?;
        c.limits.validate()?;
        let t = &self.tracking;
        check(
            (0.0..=1.0).contains(&t.feed_forward),
            "tracking.feed_forward",
            "must be between 0 and 1",
        )?;
        check(
            t.p_v >= 0.0 && t.p_w >= 0.0 && t.p_v.is_finite() && t.p_w.is_finite(),
            "tracking.p_v",
            "gains must be finite and non-negative",
        )?;
        // Gains used as given must leave the discrete loop's pole inside the unit circle's
        // positive side; derived ones are capped at half that.
        if c.gains == GainMode::Fixed {
            for ([p_v, p_w], field) in [([c.p_v, c.p_w], "p_v"), ([t.p_v, t.p_w], "tracking.p_v")] {
                check(
                    p_v * c.dt < 1.0 && p_w * c.dt < 1.0,
                    field,
                    &format!(
                        "P {:.1}/s at a {:.1} Hz control rate: P·dt must stay below 1 or the loop overshoots every cycle (gains = \"derived\" caps P at what the timing allows)",
                        p_v.max(p_w),
                        1.0 / c.dt
                    ),
                )?;
            }
        }
        if let Some(camera) = &c.camera {
            camera.check(c.dt, c.vision_timeout)?;
        }
        for (v, f) in [
            (t.dead_zone_position, "tracking.dead_zone_position"),
            (t.dead_zone_angle, "tracking.dead_zone_angle"),
            (t.actuation_delay, "tracking.actuation_delay"),
        ] {
            check(
                v >= 0.0 && v.is_finite(),
                f,
                "must be finite and non-negative",
            )?;
        }
        for (v, f) in [
            (t.offset_walk[0], "tracking.offset_walk"),
            (t.offset_walk[1], "tracking.offset_walk"),
            (t.vision_std[0], "tracking.vision_std"),
            (t.vision_std[1], "tracking.vision_std"),
        ] {
            check(v > 0.0 && v.is_finite(), f, "must be finite and positive")?;
        }
        Ok(())
    }
}

/// The fixed position gate of settings written before the gates grew (m).
fn legacy_jump_position() -> f64 {
    5e-3
}

/// The fixed orientation gate of settings written before the gates grew (rad).
fn legacy_jump_angle() -> f64 {
    10f64.to_radians()
}

/// Whether the gains are derived from the timing or used as given.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GainMode {
    /// The configured P, capped at the largest the camera's timing allows (the default of new
    /// settings).
    Derived,
    /// The configured P as given, whatever the timing (a gain study; an unstable loop is
    /// then the user's, and the run reports it as not converged).
    #[default]
    Fixed,
}

impl GainMode {
    /// The name in scenario files and summaries.
    pub fn name(&self) -> &'static str {
        match self {
            GainMode::Derived => "derived",
            GainMode::Fixed => "fixed",
        }
    }
}

/// The P gains a controller runs with, and why.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EffectiveGains {
    /// P on position (1/s).
    pub p_v: f64,
    /// P on orientation (1/s).
    pub p_w: f64,
    /// The largest P the timing allows (1/s).
    pub max: f64,
    /// The bound that sets `max`.
    pub limit: GainLimit,
    /// The timing they were derived for.
    pub timing: CameraTiming,
}

impl ControllerConfig {
    /// The configured P of the law in force (position, orientation; 1/s).
    pub fn configured_p(&self) -> [f64; 2] {
        match self.law {
            ControlLaw::PaperPd => [self.p_v, self.p_w],
            ControlLaw::Tracking => [self.tracking.p_v, self.tracking.p_w],
        }
    }

    /// The configured P of the law in force, to set (position, orientation).
    pub fn configured_p_mut(&mut self) -> [&mut f64; 2] {
        match self.law {
            ControlLaw::PaperPd => [&mut self.p_v, &mut self.p_w],
            ControlLaw::Tracking => [&mut self.tracking.p_v, &mut self.tracking.p_w],
        }
    }

    /// The P gains at `timing` (the declared camera's when `None`, else a lock-step camera at
    /// the control period): capped at the timing's bound under [`GainMode::Derived`], as
    /// given under [`GainMode::Fixed`].
    pub fn effective_gains(&self, timing: Option<&CameraTiming>) -> EffectiveGains {
        let timing = timing
            .copied()
            .or(self.camera)
            .unwrap_or_else(|| CameraTiming::lock_step(self.dt));
        let (max, limit) = timing.max_gain(self.dt);
        let [p_v, p_w] = self.configured_p().map(|p| match self.gains {
            GainMode::Derived => p.min(max),
            GainMode::Fixed => p,
        });
        EffectiveGains {
            p_v,
            p_w,
            max,
            limit,
            timing,
        }
    }
}

impl Default for ControllerConfig {
    /// 60 Hz, P = 6/s on position and orientation (P·Δt = 0.1), D = 0.5, the paper's dead-zones, open loop
    /// after 2 s without vision, vision rejected beyond 1 mm or 2.5° from the prediction one
    /// cycle after the last accepted pose, the gates opening by 5 mm/s and 20°/s of blindness
    /// up to 5 mm and 10°; delay compensation on, the P gains derived from the camera's timing
    /// (a lock-step camera at the control period until one is declared or measured).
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
            law: ControlLaw::PaperPd,
            tracking: TrackingConfig::default(),
            max_vision_jump_position: 5e-3,
            max_vision_jump_angle: 10f64.to_radians(),
            min_vision_jump_position: 1e-3,
            min_vision_jump_angle: 2.5f64.to_radians(),
            vision_jump_growth: [5e-3, 20f64.to_radians()],
            delay_compensation: true,
            gains: GainMode::Derived,
            camera: None,
            limits: MotionLimits::default(),
            ik: IkOptions {
                restarts: 0,
                ..IkOptions::default()
            },
        }
    }
}

/// Which law turns the fed-back pose into a rate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlLaw {
    /// The paper's PD law of eq. (9) on the vision pose of the frame (with the optional
    /// `feed_forward`): Table I's law.
    #[default]
    PaperPd,
    /// ctwin's tracking law: the target's velocity as feed-forward, the pose fed back
    /// compensated for the frame-to-command latency, and an online estimate of the offset
    /// between vision and the nominal kinematics (a Kalman filter per axis in `{tc}`) that
    /// predicted frames and open loop inherit. The safety of the paper's law is kept whole:
    /// the same rate limits, rate-change bound, jump gate, switching and hold.
    Tracking,
}

impl ControlLaw {
    /// Every built-in law, as files name them.
    pub const ALL: [ControlLaw; 2] = [ControlLaw::PaperPd, ControlLaw::Tracking];

    /// The name in scenario files, summaries and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            ControlLaw::PaperPd => "paper_pd",
            ControlLaw::Tracking => "tracking",
        }
    }

    /// The law named `name`, if it is a built-in one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.name() == name)
    }
}

/// The `tracking` law's settings. Its gains and dead-zones are its own: with the target's
/// velocity fed forward and the offset filtered, the feedback only has to remove what the
/// offset filter has not yet learnt, and a dead-zone of the paper's size (0.35 mm) would
/// leave that much error standing.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrackingConfig {
    /// Fraction of the target's velocity fed forward, 0 to 1 (1).
    pub feed_forward: f64,
    /// P on position and orientation (1/s); D is the paper's law's `d_v`, `d_w`.
    pub p_v: f64,
    /// P on orientation (1/s).
    pub p_w: f64,
    /// Position dead-zone (m).
    pub dead_zone_position: f64,
    /// Orientation dead-zone (rad).
    pub dead_zone_angle: f64,
    /// How fast the vision–kinematics offset may wander, as the standard deviation of its
    /// random walk over one second: position (m/√s) and orientation (rad/√s).
    pub offset_walk: [f64; 2],
    /// The standard deviation of one vision pose when the tracker gives none (m, rad).
    pub vision_std: [f64; 2],
    /// A fixed actuation delay to compensate beside the stamps' latency (s): the time from a
    /// command to the device starting to follow it (0: the device acts at once).
    pub actuation_delay: f64,
}

impl Default for TrackingConfig {
    /// Full feed-forward; P 12/s (P·Δt = 0.2 at 60 Hz: the filtered feedback is quiet enough
    /// for twice the paper's law's gain); dead-zones 0.05 mm
    /// and 0.1°; the offset wandering by 2 mm and 1° a √s; vision σ 0.1 mm and 0.3°; no
    /// actuation delay.
    fn default() -> Self {
        Self {
            feed_forward: 1.0,
            p_v: 12.0,
            p_w: 12.0,
            dead_zone_position: 0.05e-3,
            dead_zone_angle: 0.1f64.to_radians(),
            offset_walk: [2e-3, 1f64.to_radians()],
            vision_std: [0.1e-3, 0.3f64.to_radians()],
            actuation_delay: 0.0,
        }
    }
}
