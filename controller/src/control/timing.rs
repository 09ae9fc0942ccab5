//! The camera's timing as the loop sees it, and the gains that timing allows.
//!
//! A vision loop's feedback is old twice over: the frame arrives `latency` after its
//! mid-exposure stamp, and it then stands for a whole camera period until the next one (a
//! sample-and-hold). The command adds half a control period (its zero-order hold). Against an
//! integrating plant (a rate command moves the pose) with a proportional gain `K`, the loop
//! crosses over at `ω_c = K` with a phase of `−π/2 − K·τ`, `τ` the sum of those delays. The
//! gains are therefore bounded three ways:
//!
//! - **phase margin** `φ_m` (45°): `K ≤ (π/2 − φ_m) / τ`, with
//!   `τ = latency + jitter + T_cam/2 + T/2`;
//! - **Nyquist**: the crossover a fifth of the camera's Nyquist rate, `K ≤ π / (5·T_cam)`;
//! - **the control period**: `K·T ≤ 0.5`, so the discrete loop's pole `1 − K·T` stays well
//!   inside the unit circle and on the positive side (no overshoot every cycle).
//!
//! The delay is counted whole, as though the delay compensation of the cycle (the frame judged
//! against the joints at its stamp, its correction carried to now by the kinematics) removed
//! none of it: what the compensation cannot remove — a model error that changes with the
//! configuration — is exactly what vision corrects, and that correction is `τ` late.
//!
//! A camera whose frames are so late or so rare that the loop would run blind between them for
//! longer than its vision timeout, or whose frames are older than the joint history reaches,
//! cannot be held: [`TimingError`] says which number and which limit.

use serde::{Deserialize, Serialize};

/// The phase margin the derived gains keep (rad).
pub const PHASE_MARGIN: f64 = std::f64::consts::FRAC_PI_4;
/// The crossover's place below the camera's Nyquist rate: `ω_c ≤ ω_N / NYQUIST_FACTOR`.
pub const NYQUIST_FACTOR: f64 = 5.0;
/// The most `K·T` the control period allows.
pub const MAX_GAIN_PERIOD: f64 = 0.5;
/// How far back the cycle's joint history reaches (s): a frame older than this (or older
/// than the first joint state heard) cannot be judged and is dropped.
pub const HISTORY_S: f64 = 2.0;

/// The camera's timing (s): its frame period, the latency from mid-exposure to arrival, and
/// the spread of that latency. Zero latency and a period of the control period are a
/// lock-step camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraTiming {
    /// Time between frames (s).
    pub period: f64,
    /// From mid-exposure to arrival (s).
    pub latency: f64,
    /// The latency's spread (s): its largest excess over `latency`.
    pub jitter: f64,
}

impl CameraTiming {
    /// A camera that delivers each frame at once, once every `period`.
    pub fn lock_step(period: f64) -> Self {
        Self {
            period,
            latency: 0.0,
            jitter: 0.0,
        }
    }

    /// The rate (Hz).
    pub fn rate_hz(&self) -> f64 {
        1.0 / self.period
    }

    /// The vision feedback's effective delay `τ` in a loop of period `control_dt` (s).
    pub fn effective_delay(&self, control_dt: f64) -> f64 {
        self.latency + self.jitter + 0.5 * self.period + 0.5 * control_dt
    }

    /// The largest proportional gain (1/s) the loop holds at this timing, with the limit
    /// that sets it.
    pub fn max_gain(&self, control_dt: f64) -> (f64, GainLimit) {
        let bounds = [
            (
                (std::f64::consts::FRAC_PI_2 - PHASE_MARGIN) / self.effective_delay(control_dt),
                GainLimit::PhaseMargin,
            ),
            (
                std::f64::consts::PI / (NYQUIST_FACTOR * self.period),
                GainLimit::Nyquist,
            ),
            (MAX_GAIN_PERIOD / control_dt, GainLimit::ControlPeriod),
        ];
        bounds
            .into_iter()
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .expect("three bounds")
    }

