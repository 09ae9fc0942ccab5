//! What a run's injected faults did, and what the limit checks found.

use serde::{Deserialize, Serialize};

/// How two runs' (or arms') values of one count combine: counts add, extremes (the
/// `f64`s: final drift, longest recovery) keep the larger.
trait Combine {
    fn combine(self, other: Self) -> Self;
}

impl Combine for u64 {
    fn combine(self, other: Self) -> Self {
        self + other
    }
}

impl Combine for f64 {
    fn combine(self, other: Self) -> Self {
        self.max(other)
    }
}

/// Declares [`FaultCounts`] and its `plus` from one field list, so a new counter cannot be
/// left out of the sum.
macro_rules! fault_counts {
    ($($(#[doc = $doc:literal])* $field:ident: $ty:ty,)*) => {
        /// What a run's faults did, and what the limit checks found (summed over arms).
        #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
        pub struct FaultCounts {
            $($(#[doc = $doc])* pub $field: $ty,)*
        }

        impl FaultCounts {
            /// Counts added, extremes kept.
            pub fn plus(&self, o: &Self) -> Self {
                Self { $($field: Combine::combine(self.$field, o.$field),)* }
            }
        }
    };
}

fault_counts! {
/// Frames the camera dropped.
frames_dropped: u64,
/// Frames that came late.
frames_late: u64,
/// Of those, frames that missed their cycle.
frames_late_missed_cycle: u64,
/// Frames replaced by a frozen one.
frames_frozen: u64,
/// Frames with a band of rows lost.
frames_rows_lost: u64,
/// Saturated frames.
frames_flashed: u64,
/// Cycles the cycle ran without a frame.
cycles_without_frame: u64,
/// Frames the cycle dropped as stale.
stale_frames: u64,
/// Frames the cycle recognised as frozen.
frozen_frames_detected: u64,
/// `measured_js` reads with the encoder offset on.
offset_reads: u64,
/// `servo_jv` commands refused.
servo_refused: u64,
/// `measured_js` timeouts.
measured_timeouts: u64,
/// The endoscope's drift from its registration at the end (mm, °).
drift_final_mm: f64,
/// See `drift_final_mm`.
drift_final_deg: f64,
/// Commands checked.
commands_checked: u64,
/// Commands with a rate beyond its limit.
rate_violations: u64,
/// Commands whose change from the last accepted one exceeds the rate-change limit.
acceleration_violations: u64,
/// Reads with a joint beyond its limit.
joint_limit_violations: u64,
/// Non-finite commands.
non_finite_commands: u64,
/// Stretches out of closed loop that ended in closed loop again.
recoveries: u64,
/// The longest of them (s).
worst_recovery_s: f64,
/// Stretches out of closed loop still open at the end.
unrecovered: u64,}

impl FaultCounts {
    /// Limit violations of every kind.
    pub fn violations(&self) -> u64 {
        self.rate_violations
            + self.acceleration_violations
            + self.joint_limit_violations
            + self.non_finite_commands
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plus_adds_counts_and_keeps_the_larger_extreme() {
        let a = FaultCounts {
            frames_dropped: 3,
            unrecovered: 1,
            worst_recovery_s: 0.5,
            drift_final_mm: 1.0,
            ..Default::default()
        };
        let b = FaultCounts {
            frames_dropped: 4,
            servo_refused: 2,
            worst_recovery_s: 0.25,
            drift_final_mm: 2.0,
            ..Default::default()
        };
        let c = a.plus(&b);
        assert_eq!(
            (c.frames_dropped, c.servo_refused, c.unrecovered),
            (7, 2, 1)
        );
        assert_eq!((c.worst_recovery_s, c.drift_final_mm), (0.5, 2.0));
        assert_eq!(c, b.plus(&a));
    }
}
