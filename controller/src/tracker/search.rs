//! Finding one marker's corner row in one lens: the first marker corner (corner candidates in
//! descending likelihood, template-matched against the deployed cycled units in the
//! orientations their edges allow), then the ray search along the elliptic corner path in both
//! directions with doubling search windows.

use super::edges::{EdgePair, edge_directions};
use super::grey::GreyImage;
use super::likelihood::{Candidate, CornerMaps};
use super::pattern::{ncc, sample_affine};
use super::subpixel::{refine_saddle, refine_saddle_exact};
use ctwin_assets::unit::Template;
use nalgebra::Vector2;

/// Correlation the first corner's template match must reach.
pub const FIRST_MATCH: f64 = 0.7;
/// Correlation each further corner's template match must reach (lower: corners towards the
/// silhouette are foreshortened).
pub const NEXT_MATCH: f64 = 0.45;
/// The search stops when no corner turns up within this length (px; paper: 40).
pub const SEARCH_LENGTH: f64 = 40.0;
/// Element sizes (px per element) tried for the first corner: 30–120 mm at f ≈ 1150 px with
/// margin (the scale grows by 12 % per step).
pub const SCALES: (f64, f64) = (6.0, 60.0);
/// Ratios of the axial to the circumferential element size tried (marker axis 30°–90° to the
/// optical axis, corners off the facing line).
const RATIOS: [f64; 6] = [0.45, 0.6, 0.75, 0.9, 1.05, 1.25];

/// A matched corner: position and the unit frame at it (px per element).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MatchedCorner {
    /// Sub-pixel position (full-frame px).
    pub pixel: Vector2<f64>,
    /// Image vector of one element towards increasing angle about `z_wm`.
    pub right: Vector2<f64>,
    /// Image vector of one element towards `+z_wm`.
    pub up: Vector2<f64>,
    /// Correlation of the template match.
    pub score: f64,
}

/// The first-corner match: which cycled unit, its parity and the frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FirstMatch {
    /// Index into the cycled-unit list given.
    pub unit: usize,
    /// 0: the corner is even (`a-b-c-d` around it), 1: odd (`b-a-d-c`).
    pub parity: usize,
    /// The corner.
    pub corner: MatchedCorner,
}

/// Sub-pixel refinement of a corner whose unit frame is (`right`, `up`): the exact saddle of
/// the image smoothed at a fifth of a cell (0.8–1.6 px), within a third of a cell.
pub fn refine(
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

/// The four unit frames (right, up) that two edge lines allow for a corner seen from outside
/// (right × up < 0 in image coordinates, y down), as unit vectors.
fn frames(edges: &EdgePair) -> [(Vector2<f64>, Vector2<f64>); 4] {
    let orient = |r: Vector2<f64>, u: Vector2<f64>| {
        let u = if r.x * u.y - r.y * u.x < 0.0 { u } else { -u };
        (r, u)
    };
    [
        orient(edges.first, edges.second),
        orient(-edges.first, edges.second),
        orient(edges.second, edges.first),
        orient(-edges.second, edges.first),
    ]
}

/// Try a candidate as a first marker corner against `units` (each `[even, odd]` template pair).
/// `scale_hint` (px per element) narrows the scales tried.
pub fn match_first_corner(
    image: &GreyImage,
    maps: &CornerMaps,
    candidate: &Candidate,
    units: &[[Template; 2]],
    scale_hint: Option<f64>,
) -> Option<FirstMatch> {
    let start = Vector2::new(candidate.x as f64, candidate.y as f64);
    let pixel = refine_saddle(maps, start, 1.5).unwrap_or(start);
    let edges = edge_directions(maps, pixel.x, pixel.y)?;
    let (lo, hi) = match scale_hint {
        Some(s) => (0.85 * s, 1.2 * s),
        None => SCALES,
    };
    // A match this good ends the scan (the rest can only tie).
    const SURE: f64 = 0.92;
    // (score, unit, parity, right, up) of the best match so far.
    type Best = (f64, usize, usize, Vector2<f64>, Vector2<f64>);
    let mut best: Option<Best> = None;
    'scan: for (r, u) in frames(&edges) {
        let mut s = lo;
        while s <= hi {
            for ratio in RATIOS {
                let (right, up) = (r * s, u * s * ratio);
                let Some(samples) = sample_affine(image, pixel, right, up) else {
                    continue;
                };
                for (k, pair) in units.iter().enumerate() {
                    for (parity, t) in pair.iter().enumerate() {
                        let score = ncc(&samples, *t);
                        if best.is_none_or(|b| score > b.0) {
                            best = Some((score, k, parity, right, up));
                        }
                    }
                }
                if best.is_some_and(|b| b.0 >= SURE) {
                    break 'scan;
                }
            }
            s *= 1.12;
        }
    }
    let (score, unit, parity, right, up) = best?;
    if score < FIRST_MATCH {
        return None;
    }
    let pixel = refine(image, pixel, &right, &up)?;
    Some(FirstMatch {
        unit,
        parity,
        corner: MatchedCorner {
            pixel,
            right,
            up,
            score,
        },
    })
}

