//! The unwrapped cylinder texture of a marker and its exact mapping.
//!
//! Image coordinates: `(x, y)` with the origin at the top-left corner of the top-left pixel,
//! x to the right, y down; pixel `(i, j)` covers `[i, i+1) × [j, j+1)` (texture UV =
//! `(x / width, y / height)`). The mapping to the cylinder is
//!
//! ```text
//! angle(x) = column0_angle_rad + 2π x / width_px      (right-handed about z_wm, from x_wm)
//! z_mm(y)  = v0_z_mm − y / px_per_mm
//! ```
//! so x grows with the angle and y grows towards −z_wm; seen from outside with z up the image
//! is the surface as it appears, unmirrored.

use crate::catalog::MarkerDesign;
use crate::element::Element;
use crate::geometry::{self, Cell, cell_at};
use image::GrayImage;
use serde::{Deserialize, Serialize};

/// Angle at the texture's left edge: the middle of the column left of corner 0, so the seam
/// of a wrapped print falls inside a column, not on a corner.
pub const COLUMN0_ANGLE: f64 = -geometry::BETA / 2.0;

/// A point of interest in the texture (image coordinates, px).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TexturePoint {
    /// Corner or pattern index.
    pub index: usize,
    /// x (px).
    pub u: f64,
    /// y (px).
    pub v: f64,
}

/// The `tex.json` beside a texture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TextureMap {
    /// Marker id.
    pub marker_id: u32,
    /// Circumference covered by the image width (mm).
    pub circumference_mm: f64,
    /// Height covered by the image (mm).
    pub height_mm: f64,
    /// Scale in both directions (px/mm): `width_px / circumference_mm`.
    pub px_per_mm: f64,
    /// Image width (px).
    pub width_px: u32,
    /// Image height (px).
    pub height_px: u32,
    /// Angle about z_wm, from x_wm, of the left edge (x = 0) (rad).
    pub column0_angle_rad: f64,
    /// How x relates to the angle.
    pub u_direction: String,
    /// z_wm of the top edge (y = 0) (mm).
    pub v0_z_mm: f64,
    /// How y relates to z.
    pub v_direction: String,
    /// Pixel convention.
    pub pixel_convention: String,
    /// The 24 marker corners.
    pub corners: Vec<TexturePoint>,
    /// The six distinctive pattern centres, A to F.
    pub pattern_centres: Vec<TexturePoint>,
}

impl TextureMap {
    /// Image position of a surface point (`angle` rad, `z` m).
    pub fn to_image(&self, angle: f64, z: f64) -> (f64, f64) {
        let tau = 2.0 * std::f64::consts::PI;
        let a = (angle - self.column0_angle_rad).rem_euclid(tau);
        (
            a / tau * self.width_px as f64,
            (self.v0_z_mm - z * 1e3) * self.px_per_mm,
        )
    }

    /// Surface point (`angle` rad, `z` m) of an image position.
    pub fn to_surface(&self, u: f64, v: f64) -> (f64, f64) {
        let tau = 2.0 * std::f64::consts::PI;
        (
            self.column0_angle_rad + tau * u / self.width_px as f64,
            (self.v0_z_mm - v / self.px_per_mm) * 1e-3,
        )
    }
}

/// Whether the marker's surface is black at (`angle`, `z`).
pub fn is_black(elements: &[Element], design: &MarkerDesign, angle: f64, z: f64) -> bool {
    match cell_at(angle, z) {
        Cell::Blank => false,
        Cell::Cycled { slot, row, col } => elements[design.cycled.0[slot] as usize].black(row, col),
        Cell::Distinctive {
            unit,
            slot,
            row,
            col,
        } => elements[design.distinctive[unit].0[slot] as usize].black(row, col),
    }
}

pub use crate::error::TextureError;

/// Render the texture of `design` at about `px_per_mm` (the width is rounded to whole pixels
/// and the exact scale recorded), 4×4 sub-samples per pixel.
pub fn render_texture(
    elements: &[Element],
    design: &MarkerDesign,
    px_per_mm: f64,
) -> Result<(GrayImage, TextureMap), TextureError> {
    if !(px_per_mm.is_finite() && (2.0..=200.0).contains(&px_per_mm)) {
        return Err(TextureError::Scale(px_per_mm));
    }
    let circumference_mm = geometry::CIRCUMFERENCE * 1e3;
    let width = (circumference_mm * px_per_mm).round() as u32;
    let scale = width as f64 / circumference_mm;
    let layout_mm = (geometry::Z_MAX - geometry::Z_MIN) * 1e3;
    let height = (layout_mm * scale).ceil() as u32;
    let height_mm = height as f64 / scale;
    let v0_z_mm = geometry::Z_MAX * 1e3 + (height_mm - layout_mm) / 2.0;
    let mut map = TextureMap {
        marker_id: design.id,
        circumference_mm,
        height_mm,
        px_per_mm: scale,
        width_px: width,
        height_px: height,
        column0_angle_rad: COLUMN0_ANGLE,
        u_direction: "x grows with the angle about +z_wm (right-handed); angle = column0_angle_rad + 2π x / width_px".into(),
        v0_z_mm,
        v_direction: "y grows towards −z_wm; z_mm = v0_z_mm − y / px_per_mm".into(),
        pixel_convention: "origin at the top-left corner of the top-left pixel; pixel (i, j) covers [i, i+1) × [j, j+1)".into(),
        corners: Vec::new(),
        pattern_centres: Vec::new(),
    };
    for i in 0..geometry::CORNERS {
        let (u, v) = map.to_image(geometry::corner_angle(i), 0.0);
        map.corners.push(TexturePoint { index: i, u, v });
    }
    for k in 0..geometry::DISTINCTIVE {
        let (u, v) = map.to_image(geometry::corner_angle(4 * k), geometry::DISTINCTIVE_Z);
        map.pattern_centres.push(TexturePoint { index: k, u, v });
    }
    const SUB: u32 = 4;
    let mut img = GrayImage::new(width, height);
    for y in 0..height {
        for x in 0..width {
            let mut white = 0u32;
            for sy in 0..SUB {
                for sx in 0..SUB {
                    let u = x as f64 + (sx as f64 + 0.5) / SUB as f64;
                    let v = y as f64 + (sy as f64 + 0.5) / SUB as f64;
                    let (angle, z) = map.to_surface(u, v);
                    if !is_black(elements, design, angle, z) {
                        white += 1;
                    }
                }
            }
            img.put_pixel(
                x,
                y,
                image::Luma([((white * 255 + SUB * SUB / 2) / (SUB * SUB)) as u8]),
            );
        }
    }
    Ok((img, map))
}
