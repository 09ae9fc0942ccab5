//! Template matching of pattern units (paper §III.A.2): the deployed markers' templates,
//! sampling the image at a unit's 8×8 cell centres (in an image-space frame before the pose is
//! known, on the cylinder through the camera model after), normalised cross-correlation, and
//! the first marker corner: corner candidates matched against the deployed cycled units in the
//! orientations their edge lines allow, over a scan of scales and axial ratios.

use super::corner_likelihood::{Candidate, CornerMaps};
use super::edge_directions::{EdgePair, edge_directions_within};
use super::subpixel::{refine_corner, refine_saddle};
use ctwin_assets::catalog::MarkerDesign;
use ctwin_assets::element::{CELLS, Element, walsh};
use ctwin_assets::geometry::{BETA, ELEMENT, RADIUS};
use ctwin_assets::unit::{SIDE, Template};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::CameraModel;
use ctwin_geometry::grey::GreyImage;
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

/// Try a candidate as a first marker corner against `units` (each `[even, odd]` template pair,
/// prepared).
/// `scale_hint` (px per element) narrows the scales tried; `windows` are the half-sides of
/// the edge-direction windows whose frames are tried (in turn, the first window that gives a
/// match ends it).
///
/// Returns every frame's best match that reaches [`FIRST_MATCH`], best first: the edge lines
/// leave four frames, and a catalog chosen to be told apart along a row (the second-wave
/// cycled units) may have a unit whose quarter turn reads like another unit. Which reading is
/// the marker is left to the ray search (a quarter-turned reading walks along the marker axis
/// and finds no next corner) and to the distinctive row.
pub fn match_first_corner(
    image: &GreyImage,
    maps: &CornerMaps,
    candidate: &Candidate,
    units: &UnitScorers,
    scale_hint: Option<f64>,
    windows: &[i32],
) -> Vec<FirstMatch> {
    let start = Vector2::new(candidate.x as f64, candidate.y as f64);
    let pixel = refine_saddle(maps, start, 1.5).unwrap_or(start);
    for &half in windows {
        let Some(edges) = edge_directions_within(maps, pixel.x, pixel.y, half) else {
            continue;
        };
        let found = match_with_edges(image, pixel, &edges, units, scale_hint);
        if !found.is_empty() {
            return found;
        }
    }
    Vec::new()
}

/// A template as its four quadrants' Walsh patterns: per quadrant (top-left, top-right,
/// bottom-left, bottom-right) the index `4 i + j` of `walsh(i, j)` and whether the element
/// is its negative. Every catalog unit is four Walsh elements, so its correlation with a
/// sampling is four look-ups into the quadrants' Walsh–Hadamard transforms instead of 64
/// products; a template of other cells (none in the catalog) is scored cell by cell.
#[derive(Clone, Copy, Debug, PartialEq)]
struct WalshTemplate {
    quadrants: [(usize, bool); 4],
    /// `N (1 − t̄²)`: the template's sum of squares about its mean.
    squares: f64,
    /// Its square root (the correlation's denominator is the product of the two roots: one
    /// square root per sampling, not one per template).
    norm: f64,
    /// Its mean (black −1, white +1).
    mean: f64,
}

impl WalshTemplate {
    fn new(t: Template) -> Option<Self> {
        let mut quadrants = [(0, false); 4];
        for (k, q) in quadrants.iter_mut().enumerate() {
            let (r0, c0) = ((k / 2) * CELLS, (k % 2) * CELLS);
            let mut bits = 0u16;
            for r in 0..CELLS {
                for c in 0..CELLS {
                    if t.black(r0 + r, c0 + c) {
                        bits |= 1 << (CELLS * r + c);
                    }
                }
            }
            *q = (0..CELLS * CELLS).find_map(|w| {
                let e = walsh(w / CELLS, w % CELLS).0;
                if bits == e {
                    Some((w, false))
                } else if bits == !e {
                    Some((w, true))
                } else {
                    None
                }
            })?;
        }
        let mean = (N as f64 - 2.0 * t.0.count_ones() as f64) / N as f64;
        let squares = N as f64 * (1.0 - mean * mean);
        Some(Self {
            quadrants,
            squares,
            norm: squares.sqrt(),
            mean,
        })
    }
}

/// One sampling prepared for many templates: the samples about their mean, their sum of
/// squares, and each quadrant's 4×4 Walsh–Hadamard transform (`4 i + j` ↦ Σ s · w_ij).
struct Prepared {
    values: [f64; N],
    sum: f64,
    squares: f64,
    /// `√squares`.
    norm: f64,
    walsh: [[f64; CELLS * CELLS]; 4],
}

/// The 4-point Walsh–Hadamard transform in natural order (`i` ↦ Σ_r (−1)^|i∧r| x_r).
fn wht4(x: [f64; 4]) -> [f64; 4] {
    let (s0, s1, s2, s3) = (x[0] + x[1], x[0] - x[1], x[2] + x[3], x[2] - x[3]);
    [s0 + s2, s1 + s3, s0 - s2, s1 - s3]
}

