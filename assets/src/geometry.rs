//! Marker geometry (docs/design.md §6, paper §II–III), SI units, in `{wm}`.
//!
//! `{wm}`: origin at the centre of the circle through the 24 marker corners, z along the
//! marker axis towards the distinctive row, x through the corner under the first ('A')
//! distinctive unit. Corner `i` sits at angle `i β` (β = π/12) about z, counted right-handed.
//! Seen from outside with z up, angle grows to the right.
//!
//! Layout along z (e = element side = 2π r / 24 ≈ 1.047 mm): bottom margin e/2, cycled row
//! `[−e, e]` (element row `c d` below the corner circle, `a b` above), gap e/2, distinctive row
//! `[1.5e, 3.5e]` (units centred at z = 2.5e), top margin e/2. Column `k` spans angles
//! `[k β, (k+1) β]`; even columns hold `(b over d)` and odd columns `(a over c)`, so corner
//! `i` is the centre of `a-b-c-d` for even `i` and of `b-a-d-c` for odd `i`. Distinctive unit
//! `k` (A–F) is centred above corner `4k` and spans the two columns around it.

use nalgebra::{Point3, Rotation3, Vector3};

/// Marker cylinder radius (m).
pub const RADIUS: f64 = 4e-3;
/// Number of marker corners.
pub const CORNERS: usize = 24;
/// Number of distinctive units.
pub const DISTINCTIVE: usize = 6;
/// Angle between adjacent corners, β = π/12 (rad).
pub const BETA: f64 = std::f64::consts::PI / 12.0;
/// Element side: one column of the circumference (m).
pub const ELEMENT: f64 = 2.0 * std::f64::consts::PI * RADIUS / CORNERS as f64;
/// Circumference (m).
pub const CIRCUMFERENCE: f64 = 2.0 * std::f64::consts::PI * RADIUS;
/// z of the distinctive units' centres (m).
pub const DISTINCTIVE_Z: f64 = 2.5 * ELEMENT;
/// Lowest z of the marker (bottom margin included) (m).
pub const Z_MIN: f64 = -1.5 * ELEMENT;
/// Highest z of the marker (top margin included) (m).
pub const Z_MAX: f64 = 4.0 * ELEMENT;

/// Angle of corner `i` about `z_wm` (rad).
pub fn corner_angle(i: usize) -> f64 {
    i as f64 * BETA
}

/// The 24 marker corners in `{wm}` (m): `(r cos iβ, r sin iβ, 0)`.
pub fn corner_positions() -> [Point3<f64>; CORNERS] {
    std::array::from_fn(|i| {
        let a = corner_angle(i);
        Point3::new(RADIUS * a.cos(), RADIUS * a.sin(), 0.0)
    })
}

/// The six distinctive unit centres in `{wm}` (m), A first: above corners 0, 4, …, 20.
pub fn distinctive_centres() -> [Point3<f64>; DISTINCTIVE] {
    std::array::from_fn(|k| {
        let a = corner_angle(4 * k);
        Point3::new(RADIUS * a.cos(), RADIUS * a.sin(), DISTINCTIVE_Z)
    })
}

/// Outward surface normal at angle `angle`.
pub fn normal(angle: f64) -> Vector3<f64> {
    Vector3::new(angle.cos(), angle.sin(), 0.0)
}

/// `wm_R_wm0` for the intermediate frame whose x axis points at corner `i` (paper §III.B):
/// `{wm0}` is `{wm}` turned about z by `i β`.
pub fn wm_r_wm0(i: usize) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), corner_angle(i))
}

/// Which cell of the marker a surface point falls in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    /// White margin or gap.
    Blank,
    /// Cycled row: element slot (`0..4` = a, b, c, d) and the cell inside it.
    Cycled {
        /// Slot in the unit (0 a, 1 b, 2 c, 3 d).
        slot: usize,
        /// Cell row inside the element (0 at the top).
        row: usize,
        /// Cell column inside the element (0 at the left).
        col: usize,
    },
    /// Distinctive row: unit `k` (A–F), element slot and cell.
    Distinctive {
        /// Which distinctive unit.
        unit: usize,
        /// Slot in the unit.
        slot: usize,
        /// Cell row.
        row: usize,
        /// Cell column.
        col: usize,
    },
}

