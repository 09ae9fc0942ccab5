//! The part of a pose's uncertainty that many samples do not average down: where a lens
//! places the marker's features is off by a few hundredths of a pixel the same way over the
//! whole of a small marker (the sampling, the blur's asymmetry, the calibration's residual,
//! the crossing level of an edge). A fit over a thousand edges treats their errors as
//! independent and reports a deviation that shrinks as 1/√n; the shared part does not shrink,
//! and between the lenses it is a disparity bias, 1.7 mm of depth per pixel at 100 mm on the
//! default endoscope.
//!
//! The shared error is modelled as each lens's own smooth shift field over the marker's
//! image, to first order: a shift along x and y, and the same shifts growing linearly across
//! the marker (four gradients, reaching the shift's size one radius of the marker's image from
//! its centre), each independent with deviation [`IMAGE_BIAS_PX`]. Its effect on the pose is
//! the fit's response to each mode, `(JᵀWJ)⁻¹ JᵀW a` (the sandwich of a least-squares fit
//! under correlated errors), added to the independent noise's `σ² (JᵀWJ)⁻¹`.

use nalgebra::{Matrix6, SMatrix, Vector2, Vector6};

/// Deviation (px) of each mode of a lens's shared error field.
pub const IMAGE_BIAS_PX: f64 = 0.04;

/// Modes per lens: shift x, shift y, and each of them growing along x and along y.
const MODES: usize = 6;

/// The fit's scores `JᵀW a` under every mode of both lenses' shared error fields.
pub(crate) struct BiasScores {
    /// Per lens, the centre and radius (px, RMS) of the rows' image positions.
    centre: [Vector2<f64>; 2],
    radius: [f64; 2],
    scores: [[Vector6<f64>; MODES]; 2],
}

impl BiasScores {
    /// Scores over rows at image positions `pixels(l)` in lens `l`: the gradients reach
    /// [`IMAGE_BIAS_PX`] one RMS radius of them from their centre.
    pub(crate) fn new(pixels: [&[Vector2<f64>]; 2]) -> Self {
        let centre = pixels.map(|p| {
            if p.is_empty() {
                Vector2::zeros()
            } else {
                p.iter().sum::<Vector2<f64>>() / p.len() as f64
            }
        });
        let radius = std::array::from_fn(|l| {
            let p = pixels[l];
            let spread = p
                .iter()
                .map(|q| (q - centre[l]).norm_squared())
                .sum::<f64>();
            (spread / p.len().max(1) as f64).sqrt().max(1.0)
        });
        Self {
            centre,
            radius,
            scores: [[Vector6::zeros(); MODES]; 2],
        }
    }

    /// One residual row of lens `lens` at image position `q`, with weighted Jacobian row
    /// `w·j` (`∂r/∂δ`), whose residual moves by `response · s` under an image shift `s` (an
    /// edge's normal; a corner's x row `(1, 0)`).
    pub(crate) fn add(
        &mut self,
        lens: usize,
        q: Vector2<f64>,
        response: Vector2<f64>,
        weighted_row: &SMatrix<f64, 1, 6>,
    ) {
        let u = (q - self.centre[lens]) / self.radius[lens];
        let j = weighted_row.transpose();
        let s = &mut self.scores[lens];
        for axis in 0..2 {
            let along = response[axis];
            s[axis] += along * j;
            s[2 + 2 * axis] += along * u.x * j;
            s[3 + 2 * axis] += along * u.y * j;
        }
    }

    /// The pose covariance: the independent noise `sigma2 · inv` (`inv` = `(JᵀWJ)⁻¹`) and
    /// the shared error fields' modes.
    pub(crate) fn covariance(&self, inv: &Matrix6<f64>, sigma2: f64) -> Matrix6<f64> {
        let mut cov = inv * sigma2;
        for b in self.scores.iter().flatten() {
            let d = inv * b;
            cov += IMAGE_BIAS_PX * IMAGE_BIAS_PX * d * d.transpose();
        }
        cov
    }
}

/// Longest lag over which neighbouring rows' correlation is summed.
const MAX_LAG: usize = 8;

/// How much more variance than independent samples the mean of residual sequences has
/// (`1 + 2 Σ ρ_k`, the lags' correlations summed until the first that is not positive: the
/// initial positive sequence of a time series' effective sample size). The sequences are the
/// rows in the order the model lists them: one cell after another along each row of the
/// print, so that a lag of one is a neighbouring edge. A blurred pattern of 1–2 px cells pulls
/// each crossing by its neighbours the same way, and n such samples say less than n.
pub(crate) fn design_effect(sequences: &[&[f64]]) -> f64 {
    let centred: Vec<Vec<f64>> = sequences
        .iter()
        .map(|s| {
            let mean = s.iter().sum::<f64>() / s.len().max(1) as f64;
            s.iter().map(|v| v - mean).collect()
        })
        .collect();
    let variance: f64 = centred.iter().flatten().map(|v| v * v).sum();
    if variance <= 0.0 {
        return 1.0;
    }
    let mut effect = 1.0;
    for lag in 1..=MAX_LAG {
        let covariance: f64 = centred
            .iter()
            .map(|s| {
                s.iter()
                    .zip(s.iter().skip(lag))
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
            })
            .sum();
        let rho = covariance / variance;
        if rho <= 0.0 {
            break;
        }
        effect += 2.0 * rho;
    }
    effect
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shared_shift_does_not_average_down_where_noise_does() {
        // n rows that each measure the same scalar parameter (the pose's first coordinate)
        // along x, in one lens: the noise's variance falls as 1/n, a shared shift's not.
        let cov_of = |n: usize| {
            let pixels: Vec<Vector2<f64>> = (0..n).map(|i| Vector2::new(i as f64, 0.0)).collect();
            let mut scores = BiasScores::new([&pixels, &[]]);
            let row = SMatrix::<f64, 1, 6>::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            let mut jtj = Matrix6::identity();
            jtj[(0, 0)] = n as f64;
            for q in &pixels {
                scores.add(0, *q, Vector2::new(1.0, 0.0), &row);
            }
            scores.covariance(&jtj.try_inverse().unwrap(), 0.01)[(0, 0)]
        };
        let (few, many) = (cov_of(10), cov_of(1000));
        let floor = IMAGE_BIAS_PX * IMAGE_BIAS_PX;
        assert!((few - (0.01 / 10.0 + floor)).abs() < 1e-12, "{few}");
        assert!((many - (0.01 / 1000.0 + floor)).abs() < 1e-12, "{many}");
    }

    #[test]
    fn correlated_neighbours_count_for_less_than_independent_ones() {
        // Alternating signs: no positive correlation. A sequence of runs of four equal values
        // (each error shared by four neighbours): lags 1–3 correlate 3/4, 1/2, 1/4, so the
        // effect is 1 + 2 (3/4 + 1/2 + 1/4) = 4, the run's length, up to the end effects.
        let alternating: Vec<f64> = (0..400)
            .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        assert_eq!(design_effect(&[&alternating]), 1.0);
        let mut state = 12345u64;
        let runs: Vec<f64> = (0..4000)
            .map(|i| {
                if i % 4 == 0 {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                }
                ((state >> 33) as f64 / (1u64 << 31) as f64) - 0.5
            })
            .collect();
        let effect = design_effect(&[&runs]);
        assert!((effect - 4.0).abs() < 0.5, "{effect}");
    }
}