impl Prepared {
    fn new(samples: &[f32; N]) -> Self {
        let mean = samples.iter().map(|&v| v as f64).sum::<f64>() / N as f64;
        let values = samples.map(|v| v as f64 - mean);
        let walsh = std::array::from_fn(|k| {
            let (r0, c0) = ((k / 2) * CELLS, (k % 2) * CELLS);
            // Rows first (over the columns c), then columns (over the rows r).
            let rows: [[f64; 4]; 4] = std::array::from_fn(|r| {
                wht4(std::array::from_fn(|c| values[(r0 + r) * SIDE + c0 + c]))
            });
            let mut out = [0.0; CELLS * CELLS];
            for j in 0..CELLS {
                let col = wht4(std::array::from_fn(|r| rows[r][j]));
                for i in 0..CELLS {
                    out[CELLS * i + j] = col[i];
                }
            }
            out
        });
        let squares: f64 = values.iter().map(|v| v * v).sum();
        Self {
            values,
            sum: values.iter().sum(),
            squares,
            norm: squares.sqrt(),
            walsh,
        }
    }

    /// Whether the samples are flat (σ below 2 % of full scale): no pattern, as [`ncc`].
    fn flat(&self) -> bool {
        self.squares < N as f64 * 4e-4
    }

    /// [`ncc`] with a template given as its Walsh quadrants.
    fn ncc_walsh(&self, t: &WalshTemplate) -> f64 {
        if self.flat() || t.squares <= 0.0 {
            return 0.0;
        }
        // A quadrant of walsh(i, j) is black (−1) where w_ij = +1: it adds −W_ij; its
        // negative adds +W_ij.
        let dot: f64 = t
            .quadrants
            .iter()
            .zip(&self.walsh)
            .map(|(&(w, negative), coefficients)| {
                if negative {
                    coefficients[w]
                } else {
                    -coefficients[w]
                }
            })
            .sum();
        (dot - t.mean * self.sum) / (self.norm * t.norm)
    }

    /// [`ncc`] with any template, cell by cell.
    fn ncc_cells(&self, template: Template) -> f64 {
        let blacks = template.0.count_ones() as f64;
        let t_mean = (N as f64 - 2.0 * blacks) / N as f64;
        let tt = N as f64 * (1.0 - t_mean * t_mean);
        if self.flat() || tt <= 0.0 {
            return 0.0;
        }
        let dot: f64 = self
            .values
            .iter()
            .enumerate()
            .map(|(k, v)| if template.0 >> k & 1 == 1 { -v } else { *v })
            .sum();
        (dot - t_mean * self.sum) / (self.squares * tt).sqrt()
    }
}

/// A template to score against many samplings: its Walsh form when it has one.
#[derive(Clone, Copy, Debug)]
struct Scorer {
    template: Template,
    walsh: Option<WalshTemplate>,
}

impl Scorer {
    fn new(template: Template) -> Self {
        Self {
            template,
            walsh: WalshTemplate::new(template),
        }
    }

    fn ncc(&self, samples: &Prepared) -> f64 {
        match &self.walsh {
            Some(w) => samples.ncc_walsh(w),
            None => samples.ncc_cells(self.template),
        }
    }
}

/// Cycled-unit template pairs prepared once per search for the first-corner match (with a
/// whole catalog deployed, 73 pairs are scored at each of up to 1200 candidates).
#[derive(Clone, Debug)]
pub struct UnitScorers(Vec<[Scorer; 2]>);

impl UnitScorers {
    /// The pairs `[even, odd]` of each unit, in the order the matches index them.
    pub fn new(units: &[[Template; 2]]) -> Self {
        Self(units.iter().map(|pair| pair.map(Scorer::new)).collect())
    }
}

