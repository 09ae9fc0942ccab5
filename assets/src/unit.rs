//! Pattern units: 2×2 arrangements of elements around a centre point, their 8×8 binary
//! templates, and the paper's two criteria (§II.B).
//!
//! Orientation ambiguity: the tracker finds a corner's two edge lines, each only up to
//! direction, so from the edges alone it knows a template's in-image orientation up to
//! quarter turns (C4); it never needs mirror images, since a marker is always seen from
//! outside. It also sees the corner's polarity — whether the top-left/bottom-right diagonal
//! of the X is dark — and a quarter turn flips the polarity of an X-corner. So the tracker
//! assumes: orientation known up to the quarter turns that keep the observed polarity.
//! Criterion (ii) is evaluated over exactly those: the largest correlation of one template
//! with every quarter turn of the other that has the same centre polarity (half turns for
//! units of equal polarity, the two odd quarter turns otherwise).

use crate::element::{CELLS, Element};
use serde::{Deserialize, Serialize};

/// Correlation threshold of criterion (ii) (paper: 0.3).
pub const MAX_CORRELATION: f64 = 0.3;
/// Template side in cells (two elements).
pub const SIDE: usize = 2 * CELLS;

/// A unit `a-b-c-d`: element indices top-left, top-right, bottom-left, bottom-right.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Unit(pub [u8; 4]);

impl Unit {
    /// The cycled partner `b-a-d-c`: the same elements, left and right swapped.
    pub fn swapped(&self) -> Unit {
        let [a, b, c, d] = self.0;
        Unit([b, a, d, c])
    }

    /// The 8×8 template, bit `8·row + col` set for black, row 0 at the top.
    pub fn template(&self, elements: &[Element]) -> Template {
        let mut bits = 0u64;
        for (k, &idx) in self.0.iter().enumerate() {
            let e = elements[idx as usize];
            let (r0, c0) = ((k / 2) * CELLS, (k % 2) * CELLS);
            for r in 0..CELLS {
                for c in 0..CELLS {
                    if e.black(r, c) {
                        bits |= 1 << (SIDE * (r0 + r) + c0 + c);
                    }
                }
            }
        }
        Template(bits)
    }
}

/// An 8×8 binary template.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Template(pub u64);

impl Template {
    /// Whether cell (`row`, `col`) is black.
    pub fn black(&self, row: usize, col: usize) -> bool {
        self.0 >> (SIDE * row + col) & 1 == 1
    }

    /// Rotated a quarter turn clockwise.
    pub fn rotated(&self) -> Template {
        let mut out = 0u64;
        for r in 0..SIDE {
            for c in 0..SIDE {
                if self.black(r, c) {
                    out |= 1 << (SIDE * c + (SIDE - 1 - r));
                }
            }
        }
        Template(out)
    }

    /// The four quarter turns, starting with itself.
    pub fn rotations(&self) -> [Template; 4] {
        let r1 = self.rotated();
        let r2 = r1.rotated();
        [*self, r1, r2, r2.rotated()]
    }

    /// Criterion (i): the number of edge lines meeting at the centre, i.e. colour changes
    /// going round the four cells that touch it.
    pub fn centre_edges(&self) -> u32 {
        let h = SIDE / 2;
        // Around the centre: top-left, top-right, bottom-right, bottom-left.
        let ring = [
            self.black(h - 1, h - 1),
            self.black(h - 1, h),
            self.black(h, h),
            self.black(h, h - 1),
        ];
        (0..4).filter(|&i| ring[i] != ring[(i + 1) % 4]).count() as u32
    }

    /// Whether the cell just above-left of the centre is black (the X-corner's polarity).
    pub fn polarity(&self) -> bool {
        let h = SIDE / 2;
        self.black(h - 1, h - 1)
    }

    /// How far the four edge lines run from the centre: over the two cells nearest the centre
    /// on each of the four half-axes, how many separate different colours (0..=8).
    pub fn edge_strength(&self) -> u32 {
        let h = SIDE / 2;
        let mut n = 0;
        for k in 1..=2 {
            // Up and down the vertical axis, left and right along the horizontal one.
            n += (self.black(h - k, h - 1) != self.black(h - k, h)) as u32;
            n += (self.black(h + k - 1, h - 1) != self.black(h + k - 1, h)) as u32;
            n += (self.black(h - 1, h - k) != self.black(h, h - k)) as u32;
            n += (self.black(h - 1, h + k - 1) != self.black(h, h + k - 1)) as u32;
        }
        n
    }
}