/// Walk from the first corner along the corner row, `direction` +1 towards increasing angle
/// (corner index +1 per step) or −1. Returns the corners found after the first, in walking
/// order. `templates[p]` is the template around corners of parity `p`.
pub fn ray_search(
    image: &GreyImage,
    maps: &CornerMaps,
    first: &MatchedCorner,
    first_parity: usize,
    templates: &[Template; 2],
    direction: i32,
) -> Vec<MatchedCorner> {
    let mut found: Vec<MatchedCorner> = Vec::new();
    let sign = direction as f64;
    let mut last = *first;
    let mut step = first.right * sign;
    let mut previous_step: Option<Vector2<f64>> = None;
    for n in 1..=23 {
        let spacing = step.norm();
        if spacing < 3.0 {
            break;
        }
        // Along the ellipse: the last step, bent by the last change of step.
        let predicted = match previous_step {
            Some(p) => last.pixel + step + (step - p),
            None => last.pixel + step,
        };
        let parity = (first_parity as i32 + direction * n).rem_euclid(2) as usize;
        let limit = (0.45 * spacing).min(0.5 * SEARCH_LENGTH);
        let mut half = 1.0f64;
        let mut accepted = None;
        let mut tried: Vec<(i32, i32)> = Vec::new();
        'windows: loop {
            let h = half.min(limit);
            // The paper's threshold selects first-corner candidates; along the ray the window's
            // strongest response is taken whatever its level (the template decides), which
            // keeps small, far corners.
            for c in maps.local_maxima_near(predicted.x, predicted.y, h, 0.0) {
                if tried.contains(&(c.x, c.y)) {
                    continue;
                }
                tried.push((c.x, c.y));
                let start = Vector2::new(c.x as f64, c.y as f64);
                let Some(pixel) = refine(image, start, &step, &last.up) else {
                    continue;
                };
                let right = (pixel - last.pixel) * sign;
                let up = local_up(maps, &pixel, &last.up);
                let Some(samples) = sample_affine(image, pixel, right, up) else {
                    continue;
                };
                let score = ncc(&samples, templates[parity]);
                if score >= NEXT_MATCH {
                    accepted = Some(MatchedCorner {
                        pixel,
                        right,
                        up,
                        score,
                    });
                    break 'windows;
                }
            }
            if half >= limit {
                break;
            }
            half *= 2.0;
        }
        let Some(c) = accepted else {
            break;
        };
        previous_step = Some(step);
        step = c.pixel - last.pixel;
        last = c;
        found.push(c);
    }
    found
}

/// The axial unit vector at a new corner: the local edge closest to the last one, at the last
/// one's length and sense (kept when the edges disagree by more than 30°).
fn local_up(maps: &CornerMaps, pixel: &Vector2<f64>, last_up: &Vector2<f64>) -> Vector2<f64> {
    let n = last_up.norm();
    let dir = last_up / n;
    if let Some(e) = edge_directions(maps, pixel.x, pixel.y) {
        let best = if e.first.dot(&dir).abs() > e.second.dot(&dir).abs() {
            e.first
        } else {
            e.second
        };
        let best = if best.dot(&dir) < 0.0 { -best } else { best };
        if best.dot(&dir) > 30f64.to_radians().cos() {
            return best * n;
        }
    }
    *last_up
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::StereoRig;
    use crate::tracker::pattern::MarkerTemplates;
    use crate::tracker::synthetic::draw_markers;
    use crate::tracker::tests::placement;
    use ctwin_assets::catalog::Catalog;
    use ctwin_assets::element::elements;
    use ctwin_assets::geometry::corner_positions;

    #[test]
    fn the_first_corner_and_the_ray_search_follow_the_row_in_order() {
        let rig = StereoRig::default_endoscope();
        let design = Catalog::committed().unwrap().marker(3).unwrap();
        let t = MarkerTemplates::new(&design, &elements());
        // Corner 2 faces the lens.
        let truth = placement(
            0.06,
            80f64.to_radians(),
            -2.0 * ctwin_assets::geometry::BETA,
            [0.0, 0.0],
        );
        let img = draw_markers(&rig.left, &[(truth, &design)]);
        let maps = CornerMaps::compute(&img, &img.rect).unwrap();
        let px = |i: usize| {
            let p = rig
                .left
                .project(&truth.transform_point(&corner_positions()[i]))
                .unwrap();
            Vector2::new(p.x, p.y)
        };
        let start = px(2);
        let cand = maps.local_maxima_near(start.x, start.y, 2.0, 0.0)[0];
        let first = match_first_corner(&img, &maps, &cand, &[t.cycled], None).unwrap();
        assert_eq!(first.parity, 0, "corner 2 is even");
        assert!((first.corner.pixel - start).norm() < 0.1);
        // `right` points towards corner 3.
        assert!(first.corner.right.dot(&(px(3) - px(2))) > 0.0);
        let forward = ray_search(&img, &maps, &first.corner, 0, &t.cycled, 1);
        let backward = ray_search(&img, &maps, &first.corner, 0, &t.cycled, -1);
        assert!(
            forward.len() >= 3 && backward.len() >= 3,
            "{} {}",
            forward.len(),
            backward.len()
        );
        // In order, on the right corners (the three nearest the facing one on each side, up
        // to 45° from it, to a quarter pixel; beyond, foreshortening blurs the saddles).
        for (n, c) in forward.iter().enumerate().take(3) {
            assert!((c.pixel - px(3 + n)).norm() < 0.25, "forward {n}");
        }
        for (n, c) in backward.iter().enumerate().take(3) {
            assert!(
                (c.pixel - px((24 + 1 - n) % 24)).norm() < 0.25,
                "backward {n}"
            );
        }
        for (n, c) in forward.iter().enumerate() {
            assert!(
                (c.pixel - px((3 + n) % 24)).norm() < 2.0,
                "forward {n} is the next corner"
            );
        }
        // A candidate with no marker around it does not match.
        let blank = GreyImage {
            data: vec![0.45; img.data.len()],
            ..img.clone()
        };
        let blank_maps = CornerMaps::compute(&blank, &blank.rect).unwrap();
        assert!(blank_maps.candidates(&blank_maps.rect).is_empty());
    }
}
