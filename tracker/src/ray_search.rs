//! The ray search of the paper's §III.A.3: from the first marker corner along the elliptic
//! corner row in both directions, each next corner looked for in a window doubled from 1 px
//! around the curvature-extrapolated prediction, its strongest corner-likelihood maximum
//! checked against the cycled template of its parity; the search ends where no corner turns
//! up within 40 px.

use super::corner_likelihood::CornerMaps;
use super::edge_directions::edge_directions;
use super::subpixel::refine_corner;
use super::template_match::{MatchedCorner, ncc, sample_affine};
use ctwin_assets::unit::Template;
use ctwin_geometry::grey::GreyImage;
use nalgebra::Vector2;

/// Correlation each further corner's template match must reach (lower: corners towards the
/// silhouette are foreshortened).
pub const NEXT_MATCH: f64 = 0.45;
/// The search stops when no corner turns up within this length (px; paper: 40).
pub const SEARCH_LENGTH: f64 = 40.0;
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
        let from = last.pixel;
        let accepted = corner_near(
            image,
            maps,
            predicted,
            limit,
            &step,
            &last.up,
            templates[parity],
            |pixel| (pixel - from) * sign,
        );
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

/// The corner nearest `predicted` whose surroundings match `template`: the strongest
/// corner-likelihood maxima in windows doubled from 1 px up to `limit` (px) around it, each
/// refined to its saddle at the scale of `step` (one element along the row) and `up` (one
/// element along the axis), the first whose template correlation reaches [`NEXT_MATCH`]
/// taken. `right_of` gives the element vector along the row at a refined position.
#[allow(clippy::too_many_arguments)]
pub fn corner_near(
    image: &GreyImage,
    maps: &CornerMaps,
    predicted: Vector2<f64>,
    limit: f64,
    step: &Vector2<f64>,
    up: &Vector2<f64>,
    template: Template,
    right_of: impl Fn(Vector2<f64>) -> Vector2<f64>,
) -> Option<MatchedCorner> {
    let try_from = |start: Vector2<f64>| -> Option<MatchedCorner> {
        let pixel = refine_corner(image, start, step, up)?;
        let right = right_of(pixel);
        let up = local_up(maps, &pixel, up);
        let samples = sample_affine(image, pixel, right, up)?;
        let score = ncc(&samples, template);
        (score >= NEXT_MATCH).then_some(MatchedCorner {
            pixel,
            right,
            up,
            score,
        })
    };
    let mut half = 1.0f64;
    let mut tried: Vec<(i32, i32)> = Vec::new();
    loop {
        let h = half.min(limit);
        // The paper's threshold selects first-corner candidates; here the window's strongest
        // response is taken whatever its level (the template decides), which keeps small,
        // far corners.
        for c in maps.local_maxima_near(predicted.x, predicted.y, h, 0.0) {
            if tried.contains(&(c.x, c.y)) {
                continue;
            }
            tried.push((c.x, c.y));
            if let Some(found) = try_from(Vector2::new(c.x as f64, c.y as f64)) {
                return Some(found);
            }
        }
        if half >= limit {
            break;
        }
        half *= 2.0;
    }
    // A far marker's corner often has no likelihood maximum of its own within reach of the
    // refinement (its elements' cell junctions, 2–3 px away, are stronger): the prediction
    // itself is the last start.
    try_from(predicted)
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
    use crate::synthetic::draw_markers;
    use crate::template_match::{EDGE_WINDOWS, MarkerTemplates, UnitScorers, match_first_corner};
    use crate::tests::placement;
    use ctwin_assets::catalog::Catalog;
    use ctwin_assets::element::elements;
    use ctwin_assets::geometry::corner_positions;
    use ctwin_geometry::camera::StereoRig;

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
        let maps = CornerMaps::compute(&img, img.rect()).unwrap();
        let px = |i: usize| {
            let p = rig
                .left
                .project(&truth.transform_point(&corner_positions()[i]))
                .unwrap();
            Vector2::new(p.x, p.y)
        };
        let start = px(2);
        let cand = maps.local_maxima_near(start.x, start.y, 2.0, 0.0)[0];
        let first = match_first_corner(
            &img,
            &maps,
            &cand,
            &UnitScorers::new(&[t.cycled]),
            None,
            &EDGE_WINDOWS[..1],
        )[0];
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
        let blank = img.filled(0.45);
        let blank_maps = CornerMaps::compute(&blank, blank.rect()).unwrap();
        assert!(blank_maps.candidates(&blank_maps.rect).is_empty());
    }
}