    /// Whether a loop of period `control_dt` with a vision timeout of `vision_timeout` can
    /// hold this timing.
    pub fn check(&self, control_dt: f64, vision_timeout: f64) -> Result<(), TimingError> {
        let finite = [self.period, self.latency, self.jitter]
            .iter()
            .all(|v| v.is_finite());
        if !finite || self.period <= 0.0 || self.latency < 0.0 || self.jitter < 0.0 {
            return Err(TimingError::Invalid {
                period: self.period,
                latency: self.latency,
                jitter: self.jitter,
            });
        }
        let oldest = self.latency + self.jitter;
        if oldest >= HISTORY_S {
            return Err(TimingError::TooLate {
                rate_hz: self.rate_hz(),
                latency_ms: oldest * 1e3,
                limit_ms: HISTORY_S * 1e3,
            });
        }
        // Blind from one frame's exposure to the next one's arrival.
        let blind = self.period + oldest;
        if vision_timeout > 0.0 && blind > 0.5 * vision_timeout {
            return Err(TimingError::TooRare {
                rate_hz: self.rate_hz(),
                latency_ms: oldest * 1e3,
                blind_s: blind,
                timeout_s: vision_timeout,
            });
        }
        let _ = control_dt;
        Ok(())
    }
}

/// Which bound set a derived gain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GainLimit {
    /// The phase margin given the delay.
    PhaseMargin,
    /// The camera's Nyquist rate.
    Nyquist,
    /// The control period.
    ControlPeriod,
}

impl GainLimit {
    /// How summaries name it.
    pub fn name(&self) -> &'static str {
        match self {
            GainLimit::PhaseMargin => "phase margin",
            GainLimit::Nyquist => "camera Nyquist rate",
            GainLimit::ControlPeriod => "control period",
        }
    }
}

/// A camera timing the loop cannot hold.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TimingError {
    /// Not a timing at all.
    #[error(
        "camera timing: period {period} s, latency {latency} s, jitter {jitter} s: the period must be positive and the latency and jitter finite and non-negative"
    )]
    Invalid {
        /// Period (s).
        period: f64,
        /// Latency (s).
        latency: f64,
        /// Jitter (s).
        jitter: f64,
    },
    /// Frames older than the joint history reaches.
    #[error(
        "a camera at {rate_hz:.1} Hz with {latency_ms:.0} ms latency (with its jitter) cannot be held: its frames are older than the {limit_ms:.0} ms of joint history the cycle keeps to judge them"
    )]
    TooLate {
        /// Rate (Hz).
        rate_hz: f64,
        /// Latency with jitter (ms).
        latency_ms: f64,
        /// The limit (ms).
        limit_ms: f64,
    },
    /// The loop would run blind for more than half its vision timeout between frames.
    #[error(
        "a camera at {rate_hz:.1} Hz with {latency_ms:.0} ms latency cannot be held: the loop is blind for {blind_s:.2} s between frames, more than half its {timeout_s:.1} s vision timeout"
    )]
    TooRare {
        /// Rate (Hz).
        rate_hz: f64,
        /// Latency with jitter (ms).
        latency_ms: f64,
        /// Period plus latency (s).
        blind_s: f64,
        /// The vision timeout (s).
        timeout_s: f64,
    },
}

/// The timing the cycle measures from the frames' stamps and arrivals: a running estimate of
/// the period (the median of the last intervals) and of the latency (its median and its
/// spread to the largest), for the gains and for judging when a frame is overdue.
#[derive(Clone, Debug, Default)]
pub struct TimingMonitor {
    intervals: std::collections::VecDeque<f64>,
    ages: std::collections::VecDeque<f64>,
    last_stamp: Option<f64>,
    /// The estimate from the frames so far (recomputed once a frame).
    current: Option<CameraTiming>,
}

/// How many frames the running estimate spans.
const WINDOW: usize = 31;

impl TimingMonitor {
    /// A frame stamped `stamp` arrived `age` seconds after it (both s). Returns whether the
    /// estimate changed.
    pub fn frame(&mut self, stamp: f64, age: f64) -> bool {
        if let Some(last) = self.last_stamp
            && stamp > last
        {
            push(&mut self.intervals, stamp - last);
        }
        self.last_stamp = Some(stamp);
        push(&mut self.ages, age.max(0.0));
        let before = self.current;
        self.current = self.estimate();
        self.current != before
    }

