//! Deterministic selection of cycled and distinctive units (paper §II.C).
//!
//! As in the paper the two sets are selected separately, each against the orientations the
//! tracker cannot tell apart when it matches that kind of unit:
//!
//! - **cycled units** are read as a row: the first corner's template picks a unit, the ray
//!   search walks along the row, and the distinctive row names the marker. They were chosen
//!   in two waves, the first kept as it was so that every marker id it gave still names the
//!   same marker:
//!   - *first wave* ([`select_first_wave`], 27 units, of which the first
//!     [`KEPT_FIRST_WAVE`] are kept): both arrangements `a-b-c-d` and
//!     `b-a-d-c` of every unit meet both criteria against each other and against both
//!     arrangements of every other unit over the polarity-preserving quarter turns
//!     ([`distinguishable`]), the rule for a first-corner search that knows only the corner's
//!     edge lines and polarity; greedy by centre edge strength, ties by a fixed hash with seed
//!     [`CYCLED_SEED`] (the best of seeds 0..200, picked once);
//!   - *second wave* ([`select_second_wave`]): further units under the rule the tracker
//!     resolves once a row is read ([`distinguishable_along_row`]: in place below 0.3, the
//!     paper's criterion; half a turn apart below 0.6; quarter turns are told by the row
//!     itself), against every unit already taken, as many as an iterated local search finds
//!     ([`independent_set`](crate::independent_set)): a greedy pass stops far short of it;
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
use crate::independent_set::{ConflictGraph, large_independent_set};
use crate::unit::{
    Template, Unit, distinguishable, distinguishable_along_row, distinguishable_in_place,
};

/// Tie-break seed of the cycled pool.
pub const CYCLED_SEED: u64 = 11;
/// Cycled units in the catalog's default set (paper Fig. 10(c): three).
pub const DEFAULT_CYCLED: usize = 3;
/// First-wave units kept: the default set's ([`DEFAULT_CYCLED`]), so the default
/// markers, and every scenario and recording that names them, are unchanged. Keeping all 27
/// would leave room for 39 more (66 in all); keeping 3, for 70 (73).
pub const KEPT_FIRST_WAVE: usize = DEFAULT_CYCLED;
/// Perturbations of the second wave's local search.
pub const SECOND_WAVE_ITERATIONS: usize = 30_000;
/// Seed of the second wave's local search.
pub const SECOND_WAVE_SEED: u64 = 1;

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

/// First-wave cycled units, greedy: both arrangements must be distinguishable from each other
/// and from everything accepted over the polarity-preserving quarter turns.
pub fn select_first_wave(elements: &[Element]) -> Vec<Unit> {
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

/// Whether cycled units `u` and `v` may both be taken under the second-wave rule: every
/// arrangement of one distinguishable along a row from every arrangement of the other, both
/// ways round.
pub fn cycled_along_row(u: &Unit, v: &Unit, elements: &[Element]) -> bool {
    let (a, b) = (arrangements(u, elements), arrangements(v, elements));
    a.iter().all(|x| {
        b.iter()
            .all(|y| distinguishable_along_row(*x, *y) && distinguishable_along_row(*y, *x))
    })
}

fn arrangements(u: &Unit, elements: &[Element]) -> [Template; 2] {
    [u.template(elements), u.swapped().template(elements)]
}

/// Second-wave cycled units beyond `taken`: candidates whose two arrangements meet criterion
/// (i) and differ in place, one of each pair `u` / `u.swapped()` (the same row, one corner
/// on), none conflicting with `taken`; the largest set the local search finds, in candidate
/// order (strongest centre first).
pub fn select_second_wave(elements: &[Element], taken: &[Unit]) -> Vec<Unit> {
    let mut seen = std::collections::HashSet::new();
    let pool: Vec<Unit> = candidates(elements, CYCLED_SEED)
        .into_iter()
        .map(|(u, _)| u)
        .filter(|u| {
            let [t, partner] = arrangements(u, elements);
            partner.centre_edges() >= 4
                && distinguishable_in_place(t, partner)
                && distinguishable_in_place(partner, t)
                && seen.insert(*u.min(&u.swapped()))
                && taken.iter().all(|v| cycled_along_row(u, v, elements))
        })
        .collect();
    let templates: Vec<[Template; 2]> = pool.iter().map(|u| arrangements(u, elements)).collect();
    let graph = ConflictGraph::new(pool.len(), |i, j| {
        !templates[i].iter().all(|x| {
            templates[j]
                .iter()
                .all(|y| distinguishable_along_row(*x, *y) && distinguishable_along_row(*y, *x))
        })
    });
    let order: Vec<usize> = (0..pool.len()).collect();
    large_independent_set(&graph, &order, SECOND_WAVE_ITERATIONS, SECOND_WAVE_SEED)
        .into_iter()
        .map(|i| pool[i])
        .collect()
}

/// Cycled units: the kept first-wave units, then the second wave.
pub fn select_cycled(elements: &[Element]) -> Vec<Unit> {
    let mut out = select_first_wave(elements);
    out.truncate(KEPT_FIRST_WAVE);
    let second = select_second_wave(elements, &out);
    out.extend(second);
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