/// The cell at surface point (`angle` rad about z from x_wm, `z` m).
pub fn cell_at(angle: f64, z: f64) -> Cell {
    use crate::element::CELLS;
    let tau = 2.0 * std::f64::consts::PI;
    let a = angle.rem_euclid(tau);
    let column_f = a / BETA;
    let column = (column_f.floor() as usize).min(CORNERS - 1);
    let col_in = (((column_f - column as f64) * CELLS as f64).floor() as usize).min(CELLS - 1);
    let cell_row =
        |top: f64| (((top - z) / ELEMENT * CELLS as f64).floor() as usize).min(CELLS - 1);
    if (-ELEMENT..ELEMENT).contains(&z) {
        let upper = z >= 0.0;
        let odd = column % 2 == 1;
        // Odd columns hold (a over c), even columns (b over d).
        let slot = match (upper, odd) {
            (true, true) => 0,
            (true, false) => 1,
            (false, true) => 2,
            (false, false) => 3,
        };
        let top = if upper { ELEMENT } else { 0.0 };
        return Cell::Cycled {
            slot,
            row: cell_row(top),
            col: col_in,
        };
    }
    let bottom = DISTINCTIVE_Z - ELEMENT;
    if (bottom..DISTINCTIVE_Z + ELEMENT).contains(&z) {
        // Unit k spans columns 4k−1 (left half) and 4k (right half).
        let k = ((column + 1) / 4) % DISTINCTIVE;
        let left = (column + 1).is_multiple_of(4);
        let right = column.is_multiple_of(4);
        if left || right {
            let upper = z >= DISTINCTIVE_Z;
            let slot = match (upper, left) {
                (true, true) => 0,
                (true, false) => 1,
                (false, true) => 2,
                (false, false) => 3,
            };
            let top = if upper {
                DISTINCTIVE_Z + ELEMENT
            } else {
                DISTINCTIVE_Z
            };
            return Cell::Distinctive {
                unit: k,
                slot,
                row: cell_row(top),
                col: col_in,
            };
        }
    }
    Cell::Blank
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_lie_on_the_4_mm_circle_at_15_degree_steps() {
        let c = corner_positions();
        for (i, p) in c.iter().enumerate() {
            assert!((p.coords.norm() - 4e-3).abs() < 1e-15);
            assert_eq!(p.z, 0.0);
            let next = c[(i + 1) % CORNERS];
            let angle = p.coords.angle(&next.coords);
            assert!((angle - 15f64.to_radians()).abs() < 1e-12);
        }
        assert!((c[0] - Point3::new(4e-3, 0.0, 0.0)).norm() < 1e-18);
        assert!((ELEMENT - 1.0472e-3).abs() < 1e-7);
        let d = distinctive_centres();
        assert!((d[1].coords.xy().angle(&c[4].coords.xy())).abs() < 1e-12);
    }

    #[test]
    fn corners_sit_between_the_right_element_slots() {
        let e = BETA * 0.01;
        let up = ELEMENT * 0.1;
        // Corner 0 (even): a-b over c-d around it.
        let slot = |angle, z| match cell_at(angle, z) {
            Cell::Cycled { slot, .. } => slot,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            [slot(-e, up), slot(e, up), slot(-e, -up), slot(e, -up)],
            [0, 1, 2, 3]
        );
        // Corner 1 (odd): b-a over d-c.
        let a1 = BETA;
        assert_eq!(
            [
                slot(a1 - e, up),
                slot(a1 + e, up),
                slot(a1 - e, -up),
                slot(a1 + e, -up)
            ],
            [1, 0, 3, 2]
        );
        // Distinctive unit B straddles corner 4.
        match cell_at(4.0 * BETA - e, DISTINCTIVE_Z + up) {
            Cell::Distinctive { unit, slot, .. } => assert_eq!((unit, slot), (1, 0)),
            other => panic!("{other:?}"),
        }
        assert_eq!(cell_at(2.0 * BETA, DISTINCTIVE_Z), Cell::Blank);
        assert_eq!(cell_at(0.3, 1.2 * ELEMENT), Cell::Blank);
    }
}
