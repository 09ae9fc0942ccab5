//! Template matching of pattern units: the deployed markers' templates, sampling the image at
//! a unit's 8×8 cell centres (in an image-space frame before the pose is known, on the
//! cylinder through the camera model after), and normalised cross-correlation.

use super::grey::GreyImage;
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
        let img = GreyImage {
            frame_width: 64,
            frame_height: 64,
            rect: Rect {
                x0: 0,
                y0: 0,
                x1: 64,
                y1: 64,
            },
            data,
        };
        // Pixel centres sit at integers: the patch centre is at 31.5.
        let c = Vector2::new(31.5, 31.5);
        let s = sample_affine(&img, c, Vector2::new(16.0, 0.0), Vector2::new(0.0, -16.0)).unwrap();
        assert!(ncc(&s, t) > 0.99, "{}", ncc(&s, t));
        let turned = ncc(&s, t.rotated().rotated());
        assert!(turned < 0.5, "{turned}");
        assert_eq!(ncc(&[0.5; N], t), 0.0);
    }
}
