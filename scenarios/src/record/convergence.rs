//! Whether a closed loop converged, or only said it did: a loop that oscillates against its
//! own delayed vision rejects frame after frame (the tip is never where the prediction puts
//! it) and switches between closed and predicted over and over, while its vision-based error
//! may look small. Such a run must not end as a success.

use super::ArmRecord;
use ctwin_controller::control::{Mode, ModeCause};
use serde::{Deserialize, Serialize};

/// More than this fraction of the frames that showed the marker rejected is not converged.
pub const MAX_REJECTED_FRACTION: f64 = 0.1;
/// Fewer rejections than this are never called oscillation (a tracker's odd outlier).
pub const MIN_REJECTED: usize = 5;
/// More closed ↔ predicted switches than this per second of run is not converged…
pub const MAX_SWITCHES_PER_S: f64 = 0.5;
/// …once there are at least this many (an occlusion or two switch a few times).
pub const MIN_SWITCHES: usize = 10;

/// One arm's convergence figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Convergence {
    /// Neither rule below fired.
    pub converged: bool,
    /// Cycles whose frame showed the arm's marker.
    pub frames_with_marker: usize,
    /// Of those, rejected by the controller's jump gate.
    pub rejected: usize,
    /// `rejected / frames_with_marker`.
    #[serde(deserialize_with = "crate::summary::figure")]
    pub rejected_fraction: f64,
    /// Switches between closed loop and predicted (either way).
    pub switches: usize,
    /// Switches per second of run.
    #[serde(deserialize_with = "crate::summary::figure")]
    pub switches_per_s: f64,
    /// What fired, in words (empty when converged).
    pub reasons: Vec<String>,
}

/// The convergence of `arm`'s record (a closed-loop arm; an open-loop one always converges).
pub fn convergence(arm: &ArmRecord, closed_loop: bool) -> Convergence {
    let frames_with_marker = arm.samples.iter().filter(|s| s.vision.is_some()).count();
    let rejected = arm
        .events
        .iter()
        .filter(|e| e.cause == ModeCause::VisionRejected)
        .count();
    let loop_modes = |m: Mode| matches!(m, Mode::ClosedLoop | Mode::Predicted);
    let switches = arm
        .events
        .iter()
        .filter(|e| e.from != e.to && loop_modes(e.from) && loop_modes(e.to))
        .count();
    let span = match (arm.samples.first(), arm.samples.last()) {
        (Some(a), Some(b)) => (b.time - a.time).max(1e-9),
        _ => 1e-9,
    };
    let rejected_fraction = rejected as f64 / frames_with_marker.max(1) as f64;
    let switches_per_s = switches as f64 / span;
    let mut reasons = Vec::new();
    if arm.samples.is_empty() {
        reasons.push("no frame was run: the loop never started".to_string());
    } else if closed_loop && frames_with_marker == 0 {
        reasons.push(format!(
            "the marker was seen in none of the {} frames: the loop never closed",
            arm.samples.len()
        ));
    }
    if closed_loop && rejected >= MIN_REJECTED && rejected_fraction > MAX_REJECTED_FRACTION {
        reasons.push(format!(
            "vision rejected in {rejected} of {frames_with_marker} frames ({:.0} %, more than {:.0} %)",
            rejected_fraction * 100.0,
            MAX_REJECTED_FRACTION * 100.0
        ));
    }
    if closed_loop && switches >= MIN_SWITCHES && switches_per_s > MAX_SWITCHES_PER_S {
        reasons.push(format!(
            "{switches} switches between closed loop and predicted ({switches_per_s:.2} a second, more than {MAX_SWITCHES_PER_S})"
        ));
    }
    Convergence {
        converged: reasons.is_empty(),
        frames_with_marker,
        rejected,
        rejected_fraction,
        switches,
        switches_per_s,
        reasons,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_without_frames_or_without_the_marker_has_not_converged() {
        let empty = ArmRecord {
            name: "arm".into(),
            samples: Vec::new(),
            events: Vec::new(),
        };
        let c = convergence(&empty, true);
        assert!(!c.converged);
        assert!(c.reasons[0].contains("never started"), "{:?}", c.reasons);
        // Open loop too: nothing ran, nothing converged.
        assert!(!convergence(&empty, false).converged);
    }
}
