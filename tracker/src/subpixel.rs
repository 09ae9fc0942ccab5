//! Sub-pixel corner refinement. The paper refines as Geiger et al. (ICRA 2012) do — the point
//! every edge gradient nearby is orthogonal to, `argmin Σ (gᵀ(p − c))²` — but on these markers
//! that estimator is pulled 0.2–0.5 px by the cell edges that run parallel to the corner's own
//! edges one cell (2.5–10 px) away (measured on exact ray-cast images). ctwin refines to the
//! saddle point of the smoothed image instead: an X-corner is point-symmetric within its four
//! cells, so the smoothed gradient vanishes exactly at its centre.

use super::corner_likelihood::CornerMaps;
use ctwin_geometry::grey::GreyImage;
use nalgebra::{Matrix2, Vector2};

/// Bilinear interpolation of a map at sub-pixel (`x`, `y`).
fn interpolate(maps: &CornerMaps, map: &[f32], x: f64, y: f64) -> Option<f64> {
    let (xf, yf) = (x.floor(), y.floor());
    let (xi, yi) = (xf as i32, yf as i32);
    let k00 = maps.index(xi, yi)?;
    maps.index(xi + 1, yi + 1)?;
    let w = maps.rect.width();
    let (fx, fy) = (x - xf, y - yf);
    let v = |k: usize| map[k] as f64;
    let top = v(k00) + fx * (v(k00 + 1) - v(k00));
    let bottom = v(k00 + w) + fx * (v(k00 + w + 1) - v(k00 + w));
    Some(top + fy * (bottom - top))
}

/// The saddle point of the smoothed image near `start`: Newton's method on its gradient
/// (interpolated from the maps), the Hessian by central differences of that gradient. An
/// X-corner is point-symmetric within its four cells, so the smoothed gradient vanishes exactly
/// at its centre whatever lies beyond them. `None` when the point is no saddle, the iteration
/// does not settle, or it walks more than `radius` px.
pub fn refine_saddle(maps: &CornerMaps, start: Vector2<f64>, radius: f64) -> Option<Vector2<f64>> {
    let grad = |p: &Vector2<f64>| -> Option<Vector2<f64>> {
        Some(Vector2::new(
            interpolate(maps, &maps.ix, p.x, p.y)?,
            interpolate(maps, &maps.iy, p.x, p.y)?,
        ))
    };
    newton_to_saddle(start, radius, 12, 1e-3, |c| {
        let h = 0.5;
        let gx =
            (grad(&(c + Vector2::new(h, 0.0)))? - grad(&(c - Vector2::new(h, 0.0)))?) / (2.0 * h);
        let gy =
            (grad(&(c + Vector2::new(0.0, h)))? - grad(&(c - Vector2::new(0.0, h)))?) / (2.0 * h);
        let hxy = 0.5 * (gx.y + gy.x);
        Some((grad(&c)?, Matrix2::new(gx.x, hxy, hxy, gy.y)))
    })
}

/// Newton's method towards the zero of a gradient whose Hessian is a saddle's (negative
/// determinant), steps of at most half a pixel; `None` when the Hessian stops being a
/// saddle's, a step is not finite, the estimate walks farther than `radius` from `start`, or
/// it has not settled (steps below `tolerance` px) within `iterations`.
fn newton_to_saddle(
    start: Vector2<f64>,
    radius: f64,
    iterations: usize,
    tolerance: f64,
    mut derivatives: impl FnMut(Vector2<f64>) -> Option<(Vector2<f64>, Matrix2<f64>)>,
) -> Option<Vector2<f64>> {
    let mut c = start;
    for _ in 0..iterations {
        let (g, hess) = derivatives(c)?;
        if hess.determinant() >= 0.0 {
            return None;
        }
        let mut step = -(hess.try_inverse()? * g);
        let n = step.norm();
        if !n.is_finite() {
            return None;
        }
        if n > 0.5 {
            step *= 0.5 / n;
        }
        c += step;
        if (c - start).norm() > radius {
            return None;
        }
        if n < tolerance {
            return Some(c);
        }
    }
    None
}

