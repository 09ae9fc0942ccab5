//! The tracker's settings.

use serde::{Deserialize, Serialize};

/// Tunable behaviour; the defaults follow the paper where it gives a number.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackerConfig {
    /// ROI side in mean corner spacings (paper: 10).
    pub roi_spacings: f64,
    /// ROI growth per missed frame (paper: 1.05).
    pub roi_growth: f64,
    /// Consecutive misses after which a marker is searched in the whole image.
    pub misses_before_full_search: u32,
    /// While at least one marker is tracked, search the whole images for lost markers only
    /// every this many frames (1: every frame).
    pub full_search_interval: u32,
    /// Fewest points per lens of a pose reported as tracked (the judge asks twice this of a
    /// searched reading).
    pub min_corners: usize,
    /// Fewest corners of a ray-searched row in one lens to read it (IPPE needs four). Four,
    /// not five: a shallow or far view often shows a row of four, and the identity rule
    /// (the distinctive units, the margin over every other deployed marker) and the judge's
    /// point counts still stand over it — in 600 sweep frames of `ctwin eval identity` it
    /// read 22 more markers (429 → 451), none wrongly, the errors unchanged. Recordings made
    /// before it existed read as five.
    #[serde(default = "five_corner_rows")]
    pub min_row_corners: usize,
    /// Largest RMS reprojection error (px, per lens) of a pose reported as tracked. A lens with
    /// three points or more is judged on its RMS about its residuals' mean, that mean being
    /// bounded by `max_lens_shift_px` instead.
    pub max_rms_px: f64,
    /// Largest shift common to a lens's residuals (px) of a pose reported as tracked: a stereo
    /// calibration whose lenses' rows disagree by `d` px leaves each lens about `d / 2` that
    /// no pose explains, on every reading; the corners still scatter tightly about it. A
    /// misreading scatters. 0 judges the plain RMS (recordings made before it existed).
    #[serde(default)]
    pub max_lens_shift_px: f64,
    /// Largest standard deviation of the fitted position (m) for a pose to be reported: the
    /// points must pin the pose down, not merely fit it.
    pub max_position_std: f64,
    /// Largest standard deviation of the fitted orientation (rad).
    pub max_orientation_std: f64,
    /// Residual (px) beyond which an observation is dropped and the pose refitted.
    pub outlier_px: f64,
    /// How many corner candidates a search tries as first corners, at most.
    pub max_first_candidates: usize,
    /// How many rows one lens's search reads on the cycled band's edges, at most: rows too
    /// short for IPPE, and rows whose own span left the identity open (`band_reading`). With
    /// the whole catalog deployed a search never runs out of wanted markers, so every false
    /// row of a cluttered frame would be polished; the first few, in candidate order, are the
    /// marker's. Recordings made before it existed read as 0 (none).
    #[serde(default)]
    pub max_band_readings: usize,
    /// Points whose surface normal makes a cosine below this with the line of sight are not
    /// used in the pose fit (0.35: beyond ~70°; corners further round are foreshortened
    /// enough that their saddles lean towards the silhouette).
    pub min_facing_cosine: f64,
    /// Follow markers reported a moment ago from their predicted poses ([`follow`](mod@super::follow))
    /// before searching for them; off, every frame is read as the paper does (§III.A–C).
    /// Recordings made before it existed read as on.
    #[serde(default = "follow_by_default")]
    pub follow: bool,
    /// Polish each reported pose on the marker's cell edges ([`edge_align`](mod@super::edge_align))
    /// when its corners leave the orientation loose; off, the corner fit of eq. (3) is
    /// reported as it is. Recordings made before it existed read as on.
    #[serde(default = "follow_by_default")]
    pub polish: bool,
}

fn follow_by_default() -> bool {
    true
}

/// [`TrackerConfig::max_band_readings`] by default.
pub const BAND_READINGS: usize = 8;

fn five_corner_rows() -> usize {
    5
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            roi_spacings: 10.0,
            roi_growth: 1.05,
            misses_before_full_search: 10,
            full_search_interval: 10,
            min_corners: 5,
            min_row_corners: 4,
            max_rms_px: 0.6,
            max_lens_shift_px: 2.0,
            max_position_std: 0.25e-3,
            max_orientation_std: 1.5f64.to_radians(),
            outlier_px: 2.5,
            max_first_candidates: 600,
            max_band_readings: BAND_READINGS,
            min_facing_cosine: 0.35,
            follow: true,
            polish: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_made_before_four_corner_rows_reads_its_rows_of_five() {
        let mut old = toml::Table::try_from(TrackerConfig::default()).unwrap();
        assert!(old.remove("min_row_corners").is_some());
        let read: TrackerConfig = old.try_into().unwrap();
        assert_eq!(read.min_row_corners, 5);
        assert_eq!(TrackerConfig::default().min_row_corners, 4);
    }

    #[test]
    fn a_recording_made_before_band_readings_reads_none() {
        let mut old = toml::Table::try_from(TrackerConfig::default()).unwrap();
        assert!(old.remove("max_band_readings").is_some());
        let read: TrackerConfig = old.try_into().unwrap();
        assert_eq!(read.max_band_readings, 0);
        assert_eq!(TrackerConfig::default().max_band_readings, BAND_READINGS);
    }
}
