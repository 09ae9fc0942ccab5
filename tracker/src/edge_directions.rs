//! Edge directions at a corner candidate (eq. 2): gradient angles weighted by their magnitude
//! in a 9×9 neighbourhood, folded to [0, π), and the two modes found by mean shift.

use super::corner_likelihood::CornerMaps;
use nalgebra::Vector2;

/// Half side of the neighbourhood (paper: 9×9).
pub const HALF: i32 = 4;
const BINS: usize = 32;

/// The two edge lines through a corner, as unit direction vectors (each known up to sign),
/// and the share of the gradient weight near each mode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgePair {
    /// First edge direction.
    pub first: Vector2<f64>,
    /// Second edge direction.
    pub second: Vector2<f64>,
}

/// Edge directions at (`x`, `y`), or `None` when the neighbourhood lacks two distinct modes.
pub fn edge_directions(maps: &CornerMaps, x: f64, y: f64) -> Option<EdgePair> {
    edge_directions_within(maps, x, y, HALF)
}

/// As [`edge_directions`] with a neighbourhood of half side `half`.
pub fn edge_directions_within(maps: &CornerMaps, x: f64, y: f64, half: i32) -> Option<EdgePair> {
    let mut hist = [0.0f64; BINS];
    let (cx, cy) = (x.round() as i32, y.round() as i32);
    for yy in cy - half..=cy + half {
        for xx in cx - half..=cx + half {
            let Some(k) = maps.index(xx, yy) else {
                continue;
            };
            let (gx, gy) = (maps.ix[k] as f64, maps.iy[k] as f64);
            let w = gx.hypot(gy);
            if w < 1e-6 {
                continue;
            }
            // Gradient angle folded to [0, π); the edge runs perpendicular to it.
            let a = gy.atan2(gx).rem_euclid(std::f64::consts::PI);
            let bin = ((a / std::f64::consts::PI * BINS as f64) as usize).min(BINS - 1);
            hist[bin] += w;
        }
    }
    // Smooth circularly (σ = 1 bin), then mean shift from every bin to its mode.
    let mut smooth = [0.0f64; BINS];
    for (i, s) in smooth.iter_mut().enumerate() {
        for d in -2i32..=2 {
            let j = (i as i32 + d).rem_euclid(BINS as i32) as usize;
            *s += hist[j] * (-(d * d) as f64 / 2.0).exp();
        }
    }
    let mut modes: Vec<(usize, f64)> = Vec::new();
    for start in 0..BINS {
        let mut i = start;
        loop {
            let left = smooth[(i + BINS - 1) % BINS];
            let right = smooth[(i + 1) % BINS];
            let here = smooth[i];
            if left > here && left >= right {
                i = (i + BINS - 1) % BINS;
            } else if right > here {
                i = (i + 1) % BINS;
            } else {
                break;
            }
        }
        if !modes.iter().any(|m| m.0 == i) {
            modes.push((i, smooth[i]));
        }
    }
    modes.sort_by(|a, b| b.1.total_cmp(&a.1));
    if modes.len() < 2 || modes[1].1 < 0.1 * modes[0].1 {
        return None;
    }
    // Sub-bin angle of each mode: weighted mean over the mode's ±2 bins (circular).
    let angle_of = |m: usize| {
        let (mut s, mut c) = (0.0, 0.0);
        for d in -2i32..=2 {
            let j = (m as i32 + d).rem_euclid(BINS as i32) as usize;
            let a = 2.0 * std::f64::consts::PI * (j as f64 + 0.5) / BINS as f64;
            s += hist[j] * a.sin();
            c += hist[j] * a.cos();
        }
        0.5 * s.atan2(c)
    };
    let (a1, a2) = (angle_of(modes[0].0), angle_of(modes[1].0));
    let separation = (a1 - a2).rem_euclid(std::f64::consts::PI);
    let separation = separation.min(std::f64::consts::PI - separation);
    if separation < 0.25 {
        return None;
    }
    let edge = |a: f64| {
        let e = a + std::f64::consts::FRAC_PI_2;
        Vector2::new(e.cos(), e.sin())
    };
    Some(EdgePair {
        first: edge(a1),
        second: edge(a2),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::corner_likelihood::tests::x_corner;

    #[test]
    fn edges_of_a_turned_x_corner() {
        for angle in [0.0f64, 0.4, 1.0] {
            let img = x_corner(31.0, 31.0, angle);
            let maps = CornerMaps::compute(&img, img.rect()).unwrap();
            let e = edge_directions(&maps, 31.0, 31.0).unwrap();
            // Edges along u (angle) and v (angle + π/2).
            let u = Vector2::new(angle.cos(), angle.sin());
            let v = Vector2::new(-angle.sin(), angle.cos());
            for d in [e.first, e.second] {
                let best = d.dot(&u).abs().max(d.dot(&v).abs());
                assert!(best > 0.995, "{angle}: {d:?}");
            }
            assert!(e.first.dot(&e.second).abs() < 0.1);
        }
    }
}
