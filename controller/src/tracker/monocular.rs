//! Monocular detection of the paper's §III.A–B in one lens: corner candidates in descending
//! likelihood, the first marker corner by template matching, the ray search both ways, then
//! IPPE and the distinctive units for roll and identity.

use super::corner_likelihood::{self, CornerMaps};
use super::distinctive::{self, CornerRow, Identified, identify};
use super::grey::{GreyImage, Rect};
use super::memory::LensPrior;
use super::ray_search::ray_search;
use super::template_match::{EDGE_WINDOWS, match_first_corner};
use super::{LossReason, Tracker};
use nalgebra::Vector2;

impl Tracker {
    /// Find the markers `wanted` (indices) in one lens within `maps`, and how far the search
    /// got for those it did not find.
    pub(super) fn detect(
        &self,
        image: &GreyImage,
        lens: usize,
        maps: &CornerMaps,
        wanted: &[usize],
        prior: &LensPrior,
    ) -> (Vec<(usize, Identified)>, LossReason) {
        let mut furthest = LossReason::FirstCornerNotFound;
        let camera = self.camera(lens);
        let scale_hint = prior.element_px;
        let mut wanted: Vec<usize> = wanted.to_vec();
        let mut found = Vec::new();
        let mut consumed: Vec<Rect> = Vec::new();
        // Candidates in descending likelihood (paper §III.A), those within a fifth of an
        // element of a corner of the last frame's row first: after the first frame the
        // first candidate tried is nearly always a marker corner.
        let mut candidates = maps.candidates(&maps.rect);
        if let Some(e) = scale_hint {
            let near = |c: &corner_likelihood::Candidate| {
                let p = Vector2::new(c.x as f64, c.y as f64);
                prior.corners.iter().any(|q| (q - p).norm() < 0.2 * e)
            };
            candidates.sort_by_key(|c| !near(c));
        }
        // Then, only for what is still wanted, every local maximum (a far marker's corners lose
        // their 9×9 cells to its elements' own junctions) with the far marker's edge window
        // too (the cells' candidates with that window alone), on a budget of its own.
        let coarse = candidates.len();
        // The distinct cycled units among the markers still wanted, and their template pairs
        // (kept until a marker is found: with a whole catalog deployed, thousands are wanted).
        let unit_pairs = |wanted: &[usize]| {
            let mut units: Vec<[u8; 4]> = Vec::new();
            let mut pairs = Vec::new();
            for &m in wanted {
                if !units.contains(&self.templates[m].cycled_unit) {
                    units.push(self.templates[m].cycled_unit);
                    pairs.push(self.templates[m].cycled);
                }
            }
            (units, pairs)
        };
        let (mut units, mut pairs) = unit_pairs(&wanted);
        let mut in_coarse = std::collections::HashSet::new();
        for fine in [false, true] {
            if fine {
                if wanted.is_empty() {
                    break;
                }
                in_coarse = candidates.iter().map(|c| (c.x, c.y)).collect();
                candidates.extend(maps.local_maxima(&maps.rect));
            }
            let mut tried = 0;
            for n in if fine { coarse } else { 0 }..candidates.len() {
                let cand = &candidates[n];
                if wanted.is_empty() || tried >= self.config.max_first_candidates {
                    break;
                }
                // Candidates on rows already read do not count against the budget.
                if consumed
                    .iter()
                    .any(|r| r.contains(cand.x as f64, cand.y as f64))
                {
                    continue;
                }
                tried += 1;
                let windows = if n < coarse {
                    &EDGE_WINDOWS[..1]
                } else if in_coarse.contains(&(cand.x, cand.y)) {
                    &EDGE_WINDOWS[1..]
                } else {
                    &EDGE_WINDOWS[..]
                };
                let hypotheses = match_first_corner(image, maps, cand, &pairs, scale_hint, windows);
                // Each reading of the corner in turn, best first, until one reads as a
                // marker's row (see `match_first_corner`).
                let mut read: Option<Identified> = None;
                for first in hypotheses {
                    let templates = pairs[first.unit];
                    let forward =
                        ray_search(image, maps, &first.corner, first.parity, &templates, 1);
                    let backward =
                        ray_search(image, maps, &first.corner, first.parity, &templates, -1);
                    let count = 1 + forward.len() + backward.len();
                    if count < self.config.min_corners {
                        furthest = furthest.max(LossReason::RaySearchShort);
                        continue;
                    }
                    let mut indices = Vec::with_capacity(count);
                    let mut pixels = Vec::with_capacity(count);
                    for (j, c) in backward.iter().enumerate().rev() {
                        indices.push(-(j as i32) - 1);
                        pixels.push(c.pixel);
                    }
                    indices.push(0);
                    pixels.push(first.corner.pixel);
                    for (j, c) in forward.iter().enumerate() {
                        indices.push(j as i32 + 1);
                        pixels.push(c.pixel);
                    }
                    let row = CornerRow {
                        indices,
                        pixels,
                        parity: first.parity,
                    };
                    let candidates: Vec<usize> = wanted
                        .iter()
                        .copied()
                        .filter(|&m| self.templates[m].cycled_unit == units[first.unit])
                        .collect();
                    let spacing = row
                        .pixels
                        .windows(2)
                        .map(|w| (w[1] - w[0]).norm())
                        .sum::<f64>()
                        / (row.pixels.len() - 1) as f64;
                    let (mut lo, mut hi) = (row.pixels[0], row.pixels[0]);
                    for p in &row.pixels {
                        lo = lo.inf(p);
                        hi = hi.sup(p);
                    }
                    let around_row = Rect {
                        x0: (lo.x - 0.5 * spacing) as i32,
                        y0: (lo.y - 0.5 * spacing) as i32,
                        x1: (hi.x + 0.5 * spacing) as i32 + 1,
                        y1: (hi.y + 0.5 * spacing) as i32 + 1,
                    };
                    // Deployed markers with this cycled unit that are not looked for: a row of theirs
                    // is recognised as theirs rather than misread as a wanted one.
                    let others: Vec<usize> = (0..self.templates.len())
                        .filter(|m| {
                            !candidates.contains(m)
                                && self.templates[*m].cycled_unit == units[first.unit]
                        })
                        .collect();
                    let identified = match identify(
                        image,
                        camera,
                        &row,
                        &self.templates,
                        &candidates,
                        &others,
                    ) {
                        Ok(i) => i,
                        Err(distinctive::IdentifyError::OtherMarker(_)) => {
                            // Another marker's row: none of its corners need trying again.
                            consumed.push(around_row);
                            break;
                        }
                        Err(_) => {
                            furthest = furthest.max(LossReason::IdentityFailed);
                            continue;
                        }
                    };
                    consumed.push(Rect {
                        x0: (lo.x - 2.0 * spacing) as i32,
                        y0: (lo.y - 4.0 * spacing) as i32,
                        x1: (hi.x + 2.0 * spacing) as i32,
                        y1: (hi.y + 4.0 * spacing) as i32,
                    });
                    read = Some(identified);
                    break;
                }
                if let Some(identified) = read {
                    let m = identified.marker;
                    wanted.retain(|&w| w != m);
                    (units, pairs) = unit_pairs(&wanted);
                    found.push((m, identified));
                }
            }
        }
        (found, furthest)
    }
}
