//! Template matching of pattern units (paper §III.A.2): the deployed markers' templates,
//! sampling the image at a unit's 8×8 cell centres (in an image-space frame before the pose is
//! known, on the cylinder through the camera model after), normalised cross-correlation, and
//! the first marker corner: corner candidates matched against the deployed cycled units in the
//! orientations their edge lines allow, over a scan of scales and axial ratios.

use super::corner_likelihood::{Candidate, CornerMaps};
use super::edge_directions::{EdgePair, edge_directions_within};
use super::grey::GreyImage;
use super::subpixel::{refine_corner, refine_saddle};
use crate::Pose;
use crate::camera::CameraModel;
use ctwin_assets::catalog::MarkerDesign;
use ctwin_assets::element::{CELLS, Element};
use ctwin_assets::geometry::{BETA, ELEMENT, RADIUS};
use ctwin_assets::unit::{SIDE, Template};
use nalgebra::{Point3, Vector2};

/// Cells of a unit's template.
pub const N: usize = SIDE * SIDE;

/// One deployed marker's templates.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerTemplates {
    /// Marker id.
    pub id: u32,
    /// Index of the cycled unit in the catalog's list (markers sharing it share the row).
    pub cycled_unit: [u8; 4],
    /// Cycled unit around even corners (`a-b-c-d`) and odd corners (`b-a-d-c`).
    pub cycled: [Template; 2],
    /// Distinctive units A–F.
    pub distinctive: [Template; 6],
}

impl MarkerTemplates {
    /// Templates of a marker design.
    pub fn new(design: &MarkerDesign, elements: &[Element]) -> Self {
        Self {
            id: design.id,
            cycled_unit: design.cycled.0,
            cycled: [
                design.cycled.template(elements),
                design.cycled.swapped().template(elements),
            ],
            distinctive: std::array::from_fn(|k| design.distinctive[k].template(elements)),
        }
    }
}

/// Unit-plane offset (in elements, right and up) of cell (`row`, `col`)'s centre from the unit
/// centre.
#[inline]
fn cell_offset(row: usize, col: usize) -> (f64, f64) {
    let c = CELLS as f64;
    ((col as f64 + 0.5) / c - 1.0, 1.0 - (row as f64 + 0.5) / c)
}

/// Samples at the cell centres of a unit centred at `centre`, whose rightward element axis is
/// `right` and upward element axis `up` in the image (px per element).
pub fn sample_affine(
    image: &GreyImage,
    centre: Vector2<f64>,
    right: Vector2<f64>,
    up: Vector2<f64>,
) -> Option<[f32; N]> {
    let mut out = [0.0f32; N];
    for row in 0..SIDE {
        for col in 0..SIDE {
            let (a, b) = cell_offset(row, col);
            let p = centre + right * a + up * b;
            out[row * SIDE + col] = image.sample(p.x, p.y)?;
        }
    }
    Some(out)
}

/// Samples at the cell centres of the unit centred on the cylinder at angle `angle` (rad,
/// about z of `lens_t_wm`'s frame) and height `z` (m), seen through `camera`.
pub fn sample_surface(
    image: &GreyImage,
    camera: &CameraModel,
    lens_t_wm: &Pose,
    angle: f64,
    z: f64,
) -> Option<[f32; N]> {
    let mut out = [0.0f32; N];
    for row in 0..SIDE {
        for col in 0..SIDE {
            let (a, b) = cell_offset(row, col);
            let t = angle + a * BETA;
            let p = Point3::new(RADIUS * t.cos(), RADIUS * t.sin(), z + b * ELEMENT);
            let px = camera.project(&lens_t_wm.transform_point(&p)).ok()?;
            out[row * SIDE + col] = image.sample(px.x, px.y)?;
        }
    }
    Some(out)
}

