//! Monocular detection of the paper's §III.A–B in one lens: corner candidates in descending
//! likelihood, the first marker corner by template matching, the ray search both ways, then
//! IPPE and the distinctive units for roll and identity.

use super::band_reading::{BandReadings, identify_from_starts};
use super::corner_frame::corner_frame_poses;
use super::corner_likelihood::{Candidate, CornerMaps};
use super::distinctive::{self, CornerRow, Identified, identify};
use super::memory::LensPrior;
use super::ray_search::ray_search;
use super::template_match::{
    EDGE_WINDOWS, FirstMatch, MarkerTemplates, UnitScorers, match_first_corner,
};
use super::{LossReason, Tracker};
use ctwin_assets::unit::Template;
use ctwin_geometry::camera::CameraModel;
use ctwin_geometry::grey::{GreyImage, Rect};
use nalgebra::Vector2;
use std::collections::HashSet;

/// The distinct cycled units among the markers still wanted, and their template pairs (kept
/// until a marker is found: with a whole catalog deployed, thousands are wanted).
struct WantedUnits {
    units: Vec<[u8; 4]>,
    pairs: Vec<[Template; 2]>,
    scorers: UnitScorers,
}

impl WantedUnits {
    fn of(templates: &[MarkerTemplates], wanted: &[usize]) -> Self {
        let mut units: Vec<[u8; 4]> = Vec::new();
        let mut pairs = Vec::new();
        for &m in wanted {
            if !units.contains(&templates[m].cycled_unit) {
                units.push(templates[m].cycled_unit);
                pairs.push(templates[m].cycled);
            }
        }
        let scorers = UnitScorers::new(&pairs);
        Self {
            units,
            pairs,
            scorers,
        }
    }
}

/// One lens's search in progress: what is still wanted, what was found, and where rows were
/// already read.
struct LensSearch {
    /// Marker indices still looked for.
    wanted: Vec<usize>,
    wanted_units: WantedUnits,
    found: Vec<(usize, Identified)>,
    /// Regions of rows already read: corners inside them are not tried again.
    consumed: Vec<Rect>,
    /// How far the search got for the markers it did not find.
    furthest: LossReason,
    /// Rows it may still read on the cycled band's edges.
    band_readings_left: usize,
}