/// Pearson correlation of two binary templates (as 0/1 vectors of 64 cells).
pub fn correlation(x: Template, y: Template) -> f64 {
    let n = (SIDE * SIDE) as f64;
    let kx = x.0.count_ones() as f64;
    let ky = y.0.count_ones() as f64;
    let kxy = (x.0 & y.0).count_ones() as f64;
    let denominator = (kx * (n - kx) * ky * (n - ky)).sqrt();
    if denominator == 0.0 {
        // A uniform template carries no pattern: treat as indistinguishable.
        return 1.0;
    }
    (n * kxy - kx * ky) / denominator
}

/// The largest correlation of `x` with the quarter turns of `y` that the tracker cannot tell
/// from `x`: those with the same centre polarity.
pub fn max_ambiguous_correlation(x: Template, y: Template) -> f64 {
    y.rotations()
        .iter()
        .filter(|r| r.polarity() == x.polarity())
        .map(|r| correlation(x, *r))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Criterion (ii) where the in-image orientation is known (distinctive units, matched at
/// re-projected regions): plain correlation.
pub fn distinguishable_in_place(x: Template, y: Template) -> bool {
    correlation(x, y) < MAX_CORRELATION
}

/// Criterion (ii) where only the edge lines and polarity are known (cycled units): `x` and
/// `y` stay distinguishable in the camera.
pub fn distinguishable(x: Template, y: Template) -> bool {
    max_ambiguous_correlation(x, y) < MAX_CORRELATION
}

/// Correlation a cycled template must stay below with the half turn of another cycled unit's
/// template (second-wave rule, [`distinguishable_along_row`]): at most two of the four
/// quadrants agree, net, so a real corner matches a half-turned stranger at about half the
/// correlation the first-corner search needs (0.7).
pub const MAX_HALF_TURN_CORRELATION: f64 = 0.6;

/// Criterion (ii) for the cycled units added in the second wave, under the orientation rule
/// the tracker resolves when it reads a whole row: the ray search walks only along the
/// circumferential edge line (a quarter-turned reading finds no next corner one element on,
/// so quarter turns never need telling apart by the template), and the half turn is told by
/// the template itself (below [`MAX_HALF_TURN_CORRELATION`]) and, for a row that reads the
/// same both ways up, by the distinctive row, which a half-turned pose looks for on the
/// wrong side of the cycled row. In place, the paper's threshold.
pub fn distinguishable_along_row(x: Template, y: Template) -> bool {
    correlation(x, y) < MAX_CORRELATION
        && correlation(x, y.rotated().rotated()) < MAX_HALF_TURN_CORRELATION
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::element::elements;

    /// The first unit (in index order) with an X-corner at its centre.
    fn valid_unit() -> Unit {
        let e = elements();
        (0..26u8)
            .flat_map(|a| {
                (0..26u8).flat_map(move |b| {
                    (0..26u8).flat_map(move |c| (0..26u8).map(move |d| Unit([a, b, c, d])))
                })
            })
            .find(|u| {
                u.template(&e).centre_edges() == 4 && u.swapped().template(&e).centre_edges() == 4
            })
            .unwrap()
    }

    #[test]
    fn correlation_of_a_template_with_itself_and_its_negative() {
        let e = elements();
        let t = valid_unit().template(&e);
        assert!((correlation(t, t) - 1.0).abs() < 1e-12);
        assert!((correlation(t, Template(!t.0)) + 1.0).abs() < 1e-12);
        // A half turn keeps the polarity, so a unit and its half turn are ambiguous.
        assert!((max_ambiguous_correlation(t, t.rotated().rotated()) - 1.0).abs() < 1e-12);
        assert!(!distinguishable(t, t));
    }

    #[test]
    fn centre_edges_count_colour_changes() {
        let e = elements();
        let u = valid_unit();
        assert_eq!(u.template(&e).centre_edges(), 4);
        // Element 0 (left half black) four times: one straight edge through the centre, i.e.
        // two edge lines, which criterion (i) refuses.
        assert_eq!(e[0].rows()[0], "##..");
        assert_eq!(Unit([0, 0, 0, 0]).template(&e).centre_edges(), 2);
        // Correlations of Walsh units are multiples of 1/4.
        let v = Unit([u.0[0], u.0[1], (u.0[2] + 1) % 26, u.0[3]]).template(&e);
        let c = correlation(u.template(&e), v);
        assert!((c * 4.0 - (c * 4.0).round()).abs() < 1e-12, "{c}");
    }
}