    /// The measured timing, once two frames have come.
    pub fn timing(&self) -> Option<CameraTiming> {
        self.current
    }

    fn estimate(&self) -> Option<CameraTiming> {
        let period = median(&self.intervals)?;
        let latency = median(&self.ages)?;
        let worst = self.ages.iter().copied().fold(0.0, f64::max);
        Some(CameraTiming {
            period,
            latency,
            jitter: (worst - latency).max(0.0),
        })
    }
}

fn push(v: &mut std::collections::VecDeque<f64>, x: f64) {
    if v.len() == WINDOW {
        v.pop_front();
    }
    v.push_back(x);
}

fn median(v: &std::collections::VecDeque<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s: Vec<f64> = v.iter().copied().collect();
    s.sort_by(f64::total_cmp);
    Some(s[s.len() / 2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lock_step_camera_at_60_hz_allows_the_default_gains() {
        let (k, limit) = CameraTiming::lock_step(1.0 / 60.0).max_gain(1.0 / 60.0);
        // τ = 1/60 s: the phase bound is 47/s, Nyquist 37.7/s, the period 30/s.
        assert!((k - 30.0).abs() < 1e-9, "{k}");
        assert_eq!(limit, GainLimit::ControlPeriod);
        assert!(k > 12.0);
    }

    #[test]
    fn a_late_slow_camera_lowers_the_gain_by_its_delay() {
        // 10 Hz, 200 ms: τ = 0.2 + 0.05 + 1/120 = 0.2583 s, K = (π/4)/τ = 3.04/s.
        let t = CameraTiming {
            period: 0.1,
            latency: 0.2,
            jitter: 0.0,
        };
        let (k, limit) = t.max_gain(1.0 / 60.0);
        assert_eq!(limit, GainLimit::PhaseMargin);
        assert!((k - std::f64::consts::FRAC_PI_4 / (0.2 + 0.05 + 1.0 / 120.0)).abs() < 1e-12);
        // Its phase at crossover leaves 45°.
        let phase = -std::f64::consts::FRAC_PI_2 - k * t.effective_delay(1.0 / 60.0);
        assert!((phase + 3.0 * std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        t.check(1.0 / 60.0, 2.0).unwrap();
    }

    #[test]
    fn timings_the_loop_cannot_hold_name_their_numbers() {
        let late = CameraTiming {
            period: 0.1,
            latency: 2.5,
            jitter: 0.0,
        };
        let e = late.check(1.0 / 60.0, 2.0).unwrap_err().to_string();
        assert!(
            e.contains("10.0 Hz") && e.contains("2500 ms") && e.contains("2000 ms"),
            "{e}"
        );
        let rare = CameraTiming {
            period: 1.0,
            latency: 0.3,
            jitter: 0.0,
        };
        let e = rare.check(1.0 / 60.0, 2.0).unwrap_err().to_string();
        assert!(
            e.contains("1.0 Hz") && e.contains("1.30 s") && e.contains("2.0 s"),
            "{e}"
        );
        assert!(
            CameraTiming {
                period: 0.0,
                latency: 0.0,
                jitter: 0.0
            }
            .check(0.01, 2.0)
            .is_err()
        );
    }

    #[test]
    fn the_monitor_measures_period_latency_and_jitter() {
        let mut m = TimingMonitor::default();
        assert!(m.timing().is_none());
        for k in 0..40 {
            let jitter = if k % 4 == 0 { 0.02 } else { 0.0 };
            m.frame(k as f64 * 0.1, 0.15 + jitter);
        }
        let t = m.timing().unwrap();
        assert!((t.period - 0.1).abs() < 1e-9, "{t:?}");
        assert!((t.latency - 0.15).abs() < 1e-9, "{t:?}");
        assert!((t.jitter - 0.02).abs() < 1e-9, "{t:?}");
    }
}
