//! A scenario's `[faults]` table: what the twin's devices do wrong, seeded, so that a run
//! shows how the control cycle degrades and recovers.
//!
//! ```toml
//! [faults]
//! seed = 7                          # the faults' own random stream (the scenario's seed)
//! drop_probability = 0.05           # a frame does not come
//! late_probability = 0.1            # a frame comes late …
//! late_ms = [5.0, 40.0]             #   … by this much (uniform); later than the period, it
//!                                   #   misses its cycle and comes, stale, with the next
//! rows_lost_probability = 0.02      # a frame loses a band of rows (read as black) …
//! rows_lost = 60                    #   … this many rows high
//! flash_probability = 0.01          # a frame saturated white (a flash, a reflection)
//! encoder_noise_deg = 0.05          # measured_js: angles with N(0, σ) noise …
//! encoder_noise_mm = 0.02           #   … and the feed
//! encoder_offset_at_s = 6.0         # measured_js jumps by an offset from this time on …
//! encoder_offset_deg = 2.0          #   … on every angle …
//! encoder_offset_mm = 1.0           #   … and on the feed
//! servo_refused_probability = 0.02  # servo_jv refused (the device keeps its last rate)
//! measured_timeout_probability = 0.02  # measured_js times out
//! drift_mm_per_s = 0.05             # the endoscope creeps off its registration, along a
//! drift_deg_per_s = 0.02            #   seeded direction and axis
//! [[faults.frozen]]                 # any number: the camera repeats one frame (with new
//! start_s = 4.0                     #   stamps) from start_s to end_s
//! end_s = 5.0
//! ```

use super::tables::{FaultsTable, WindowSpec};
use crate::spec::Faults;
use ctwin_geometry::toml_location::{Fields, FileError};
use toml::Spanned;

/// Checks a `[start_s, end_s]` window of a field.
pub(super) type WindowCheck<'a> = dyn Fn(&WindowSpec, &str) -> Result<(f64, f64), FileError> + 'a;

/// Check and convert `[faults]` (`scenario_seed` seeds it unless it gives its own).
pub(super) fn faults(
    fields: &Fields<'_>,
    t: &FaultsTable,
    scenario_seed: u64,
    window: &WindowCheck<'_>,
) -> Result<Faults, FileError> {
    let p = |v: &Option<Spanned<f64>>, field: &str| -> Result<f64, FileError> {
        v.as_ref()
            .map_or(Ok(0.0), |v| fields.within(v, field, 0.0, 1.0, ""))
    };
    let w = |v: &Option<Spanned<f64>>, field: &str| -> Result<f64, FileError> {
        v.as_ref()
            .map_or(Ok(0.0), |v| fields.non_negative(v, field))
    };
    let late_s = match &t.late_ms {
        None => [0.0, 0.0],
        Some(v) => {
            let [lo, hi] =
                fields.finite_array(v, "faults.late_ms", "two finite numbers [low, high]")?;
            if lo < 0.0 || hi < lo {
                return Err(fields.error(
                    v.span(),
                    "faults.late_ms",
                    format!("expected [low, high] with 0 ≤ low ≤ high, got [{lo}, {hi}]"),
                ));
            }
            [lo * 1e-3, hi * 1e-3]
        }
    };
    let rows_lost = match &t.rows_lost {
        None => 40,
        Some(v) => u32::try_from(*v.get_ref())
            .ok()
            .filter(|n| *n >= 1)
            .ok_or_else(|| {
                fields.error(
                    v.span(),
                    "faults.rows_lost",
                    format!("expected a whole number ≥ 1, got {}", v.get_ref()),
                )
            })?,
    };
    let encoder_offset_at = t
        .encoder_offset_at_s
        .as_ref()
        .map(|v| fields.non_negative(v, "faults.encoder_offset_at_s"))
        .transpose()?;
    let finite = |v: &Option<Spanned<f64>>, field: &str| -> Result<f64, FileError> {
        v.as_ref().map_or(Ok(0.0), |v| fields.finite(v, field))
    };
    Ok(Faults {
        seed: t.seed.unwrap_or(scenario_seed),
        drop_probability: p(&t.drop_probability, "faults.drop_probability")?,
        late_probability: p(&t.late_probability, "faults.late_probability")?,
        late_s,
        frozen: t
            .frozen
            .iter()
            .map(|s| window(s, "faults.frozen.end_s"))
            .collect::<Result<_, _>>()?,
        rows_lost_probability: p(&t.rows_lost_probability, "faults.rows_lost_probability")?,
        rows_lost,
        flash_probability: p(&t.flash_probability, "faults.flash_probability")?,
        encoder_noise_rad: w(&t.encoder_noise_deg, "faults.encoder_noise_deg")?.to_radians(),
        encoder_noise_m: w(&t.encoder_noise_mm, "faults.encoder_noise_mm")? * 1e-3,
        encoder_offset_at,
        encoder_offset_rad: finite(&t.encoder_offset_deg, "faults.encoder_offset_deg")?
            .to_radians(),
        encoder_offset_m: finite(&t.encoder_offset_mm, "faults.encoder_offset_mm")? * 1e-3,
        servo_refused_probability: p(
            &t.servo_refused_probability,
            "faults.servo_refused_probability",
        )?,
        measured_timeout_probability: p(
            &t.measured_timeout_probability,
            "faults.measured_timeout_probability",
        )?,
        drift_m_per_s: w(&t.drift_mm_per_s, "faults.drift_mm_per_s")? * 1e-3,
        drift_rad_per_s: w(&t.drift_deg_per_s, "faults.drift_deg_per_s")?.to_radians(),
    })
}