/// Normalised cross-correlation of samples with a binary template (black −1, white +1), in
/// [−1, 1]; 0 when the samples are flat (no pattern there).
pub fn ncc(samples: &[f32; N], template: Template) -> f64 {
    let mean = samples.iter().map(|&v| v as f64).sum::<f64>() / N as f64;
    let blacks = template.0.count_ones() as f64;
    let t_mean = (N as f64 - 2.0 * blacks) / N as f64;
    let (mut st, mut ss, mut tt) = (0.0, 0.0, 0.0);
    for (k, &v) in samples.iter().enumerate() {
        let s = v as f64 - mean;
        let t = if template.0 >> k & 1 == 1 { -1.0 } else { 1.0 } - t_mean;
        st += s * t;
        ss += s * s;
        tt += t * t;
    }
    // Flat patches (σ below 2 % of full scale) carry no pattern.
    if ss < N as f64 * 4e-4 || tt <= 0.0 {
        return 0.0;
    }
    st / (ss * tt).sqrt()
}

/// Correlation the first corner's template match must reach.
pub const FIRST_MATCH: f64 = 0.7;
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

/// Half-sides (px) of the windows whose gradients give a candidate's edge lines: the paper's
/// 9×9, then 17×17 for a far marker, whose elements' own cell edges (2–3 px apart at 120 mm,
/// blurred) swamp the corner's circumferential line in the small window while the longer
/// element borders dominate the large one.
pub const EDGE_WINDOWS: [i32; 2] = [super::edge_directions::HALF, 8];

/// Try a candidate as a first marker corner against `units` (each `[even, odd]` template pair).
/// `scale_hint` (px per element) narrows the scales tried; `windows` are the half-sides of
/// the edge-direction windows whose frames are tried (in turn, the first good match ends it).
pub fn match_first_corner(
    image: &GreyImage,
    maps: &CornerMaps,
    candidate: &Candidate,
    units: &[[Template; 2]],
    scale_hint: Option<f64>,
    windows: &[i32],
) -> Option<FirstMatch> {
    let start = Vector2::new(candidate.x as f64, candidate.y as f64);
    let pixel = refine_saddle(maps, start, 1.5).unwrap_or(start);
    windows.iter().find_map(|&half| {
        let edges = edge_directions_within(maps, pixel.x, pixel.y, half)?;
        match_with_edges(image, pixel, &edges, units, scale_hint)
    })
}

/// [`match_first_corner`] at `pixel` with the frames one pair of edge lines allows.
fn match_with_edges(
    image: &GreyImage,
    pixel: Vector2<f64>,
    edges: &EdgePair,
    units: &[[Template; 2]],
    scale_hint: Option<f64>,
) -> Option<FirstMatch> {
    let (lo, hi) = match scale_hint {
        Some(s) => (0.85 * s, 1.2 * s),
        None => SCALES,
    };
    // A match this good ends the scan (the rest can only tie).
    const SURE: f64 = 0.92;
    // (score, unit, parity, right, up) of the best match so far.
    type Best = (f64, usize, usize, Vector2<f64>, Vector2<f64>);
    let mut best: Option<Best> = None;
    'scan: for (r, u) in frames(edges) {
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
    let pixel = refine_corner(image, pixel, &right, &up)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracker::grey::Rect;
    use ctwin_assets::element::elements;
    use ctwin_assets::unit::Unit;

    #[test]
    fn a_drawn_unit_matches_its_template_and_not_its_turns() {
        let e = elements();
        let unit = Unit([3, 7, 12, 20]);
        let t = unit.template(&e);
        // Draw the unit at 16 px per element, centre (32, 32), right = +x, up = −y.
        let patch = ctwin_assets::template::unit_patch(&e, &unit, 16.0, 0.0, 64);
        let data = patch
            .data
            .iter()
            .map(|v| if v.is_nan() { 1.0 } else { *v })
            .collect();
        let img = GreyImage::new(
            64,
            64,
            Rect {
                x0: 0,
                y0: 0,
                x1: 64,
                y1: 64,
            },
            data,
        )
        .expect("a whole frame");
        // Pixel centres sit at integers: the patch centre is at 31.5.
        let c = Vector2::new(31.5, 31.5);
        let s = sample_affine(&img, c, Vector2::new(16.0, 0.0), Vector2::new(0.0, -16.0)).unwrap();
        assert!(ncc(&s, t) > 0.99, "{}", ncc(&s, t));
        let turned = ncc(&s, t.rotated().rotated());
        assert!(turned < 0.5, "{turned}");
        assert_eq!(ncc(&[0.5; N], t), 0.0);
    }
}