/// [`match_first_corner`] at `pixel` with the frames one pair of edge lines allows.
fn match_with_edges(
    image: &GreyImage,
    pixel: Vector2<f64>,
    edges: &EdgePair,
    scorers: &UnitScorers,
    scale_hint: Option<f64>,
) -> Vec<FirstMatch> {
    let (lo, hi) = match scale_hint {
        Some(s) => (0.85 * s, 1.2 * s),
        None => SCALES,
    };
    // A match this good ends the frame's scan (the rest of it can only tie).
    const SURE: f64 = 0.92;
    // Each frame's best match.
    let mut bests: Vec<Best> = Vec::with_capacity(4);
    // Frames 1 and 3 are frames 0 and 2 turned half a turn (both axes negated): the same
    // points, the grid read backwards (the cell offsets are symmetric and exact). Each even
    // frame's samplings, by (scale step, ratio), serve the odd frame after it.
    let mut turned: Vec<Option<[f32; N]>> = Vec::new();
    let frames = frames(edges);
    for (f, &(r, u)) in frames.iter().enumerate() {
        let mut best: Option<Best> = None;
        let mut s = lo;
        // The sampling's place in the frame's scan (scale step by ratio), as in the one before.
        let mut key = 0;
        if f % 2 == 0 {
            turned.clear();
        }
        // (Edges along one line leave the two frames unturned: no reuse then.)
        let reuse = f % 2 == 1 && frames[f - 1] == (-r, -u);
        'frame: while s <= hi {
            for ratio in RATIOS {
                let (right, up) = (r * s, u * s * ratio);
                let samples = match turned.get(key) {
                    Some(held) if reuse => held.map(|mut samples| {
                        samples.reverse();
                        samples
                    }),
                    _ => sample_affine(image, pixel, right, up),
                };
                key += 1;
                if f % 2 == 0 {
                    turned.push(samples);
                }
                let Some(samples) = samples else {
                    continue;
                };
                score_units(scorers, &samples, (right, up), &mut best);
                if best.is_some_and(|b| b.0 >= SURE) {
                    break 'frame;
                }
            }
            s *= 1.12;
        }
        bests.extend(best.filter(|b| b.0 >= FIRST_MATCH));
    }
    bests.sort_by(|a, b| b.0.total_cmp(&a.0));
    bests
        .into_iter()
        .filter_map(|best| refined(image, pixel, best))
        .collect()
}

/// (score, unit, parity, right, up) of a frame's best match.
type Best = (f64, usize, usize, Vector2<f64>, Vector2<f64>);

/// Score one sampling (taken along `axes`, right and up) against every unit's templates in
/// both parities, keeping the best so far.
fn score_units(
    scorers: &UnitScorers,
    samples: &[f32; N],
    axes: (Vector2<f64>, Vector2<f64>),
    best: &mut Option<Best>,
) {
    let prepared = Prepared::new(samples);
    for (k, pair) in scorers.0.iter().enumerate() {
        for (parity, t) in pair.iter().enumerate() {
            let score = t.ncc(&prepared);
            if best.is_none_or(|b| score > b.0) {
                *best = Some((score, k, parity, axes.0, axes.1));
            }
        }
    }
}

/// A frame's best match with its corner refined to the pixel (none where it cannot be).
fn refined(
    image: &GreyImage,
    pixel: Vector2<f64>,
    (score, unit, parity, right, up): Best,
) -> Option<FirstMatch> {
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
    use ctwin_assets::element::elements;
    use ctwin_assets::unit::Unit;
    use ctwin_geometry::grey::Rect;

    #[test]
    fn a_sampling_turned_half_a_turn_is_the_same_grid_read_backwards() {
        // An image of anything: the claim is about the sampling points, to the bit.
        let data: Vec<f32> = (0..80 * 60)
            .map(|k| ((k * 7919 % 997) as f32 / 997.0).sqrt())
            .collect();
        let rect = Rect {
            x0: 0,
            y0: 0,
            x1: 80,
            y1: 60,
        };
        let img = GreyImage::new(80, 60, rect, data).expect("a whole frame");
        let centre = Vector2::new(40.3, 29.8);
        for (right, up) in [
            (Vector2::new(3.7, 1.1), Vector2::new(0.6, -2.9)),
            (Vector2::new(-5.2, 0.3), Vector2::new(-0.4, 4.45)),
        ] {
            let forward = sample_affine(&img, centre, right, up).expect("inside");
            let mut turned = sample_affine(&img, centre, -right, -up).expect("inside");
            turned.reverse();
            assert_eq!(forward.map(f32::to_bits), turned.map(f32::to_bits));
        }
        // The frames an edge pair allows come in turned pairs.
        let edges = EdgePair {
            first: Vector2::new(0.8, 0.6),
            second: Vector2::new(-0.28, 0.96),
        };
        let f = frames(&edges);
        assert_eq!(f[1], (-f[0].0, -f[0].1));
        assert_eq!(f[3], (-f[2].0, -f[2].1));
    }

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
        // The Walsh and cell-by-cell forms agree with the plain one, on the drawn unit and on
        // samples of anything.
        let noise: [f32; N] = std::array::from_fn(|k| ((k * 37 % 64) as f32 / 64.0).powi(2));
        let lopsided = Template(0xFFFF_0000_0000_00FF);
        for samples in [s, noise] {
            let p = Prepared::new(&samples);
            for template in [t, t.rotated(), Unit([1, 2, 3, 4]).template(&e), lopsided] {
                let scorer = Scorer::new(template);
                let d = (scorer.ncc(&p) - ncc(&samples, template)).abs();
                assert!(d < 1e-9, "{d}");
                let d = (p.ncc_cells(template) - ncc(&samples, template)).abs();
                assert!(d < 1e-9, "{d}");
            }
        }
        assert!(WalshTemplate::new(t).is_some());
        assert!(WalshTemplate::new(lopsided).is_none());
        assert_eq!(Scorer::new(t).ncc(&Prepared::new(&[0.5; N])), 0.0);
    }
}