/// The saddle point of the image smoothed by a Gaussian of `sigma` px, near `start`: Newton's
/// method with the gradient and Hessian evaluated exactly at the sub-pixel estimate by
/// convolving the samples with shifted derivative-of-Gaussian kernels (interpolating maps
/// computed on the pixel grid pulls the estimate towards pixel centres by up to 0.15 px).
/// An X-corner is point-symmetric within its four cells, so the smoothed gradient vanishes at
/// its centre. `None` when the point is no saddle, the iteration does not settle, or it walks
/// more than `radius` px.
pub fn refine_saddle_exact(
    image: &GreyImage,
    start: Vector2<f64>,
    sigma: f64,
    radius: f64,
) -> Option<Vector2<f64>> {
    let reach = (3.0 * sigma).ceil() as i32 + 1;
    let s2 = sigma * sigma;
    newton_to_saddle(start, radius, 15, 1e-4, |c| {
        let (cx, cy) = (c.x.round() as i32, c.y.round() as i32);
        let (mut gx, mut gy, mut hxx, mut hyy, mut hxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for y in cy - reach..=cy + reach {
            for x in cx - reach..=cx + reach {
                let v = image.get(x, y)? as f64;
                let (dx, dy) = (x as f64 - c.x, y as f64 - c.y);
                let g = (-(dx * dx + dy * dy) / (2.0 * s2)).exp();
                // ∂/∂c of G(p − c) = G · (p − c)/σ², and so on.
                gx += v * g * dx / s2;
                gy += v * g * dy / s2;
                hxx += v * g * (dx * dx / s2 - 1.0) / s2;
                hyy += v * g * (dy * dy / s2 - 1.0) / s2;
                hxy += v * g * dx * dy / (s2 * s2);
            }
        }
        Some((Vector2::new(gx, gy), Matrix2::new(hxx, hxy, hxy, hyy)))
    })
}

/// Sub-pixel refinement of a corner whose unit frame is (`right`, `up`): the exact saddle of
/// the image smoothed at a fifth of a cell (0.8–1.6 px), within a third of a cell.
pub fn refine_corner(
    image: &GreyImage,
    start: Vector2<f64>,
    right: &Vector2<f64>,
    up: &Vector2<f64>,
) -> Option<Vector2<f64>> {
    let cell = 0.25 * right.norm().min(up.norm());
    refine_saddle_exact(
        image,
        start,
        (0.22 * cell).clamp(0.8, 1.6),
        (0.35 * cell).max(1.0),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::corner_likelihood::tests::x_corner;

    #[test]
    fn refines_an_x_corner_to_a_few_hundredths_of_a_pixel() {
        // Both saddle estimators on ideal corners: a few hundredths of a pixel (the image is
        // sampled, not continuous); the pose needs a tenth.
        for (cx, cy, angle) in [
            (31.3f64, 30.6f64, 0.2),
            (30.8, 31.45, 0.9),
            (31.0, 31.0, 0.0),
        ] {
            let img = x_corner(cx, cy, angle);
            let maps = CornerMaps::compute(&img, img.rect()).unwrap();
            let start = Vector2::new(cx.round(), cy.round());
            let truth = Vector2::new(cx, cy);
            let c = refine_saddle(&maps, start, 2.0).unwrap();
            assert!((c - truth).norm() < 0.05, "saddle {c:?} vs {cx} {cy}");
            let c = refine_saddle_exact(&img, start, 1.2, 2.0).unwrap();
            assert!((c - truth).norm() < 0.05, "exact saddle {c:?} vs {cx} {cy}");
        }
        // A straight edge has no saddle.
        let img = x_corner(31.0, 31.0, 0.0)
            .edited(|data| {
                for (k, v) in data.iter_mut().enumerate() {
                    *v = if k % 64 < 31 { 0.1 } else { 0.9 };
                }
            })
            .unwrap();
        assert!(refine_saddle_exact(&img, Vector2::new(31.0, 31.0), 1.2, 2.0).is_none());
    }
}
