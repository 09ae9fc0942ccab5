//! The 26 pattern elements: binary 4×4 cells (picture: `assets/elements.png`, written by
//! `ctwin markers elements`).
//!
//! Why these: the elements are thirteen 4×4 Walsh–Hadamard patterns and their negatives.
//! Every one is balanced (8 black cells of 16) and any two different patterns are
//! orthogonal, so the correlation of two units is exactly the mean over the four quadrants of
//! +1 (same element), −1 (negative element) or 0 (different pattern), and a quarter turn maps
//! a Walsh pattern to ± another Walsh pattern. Criterion (ii) then has no borderline cases:
//! two units correlate below 0.3 exactly when, in every orientation compared, at most one
//! quadrant agrees net of the ones that are inverted. The fifteen non-constant patterns are
//! ranked by how far their corners continue along the cell edges (long edge lines make strong
//! X-corners at a unit's centre) and the two weakest are left out (`w31`, `w33`: corner cells
//! that differ from both edge neighbours; ties go to the lower index).

/// Cells per element side.
pub const CELLS: usize = 4;
/// Number of elements.
pub const COUNT: usize = 26;

/// A 4×4 binary cell, bit `4·row + col` set for black (row 0 at the top).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Element(pub u16);

impl Element {
    /// Whether cell (`row`, `col`) is black.
    pub fn black(&self, row: usize, col: usize) -> bool {
        self.0 >> (CELLS * row + col) & 1 == 1
    }

    /// The negative.
    pub fn inverted(&self) -> Self {
        Self(!self.0)
    }

    /// How far the corners continue along the edges: for every corner, the number of its two
    /// edge neighbours of the corner's colour (0..=8).
    pub fn corner_strength(&self) -> u32 {
        let n = CELLS - 1;
        let corners = [
            (0, 0, 0, 1, 1, 0),
            (0, n, 0, n - 1, 1, n),
            (n, 0, n - 1, 0, n, 1),
            (n, n, n, n - 1, n - 1, n),
        ];
        corners
            .iter()
            .map(|&(r, c, r1, c1, r2, c2)| {
                let k = self.black(r, c);
                (self.black(r1, c1) == k) as u32 + (self.black(r2, c2) == k) as u32
            })
            .sum()
    }

    /// The element as text art, rows top to bottom (`#` black).
    pub fn rows(&self) -> [String; CELLS] {
        std::array::from_fn(|r| {
            (0..CELLS)
                .map(|c| if self.black(r, c) { '#' } else { '.' })
                .collect()
        })
    }
}

/// The Walsh–Hadamard pattern `w_ij(r, c) = (−1)^(|r ∧ i| + |c ∧ j|)` on the 4×4 grid, black
/// where +1.
pub fn walsh(i: usize, j: usize) -> Element {
    let mut bits = 0u16;
    for r in 0..CELLS {
        for c in 0..CELLS {
            if ((r & i).count_ones() + (c & j).count_ones()).is_multiple_of(2) {
                bits |= 1 << (CELLS * r + c);
            }
        }
    }
    Element(bits)
}

/// The 26 elements: indices 0–12 are Walsh patterns ordered by corner strength (then by
/// `(i, j)`), 13–25 their negatives in the same order.
pub fn elements() -> [Element; COUNT] {
    let mut patterns: Vec<(u32, usize, usize)> = (0..CELLS)
        .flat_map(|i| (0..CELLS).map(move |j| (i, j)))
        .filter(|&(i, j)| (i, j) != (0, 0))
        .map(|(i, j)| (walsh(i, j).corner_strength(), i, j))
        .collect();
    patterns.sort_by_key(|&(s, i, j)| (std::cmp::Reverse(s), i, j));
    let mut out = [Element(0); COUNT];
    for (k, &(_, i, j)) in patterns.iter().take(COUNT / 2).enumerate() {
        out[k] = walsh(i, j);
        out[k + COUNT / 2] = walsh(i, j).inverted();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn elements_are_balanced_orthogonal_and_distinct() {
        let e = elements();
        let pm = |x: Element, r, c| if x.black(r, c) { 1i32 } else { -1 };
        for i in 0..COUNT {
            assert_eq!(e[i].0.count_ones(), 8, "element {i} is not balanced");
            for j in 0..i {
                let dot: i32 = (0..CELLS)
                    .flat_map(|r| (0..CELLS).map(move |c| (r, c)))
                    .map(|(r, c)| pm(e[i], r, c) * pm(e[j], r, c))
                    .sum();
                let expected = if i == j + COUNT / 2 { -16 } else { 0 };
                assert_eq!(dot, expected, "elements {i} and {j}");
            }
        }
        // The two left out are among the weakest-cornered patterns.
        let weakest_kept = e.iter().map(|x| x.corner_strength()).min().unwrap();
        for (i, j) in [(3, 1), (3, 3)] {
            assert!(!e.contains(&walsh(i, j)));
            assert!(walsh(i, j).corner_strength() <= weakest_kept);
        }
    }
}