/// How the reading of one row went.
enum RowReading {
    /// A wanted marker, and the region its row covers.
    Marker(Identified, Rect),
    /// Another deployed marker's row, and the region round it.
    OtherMarker(Rect),
    /// No identity.
    Failed,
}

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
        let camera = self.camera(lens);
        let mut search = LensSearch {
            wanted: wanted.to_vec(),
            wanted_units: WantedUnits::of(&self.templates, wanted),
            found: Vec::new(),
            consumed: Vec::new(),
            furthest: LossReason::FirstCornerNotFound,
            band_readings_left: self.config.max_band_readings,
        };
        let mut corners = first_corner_candidates(maps, prior);
        // Then, only for what is still wanted, every local maximum (a far marker's corners lose
        // their 9×9 cells to its elements' own junctions) with the far marker's edge window
        // too (the cells' candidates with that window alone), on a budget of its own.
        let coarse = corners.len();
        let mut in_coarse = HashSet::new();
        for fine in [false, true] {
            if fine {
                if search.wanted.is_empty() {
                    break;
                }
                in_coarse = corners.iter().map(|c| (c.x, c.y)).collect();
                corners.extend(maps.local_maxima(&maps.rect));
            }
            let mut tried = 0;
            for n in if fine { coarse } else { 0 }..corners.len() {
                let corner = &corners[n];
                if search.wanted.is_empty() || tried >= self.config.max_first_candidates {
                    break;
                }
                // Candidates on rows already read do not count against the budget.
                if search
                    .consumed
                    .iter()
                    .any(|r| r.contains(corner.x as f64, corner.y as f64))
                {
                    continue;
                }
                tried += 1;
                let windows = if n < coarse {
                    &EDGE_WINDOWS[..1]
                } else if in_coarse.contains(&(corner.x, corner.y)) {
                    &EDGE_WINDOWS[1..]
                } else {
                    &EDGE_WINDOWS[..]
                };
                let hypotheses = match_first_corner(
                    image,
                    maps,
                    corner,
                    &search.wanted_units.scorers,
                    prior.element_px,
                    windows,
                );
                self.read_first_corner(image, camera, maps, hypotheses, &mut search);
            }
        }
        (search.found, search.furthest)
    }

    /// Each reading of a first corner in turn, best first, until one reads as a marker's row
    /// (see `match_first_corner`); a wanted marker found is no longer wanted.
    fn read_first_corner(
        &self,
        image: &GreyImage,
        camera: &CameraModel,
        maps: &CornerMaps,
        hypotheses: Vec<FirstMatch>,
        search: &mut LensSearch,
    ) {
        for first in hypotheses {
            let templates = search.wanted_units.pairs[first.unit];
            let row = self.search_row(image, maps, &first, &templates);
            let unit = search.wanted_units.units[first.unit];
            let short = row.indices.len() < self.config.min_row_corners;
            let starts = if !short {
                None
            } else if row.indices.len() >= SHORT_ROW_CORNERS && search.band_readings_left > 0 {
                Some(corner_frame_poses(camera, &first.corner, first_chord(&row)))
            } else {
                search.furthest = search.furthest.max(LossReason::RaySearchShort);
                continue;
            };
            let reading = self.identify_row(image, camera, &row, unit, starts.as_deref(), search);
            match reading {
                RowReading::Marker(identified, covered) => {
                    search.consumed.push(covered);
                    let m = identified.marker;
                    search.wanted.retain(|&w| w != m);
                    search.wanted_units = WantedUnits::of(&self.templates, &search.wanted);
                    search.found.push((m, identified));
                    return;
                }
                RowReading::OtherMarker(around) => {
                    // Another marker's row: none of its corners need trying again.
                    search.consumed.push(around);
                    return;
                }
                RowReading::Failed => {
                    let reached = if short {
                        LossReason::RaySearchShort
                    } else {
                        LossReason::IdentityFailed
                    };
                    search.furthest = search.furthest.max(reached);
                }
            }
        }
    }

    /// §III.A.3: the ray search both ways from the first corner, the row in index order
    /// (negative indices behind it), however short.
    fn search_row(
        &self,
        image: &GreyImage,
        maps: &CornerMaps,
        first: &FirstMatch,
        templates: &[Template; 2],
    ) -> CornerRow {
        let forward = ray_search(image, maps, &first.corner, first.parity, templates, 1);
        let backward = ray_search(image, maps, &first.corner, first.parity, templates, -1);
        let count = 1 + forward.len() + backward.len();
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
        CornerRow {
            indices,
            pixels,
            parity: first.parity,
        }
    }

    /// §III.B on one row of cycled unit `unit`: IPPE and the distinctive units among the
    /// wanted markers of that unit, with the deployed markers of that unit that are not looked
    /// for as rivals (a row of theirs is recognised as theirs rather than misread as a wanted
    /// one). A row too short for IPPE comes with pose hypotheses (`starts`) instead, which the
    /// cycled band polishes.
    fn identify_row(
        &self,
        image: &GreyImage,
        camera: &CameraModel,
        row: &CornerRow,
        unit: [u8; 4],
        starts: Option<&[ctwin_geometry::Pose]>,
        search: &mut LensSearch,
    ) -> RowReading {
        let wanted = &search.wanted;
        let wanted_with_unit: Vec<usize> = wanted
            .iter()
            .copied()
            .filter(|&m| self.templates[m].cycled_unit == unit)
            .collect();
        let (lo, hi, spacing) = row_extent(row);
        let others: Vec<usize> = (0..self.templates.len())
            .filter(|m| !wanted_with_unit.contains(m) && self.templates[*m].cycled_unit == unit)
            .collect();
        let mut band = self.cycled_band(unit).map(|model| BandReadings {
            model,
            left: &mut search.band_readings_left,
        });
        let read = match (starts, band.as_mut()) {
            (None, band) => identify(
                image,
                camera,
                row,
                &self.templates,
                &wanted_with_unit,
                &others,
                band,
            ),
            (Some(starts), Some(band)) => match band.take() {
                Some(model) => identify_from_starts(
                    image,
                    camera,
                    row,
                    &self.templates,
                    &wanted_with_unit,
                    &others,
                    model,
                    starts,
                ),
                None => return RowReading::Failed,
            },
            (Some(_), None) => return RowReading::Failed,
        };
        match read {
            Ok(identified) => RowReading::Marker(
                identified,
                Rect {
                    x0: (lo.x - 2.0 * spacing) as i32,
                    y0: (lo.y - 4.0 * spacing) as i32,
                    x1: (hi.x + 2.0 * spacing) as i32,
                    y1: (hi.y + 4.0 * spacing) as i32,
                },
            ),
            Err(distinctive::IdentifyError::OtherMarker(_)) => RowReading::OtherMarker(Rect {
                x0: (lo.x - 0.5 * spacing) as i32,
                y0: (lo.y - 0.5 * spacing) as i32,
                x1: (hi.x + 0.5 * spacing) as i32 + 1,
                y1: (hi.y + 0.5 * spacing) as i32 + 1,
            }),
            Err(_) => RowReading::Failed,
        }
    }
}

impl Tracker {
    /// The cycled band's edges of cycled unit `unit`, when a deployed marker has it.
    fn cycled_band(&self, unit: [u8; 4]) -> Option<&super::edge_align::EdgeModel> {
        self.cycled_bands
            .iter()
            .find(|(u, _)| *u == unit)
            .map(|(_, model)| model)
    }
}

/// Corner candidates in descending likelihood (paper §III.A), those within a fifth of an
/// element of a corner of the last frame's row first: after the first frame the first
/// candidate tried is nearly always a marker corner.
fn first_corner_candidates(maps: &CornerMaps, prior: &LensPrior) -> Vec<Candidate> {
    let mut candidates = maps.candidates(&maps.rect);
    if let Some(e) = prior.element_px {
        let near = |c: &Candidate| {
            let p = Vector2::new(c.x as f64, c.y as f64);
            prior.corners.iter().any(|q| (q - p).norm() < 0.2 * e)
        };
        candidates.sort_by_key(|c| !near(c));
    }
    candidates
}

/// Fewest corners a row too short for IPPE must hold for the cycled band to be tried from
/// its first corner's frame: with a neighbour, the chord between the two gives the frame's
/// element along the row, and the row's extent its region.
pub const SHORT_ROW_CORNERS: usize = 2;

/// The image of one element along the row at its corner 0: the chord to its neighbour.
fn first_chord(row: &CornerRow) -> Vector2<f64> {
    let at = row.indices.iter().position(|&j| j == 0).expect("corner 0");
    if at + 1 < row.pixels.len() {
        row.pixels[at + 1] - row.pixels[at]
    } else {
        row.pixels[at] - row.pixels[at - 1]
    }
}

/// A row's bounding box (its lowest and highest pixel coordinates) and its mean corner
/// spacing (px).
fn row_extent(row: &CornerRow) -> (Vector2<f64>, Vector2<f64>, f64) {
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
    (lo, hi, spacing)
}
