//! The faults a run injects into the twin's devices (`[faults]`, `faults_file.rs`).

use serde::Serialize;

/// The faults of a run (SI; all off by default).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Faults {
    /// Seed of the faults' random stream.
    pub seed: u64,
    /// Probability a frame does not come.
    pub drop_probability: f64,
    /// Probability a frame is late.
    pub late_probability: f64,
    /// Its delay range (s).
    pub late_s: [f64; 2],
    /// Windows (s) of a frozen camera.
    pub frozen: Vec<(f64, f64)>,
    /// Probability a frame loses a band of rows.
    pub rows_lost_probability: f64,
    /// The band's height (px).
    pub rows_lost: u32,
    /// Probability of a saturated frame.
    pub flash_probability: f64,
    /// Encoder noise σ of the angles (rad).
    pub encoder_noise_rad: f64,
    /// Encoder noise σ of the feed (m).
    pub encoder_noise_m: f64,
    /// When the encoder offset starts (s), if ever.
    pub encoder_offset_at: Option<f64>,
    /// The offset on every angle (rad).
    pub encoder_offset_rad: f64,
    /// The offset on the feed (m).
    pub encoder_offset_m: f64,
    /// Probability `servo_jv` is refused.
    pub servo_refused_probability: f64,
    /// Probability `measured_js` times out.
    pub measured_timeout_probability: f64,
    /// Registration drift speed (m/s).
    pub drift_m_per_s: f64,
    /// Registration drift angular speed (rad/s).
    pub drift_rad_per_s: f64,
}

impl Faults {
    /// Whether any fault is on.
    pub fn any(&self) -> bool {
        *self
            != Self {
                seed: self.seed,
                ..Self::default()
            }
    }
}
