//! Deterministic greedy selection of cycled and distinctive units (paper §II.C).
//!
//! As in the paper the two sets are selected separately, each against the orientations the
//! tracker cannot tell apart when it matches that kind of unit:
//!
//! - **cycled units** are matched in the first-corner search, where only the corner's edge
//!   lines and polarity are known, so both arrangements `a-b-c-d` and `b-a-d-c` of every
//!   cycled unit must meet both criteria, against each other and against both arrangements of
//!   every other cycled unit, over the polarity-preserving quarter turns
//!   ([`distinguishable`]). Candidates (criterion (i) in both arrangements) are taken
//!   greedily by centre edge strength, ties by a fixed hash with seed [`CYCLED_SEED`] (the best
//!   of seeds 0..200, picked once);
//! - **distinctive units** are matched only at regions re-projected from the marker pose
//!   (paper §III.B), where their in-image orientation is known, so they are compared in that
//!   orientation alone ([`distinguishable_in_place`]). Taken first: the codewords
//!   `(x, y, x+y, x+2y) mod 13` of a Reed–Solomon-like [4, 2, 3] code over the thirteen Walsh
//!   patterns, signs set by criterion (i) — any two share at most one pattern, so they
//!   correlate at most 0.25 — then any further unit that passes, by edge strength.
//!
//! A distinctive unit is never taken for a marker corner: the tracker confirms a corner by
//! finding its neighbours along the cycled row.

use crate::element::Element;
use crate::unit::{Template, Unit, distinguishable, distinguishable_in_place};

/// Tie-break seed of the cycled pool.
pub const CYCLED_SEED: u64 = 11;

/// The result of a selection.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Selection {
    /// Cycled units, in selection order.
    pub cycled: Vec<Unit>,
    /// Distinctive units, in selection order.
    pub distinctive: Vec<Unit>,
}

impl Selection {
    /// Markers that can be made: one cycled unit and a group of six distinctive units.
    pub fn marker_count(&self) -> usize {
        self.cycled.len() * (self.distinctive.len() / 6)
    }
}

/// A fixed 64-bit mix of a unit and a seed (SplitMix64 finaliser).
pub fn mix(u: &Unit, seed: u64) -> u64 {
    let packed = u64::from_le_bytes([u.0[0], u.0[1], u.0[2], u.0[3], 0, 0, 0, 0]);
    let mut z =
        (packed ^ seed.wrapping_mul(0xD6E8_FEB8_6659_FD93)).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Every unit meeting criterion (i), strongest centre first, ties by `mix(unit, seed)`.
pub fn candidates(elements: &[Element], seed: u64) -> Vec<(Unit, Template)> {
    let n = elements.len() as u8;
    let mut out = Vec::new();
    for a in 0..n {
        for b in 0..n {
            for c in 0..n {
                for d in 0..n {
                    let unit = Unit([a, b, c, d]);
                    let t = unit.template(elements);
                    if t.centre_edges() >= 4 {
                        out.push((unit, t));
                    }
                }
            }
        }
    }
    out.sort_by_key(|(u, t)| (std::cmp::Reverse(t.edge_strength()), mix(u, seed), *u));
    out
}

/// Templates accepted so far, with their quarter turns.
#[derive(Default)]
struct Pool {
    accepted: Vec<Template>,
}

impl Pool {
    fn admits(&self, t: Template) -> bool {
        self.accepted.iter().all(|a| distinguishable(t, *a))
    }
}

/// Greedy cycled units: both arrangements must be distinguishable from each other and from
/// everything accepted.
pub fn select_cycled(elements: &[Element]) -> Vec<Unit> {
    let mut pool = Pool::default();
    let mut out = Vec::new();
    for (unit, t) in candidates(elements, CYCLED_SEED) {
        let partner = unit.swapped().template(elements);
        if partner.centre_edges() >= 4
            && distinguishable(t, partner)
            && pool.admits(t)
            && pool.admits(partner)
        {
            pool.accepted.push(t);
            pool.accepted.push(partner);
            out.push(unit);
        }
    }
    out
}

/// Whether the Walsh pattern indices of a unit form a codeword `(x, y, x+y, x+2y) mod 13`.
pub fn is_codeword(unit: &Unit) -> bool {
    let half = (crate::element::COUNT / 2) as u8;
    let p = unit.0.map(|i| i % half);
    (p[0] + p[1]) % half == p[2] && (p[0] + 2 * p[1]) % half == p[3]
}

/// Distinctive units: codewords first, then whatever else passes.
pub fn select_distinctive(elements: &[Element]) -> Vec<Unit> {
    let mut ordered = candidates(elements, 0);
    ordered.sort_by_key(|(u, t)| (!is_codeword(u), std::cmp::Reverse(t.edge_strength()), *u));
    let mut accepted: Vec<Template> = Vec::new();
    let mut out = Vec::new();
    for (unit, t) in ordered {
        if accepted.iter().all(|a| distinguishable_in_place(t, *a)) {
            accepted.push(t);
            out.push(unit);
        }
    }
    out
}

/// Both selections.
pub fn select(elements: &[Element]) -> Selection {
    Selection {
        cycled: select_cycled(elements),
        distinctive: select_distinctive(elements),
    }
}
