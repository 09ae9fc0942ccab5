//! Template patches of units as the tracker matches them: grey levels sampled at a requested
//! scale and orientation, so the tracker never re-derives marker geometry.

use crate::element::{CELLS, Element};
use crate::unit::Unit;

/// A square grey patch, row-major, 0 black … 1 white, `NaN` outside the unit.
#[derive(Clone, Debug, PartialEq)]
pub struct Patch {
    /// Side (px).
    pub size: usize,
    /// Samples.
    pub data: Vec<f32>,
}

/// Sample `unit` into a `size`×`size` patch centred on the unit's centre, with elements
/// `px_per_element` pixels wide, rotated by `angle` (rad): the unit's rightward axis appears
/// along image direction `(cos a, sin a)` and its downward axis along `(−sin a, cos a)` (image
/// x right, y down). Each pixel averages 4×4 sub-samples; a pixel with any sub-sample outside
/// the unit is `NaN`.
pub fn unit_patch(
    elements: &[Element],
    unit: &Unit,
    px_per_element: f64,
    angle: f64,
    size: usize,
) -> Patch {
    let (s, c) = angle.sin_cos();
    let half = size as f64 / 2.0;
    let mut data = Vec::with_capacity(size * size);
    const SUB: usize = 4;
    for y in 0..size {
        for x in 0..size {
            let mut sum = 0.0;
            let mut outside = false;
            for sy in 0..SUB {
                for sx in 0..SUB {
                    let dx = x as f64 + (sx as f64 + 0.5) / SUB as f64 - half;
                    let dy = y as f64 + (sy as f64 + 0.5) / SUB as f64 - half;
                    // Unit coordinates in elements, origin at the centre.
                    let u = (c * dx + s * dy) / px_per_element;
                    let v = (-s * dx + c * dy) / px_per_element;
                    if !(-1.0..1.0).contains(&u) || !(-1.0..1.0).contains(&v) {
                        outside = true;
                        continue;
                    }
                    let col = ((u + 1.0) * CELLS as f64).floor() as usize;
                    let row = ((v + 1.0) * CELLS as f64).floor() as usize;
                    let slot = 2 * (row / CELLS) + col / CELLS;
                    let e = elements[unit.0[slot] as usize];
                    if !e.black(row % CELLS, col % CELLS) {
                        sum += 1.0;
                    }
                }
            }
            data.push(if outside {
                f32::NAN
            } else {
                (sum / (SUB * SUB) as f64) as f32
            });
        }
    }
    Patch { size, data }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::element::elements;

    #[test]
    fn patch_reproduces_the_template_and_turns_with_the_angle() {
        let e = elements();
        let unit = Unit([0, 5, 9, 14]);
        let t = unit.template(&e);
        // 16 px per element: 4 px per cell, cell centres at 2 + 4k.
        let p = unit_patch(&e, &unit, 16.0, 0.0, 32);
        for r in 0..8 {
            for c in 0..8 {
                let value = p.data[(4 * r + 2) * 32 + 4 * c + 2];
                assert_eq!(value, if t.black(r, c) { 0.0 } else { 1.0 }, "cell {r} {c}");
            }
        }
        // A quarter turn clockwise equals the rotated template.
        let q = unit_patch(&e, &unit, 16.0, std::f64::consts::FRAC_PI_2, 32);
        let tr = t.rotated();
        for r in 0..8 {
            for c in 0..8 {
                let value = q.data[(4 * r + 2) * 32 + 4 * c + 2];
                assert_eq!(value, if tr.black(r, c) { 0.0 } else { 1.0 });
            }
        }
        // Beyond the unit: NaN.
        let wide = unit_patch(&e, &unit, 8.0, 0.0, 32);
        assert!(wide.data[0].is_nan());
    }
}
