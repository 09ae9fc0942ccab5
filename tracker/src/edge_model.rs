//! The marker's print as edges: every boundary between a black and a white cell of a design,
//! in `{wm}`, for the polish of [`edge_align`](super::edge_align) to measure, and the parts of
//! it a reading needs before the marker is known (the cycled band, the band near a row).

use ctwin_assets::catalog::MarkerDesign;
use ctwin_assets::element::{CELLS, Element};
use ctwin_assets::geometry::{BETA, CORNERS, ELEMENT, RADIUS, Z_MAX, Z_MIN};
use ctwin_assets::texture::is_black;
use nalgebra::Point3;

/// One boundary between a black and a white cell: its midpoint and the centres of the cells on
/// either side, in `{wm}`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct ModelEdge {
    pub(super) mid: Point3<f64>,
    pub(super) dark: Point3<f64>,
    pub(super) light: Point3<f64>,
}

/// Every black/white cell boundary of one marker design inside the band (the band's own top and
/// bottom are left out: what lies beyond them is the instrument, not the print).
#[derive(Clone, Debug, PartialEq)]
pub struct EdgeModel {
    pub(super) edges: Vec<ModelEdge>,
}

fn surface(angle: f64, z: f64) -> Point3<f64> {
    Point3::new(RADIUS * angle.cos(), RADIUS * angle.sin(), z)
}

impl EdgeModel {
    /// The edges of `design`.
    pub fn new(design: &MarkerDesign, elements: &[Element]) -> Self {
        let columns = CORNERS * CELLS;
        let rows = ((Z_MAX - Z_MIN) / ELEMENT * CELLS as f64).round() as usize;
        let (da, dz) = (BETA / CELLS as f64, ELEMENT / CELLS as f64);
        // Cell (c, r): angle (c + ½) da, z = Z_MIN + (r + ½) dz.
        let centre = |c: usize, r: usize| ((c as f64 + 0.5) * da, Z_MIN + (r as f64 + 0.5) * dz);
        let black = |c: usize, r: usize| -> bool {
            let (a, z) = centre(c, r);
            is_black(elements, design, a, z)
        };
        let mut edges = Vec::new();
        let mut push = |a: (usize, usize), b: (usize, usize), mid: Point3<f64>| {
            let (ba, bb) = (black(a.0, a.1), black(b.0, b.1));
            if ba == bb {
                return;
            }
            let at = |(c, r): (usize, usize)| {
                let (ang, z) = centre(c, r);
                surface(ang, z)
            };
            let (dark, light) = if ba { (at(a), at(b)) } else { (at(b), at(a)) };
            edges.push(ModelEdge { mid, dark, light });
        };
        for r in 0..rows {
            for c in 0..columns {
                let (_, z) = centre(c, r);
                // Towards increasing angle (the column boundary at (c + 1) da).
                push(
                    (c, r),
                    ((c + 1) % columns, r),
                    surface((c + 1) as f64 * da, z),
                );
                // Towards increasing z.
                if r + 1 < rows {
                    let (a, _) = centre(c, r);
                    push((c, r), (c, r + 1), surface(a, Z_MIN + (r + 1) as f64 * dz));
                }
            }
        }
        Self { edges }
    }

    /// Only the edges of the cycled rows (|z| ≤ one element, with the blank margins' borders):
    /// those every marker of one cycled unit shares, repeating every two corners, so that a
    /// pose can be polished on them before the marker is known.
    pub fn cycled_band(&self) -> Self {
        Self {
            edges: self
                .edges
                .iter()
                .filter(|e| e.mid.z.abs() <= ELEMENT * (1.0 + 1e-9))
                .copied()
                .collect(),
        }
    }

    /// Only the edges whose midpoints lie between angles `from` and `to` about `z_wm` (rad,
    /// `from` < `to`, taken round the circle): the part of the band near a short row, on
    /// which a coarse start is polished before the whole band is.
    pub fn between_angles(&self, from: f64, to: f64) -> Self {
        let tau = std::f64::consts::TAU;
        Self {
            edges: self
                .edges
                .iter()
                .filter(|e| (e.mid.y.atan2(e.mid.x) - from).rem_euclid(tau) <= to - from)
                .copied()
                .collect(),
        }
    }

    /// Number of edges.
    pub fn len(&self) -> usize {
        self.edges.len()
    }

    /// Whether the design has no edge at all.
    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctwin_assets::catalog::Catalog;
    use ctwin_assets::element::elements;
    use nalgebra::Vector3;

    #[test]
    fn a_design_has_edges_in_both_directions_and_none_on_the_band_limits() {
        let catalog = Catalog::committed().unwrap();
        let design = catalog.marker(3).unwrap();
        let model = EdgeModel::new(&design, &elements());
        assert!(model.len() > 500, "{} edges", model.len());
        assert!(
            model
                .edges
                .iter()
                .all(|e| e.mid.z > Z_MIN + 1e-9 && e.mid.z < Z_MAX - 1e-9)
        );
        // Each edge's two cells straddle its midpoint.
        for e in &model.edges {
            let d = (e.dark - e.mid).norm() + (e.light - e.mid).norm();
            assert!(d < 1.01 * ELEMENT / CELLS as f64 * 1.0 + 1e-9, "{d}");
        }
    }

    #[test]
    fn the_cycled_band_is_shared_by_a_cycled_unit_and_repeats_every_two_corners() {
        let catalog = Catalog::committed().unwrap();
        let e = elements();
        // Markers 3 and 4 share their cycled unit, not their distinctive units.
        let (a, b) = (catalog.marker(3).unwrap(), catalog.marker(4).unwrap());
        assert_eq!(a.cycled, b.cycled);
        let (full, band) = (EdgeModel::new(&a, &e), EdgeModel::new(&a, &e).cycled_band());
        assert!(
            band.len() > 200 && band.len() < full.len(),
            "{} of {}",
            band.len(),
            full.len()
        );
        assert!(
            band.edges
                .iter()
                .all(|m| m.mid.z.abs() <= ELEMENT * 1.000001)
        );
        assert_eq!(band, EdgeModel::new(&b, &e).cycled_band());
        assert_ne!(full, EdgeModel::new(&b, &e));
        // Turned by two corner spacings, every edge lands on one of the band's with the same
        // polarity; by one, most do not.
        let lands = |turn: f64| {
            let r = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), turn);
            band.edges
                .iter()
                .filter(|m| {
                    let (mid, dark) = (r * m.mid, r * m.dark);
                    band.edges
                        .iter()
                        .any(|o| (o.mid - mid).norm() < 1e-9 && (o.dark - dark).norm() < 1e-9)
                })
                .count()
        };
        assert_eq!(lands(2.0 * BETA), band.len());
        assert!(lands(BETA) < band.len() * 3 / 4, "{}", lands(BETA));
    }
}
