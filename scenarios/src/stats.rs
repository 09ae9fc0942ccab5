//! The statistics of a run: pose gaps, following and vision errors (mean and standard
//! deviation), as the paper's Table I and §V.B report them.

use crate::record::Sample;

pub use ctwin_geometry::pose::pose_gap;

/// Mean and standard deviation of the position (m) and orientation (rad) errors between the
/// target and the true tip over `samples`.
pub fn following_error(samples: &[Sample]) -> ([f64; 2], [f64; 2]) {
    let (p, r): (Vec<f64>, Vec<f64>) = samples.iter().map(Sample::following_gap).unzip();
    (mean_std(&p), mean_std(&r))
}

/// Mean and standard deviation of the vision errors (position m, orientation rad) between the
/// tracker's tip pose and the truth, over the frames with vision.
pub fn vision_error(samples: &[Sample]) -> ([f64; 2], [f64; 2]) {
    let (p, r): (Vec<f64>, Vec<f64>) = samples.iter().filter_map(Sample::vision_gap).unzip();
    (mean_std(&p), mean_std(&r))
}

/// The largest following errors (position m, orientation rad) over `samples`, each on its own
/// (0 for none: a worst error, not a statistic).
pub fn following_error_max(samples: &[Sample]) -> [f64; 2] {
    samples
        .iter()
        .map(Sample::following_gap)
        .fold([0.0; 2], |m, (p, r)| [m[0].max(p), m[1].max(r)])
}

/// The `q`-quantile (0 to 1, nearest rank) of the following errors (position m, orientation
/// rad) over `samples`, each on its own (NaN for none).
pub fn following_error_quantile(samples: &[Sample], q: f64) -> [f64; 2] {
    let (p, r): (Vec<f64>, Vec<f64>) = samples.iter().map(Sample::following_gap).unzip();
    [quantile(p, q), quantile(r, q)]
}

/// The `q`-quantile of `v` by nearest rank (NaN for none).
pub fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let rank = (q.clamp(0.0, 1.0) * v.len() as f64).ceil() as usize;
    v[rank.clamp(1, v.len()) - 1]
}

/// The largest vision errors (position m, orientation rad) over the frames with vision, each
/// on its own (NaN for none).
pub fn vision_error_max(samples: &[Sample]) -> [f64; 2] {
    samples
        .iter()
        .filter_map(Sample::vision_gap)
        .fold([f64::NAN; 2], |m, (p, r)| [m[0].max(p), m[1].max(r)])
}

/// Mean and (population) standard deviation; NaN for no values.
pub fn mean_std(v: &[f64]) -> [f64; 2] {
    if v.is_empty() {
        return [f64::NAN; 2];
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    [
        m,
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt(),
    ]
}

#[cfg(test)]
mod tests {
    use super::quantile;

    #[test]
    fn quantiles_are_by_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(v.clone(), 0.99), 99.0);
        assert_eq!(quantile(v.clone(), 1.0), 100.0);
        assert_eq!(quantile(v.clone(), 0.5), 50.0);
        assert_eq!(quantile(v, 0.0), 1.0);
        assert!(quantile(Vec::new(), 0.5).is_nan());
    }
}
