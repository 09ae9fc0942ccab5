//! The marker catalog: elements, selected units, counts and the default marker set, as a
//! versioned JSON file committed at `assets/markers.json`.

use crate::element::{CELLS, Element, elements};
use crate::geometry;
use crate::selection::select;
use crate::unit::{MAX_CORRELATION, Unit};
use serde::{Deserialize, Serialize};

/// Format version of `markers.json`.
pub const FORMAT_VERSION: u32 = 1;
/// The committed catalog.
pub const COMMITTED_JSON: &str = include_str!("../markers.json");
pub use crate::selection::DEFAULT_CYCLED;
/// Distinctive groups in the default set (paper Fig. 10(c): five).
pub const DEFAULT_GROUPS: usize = 5;

pub use crate::error::CatalogError;

/// One element as stored: its rows as text, `#` black.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ElementEntry {
    /// Index 0..26.
    pub index: usize,
    /// Rows top to bottom.
    pub rows: [String; CELLS],
}

/// What the selection guaranteed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Criteria {
    /// Criterion (ii) threshold.
    pub max_correlation: f64,
    /// Criterion (i): edge lines meeting at a unit's centre.
    pub min_centre_edges: u32,
    /// Orientations over which cycled units were compared.
    pub cycled_orientations: String,
    /// Orientations over which distinctive units were compared.
    pub distinctive_orientations: String,
}

/// Counts of the selection.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    /// Cycled units.
    pub cycled: usize,
    /// Distinctive units.
    pub distinctive: usize,
    /// Groups of six distinctive units.
    pub groups: usize,
    /// Markers: cycled × groups.
    pub markers: usize,
}

/// A marker as stored: indices into the catalog's unit lists.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MarkerEntry {
    /// Marker id: `cycled × groups + group`.
    pub id: u32,
    /// Index into `cycled_units`.
    pub cycled: usize,
    /// Indices into `distinctive_units`, A to F.
    pub distinctive: [usize; 6],
}

/// A marker resolved to its units.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MarkerDesign {
    /// Marker id.
    pub id: u32,
    /// The cycled unit `a-b-c-d`.
    pub cycled: Unit,
    /// The six distinctive units, A (above corner 0) to F (above corner 20).
    pub distinctive: [Unit; 6],
}

/// The catalog file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Catalog {
    /// File format version.
    pub format_version: u32,
    /// What this is.
    pub description: String,
    /// Marker radius (mm).
    pub radius_mm: f64,
    /// Marker corners.
    pub corners: usize,
    /// Element side (mm).
    pub element_mm: f64,
    /// Cells per element side.
    pub element_cells: usize,
    /// Selection criteria.
    pub criteria: Criteria,
    /// The 26 elements.
    pub elements: Vec<ElementEntry>,
    /// Counts (paper: 69 cycled, 166 distinctive, 1862 markers).
    pub counts: Counts,
    /// Cycled units `[a, b, c, d]` (element indices).
    pub cycled_units: Vec<[u8; 4]>,
    /// Distinctive units `[a, b, c, d]`.
    pub distinctive_units: Vec<[u8; 4]>,
    /// The default set: 5 distinctive groups × 3 cycled units.
    pub default_markers: Vec<MarkerEntry>,
}

impl Catalog {
    /// Run the design procedure.
    pub fn generate() -> Self {
        let e = elements();
        let s = select(&e);
        let groups = s.distinctive.len() / 6;
        let counts = Counts {
            cycled: s.cycled.len(),
            distinctive: s.distinctive.len(),
            groups,
            markers: s.marker_count(),
        };
        let mut default_markers = Vec::new();
        for c in 0..DEFAULT_CYCLED.min(s.cycled.len()) {
            for g in 0..DEFAULT_GROUPS.min(groups) {
                default_markers.push(MarkerEntry {
                    id: (c * groups + g) as u32,
                    cycled: c,
                    distinctive: std::array::from_fn(|k| 6 * g + k),
                });
            }
        }
        Self {
            format_version: FORMAT_VERSION,
            description: "ctwin wrist-marker catalog (Wu et al., RA-L 2021, §II); regenerate with `ctwin markers generate`".into(),
            radius_mm: geometry::RADIUS * 1e3,
            corners: geometry::CORNERS,
            element_mm: geometry::ELEMENT * 1e3,
            element_cells: CELLS,
            criteria: Criteria {
                max_correlation: MAX_CORRELATION,
                min_centre_edges: 4,
                cycled_orientations: format!(
                    "units 0-{}: quarter turns that keep the X-corner polarity; the rest: in place, and below {} half a turn apart, against every unit (quarter turns are told by the row)",
                    crate::selection::KEPT_FIRST_WAVE - 1,
                    crate::unit::MAX_HALF_TURN_CORRELATION
                ),
                distinctive_orientations: "in place (orientation known from the marker pose)".into(),
            },
            elements: e
                .iter()
                .enumerate()
                .map(|(index, el)| ElementEntry { index, rows: el.rows() })
                .collect(),
            counts,
            cycled_units: s.cycled.iter().map(|u| u.0).collect(),
            distinctive_units: s.distinctive.iter().map(|u| u.0).collect(),
            default_markers,
        }
    }

    /// The file text: pretty JSON with a final newline.
    pub fn to_json(&self) -> String {
        let mut text = serde_json::to_string_pretty(self).expect("catalog serialises");
        text.push('\n');
        text
    }

    /// Parse a catalog and check that it agrees with itself: counts against their lists,
    /// every element row well formed, every unit's element and every default marker's unit
    /// inside its list, and every default id the one its units give. A catalog that passes can
    /// be indexed without bounds failures anywhere downstream.
    pub fn from_json(text: &str) -> Result<Self, CatalogError> {
        let catalog: Catalog = serde_json::from_str(text)?;
        if catalog.format_version != FORMAT_VERSION {
            return Err(CatalogError::Version {
                supported: FORMAT_VERSION,
                found: catalog.format_version,
            });
        }
        catalog.validate()?;
        Ok(catalog)
    }

    /// The consistency checks of [`from_json`](Self::from_json).
    pub fn validate(&self) -> Result<(), CatalogError> {
        let fail =
            |field: String, message: String| Err(CatalogError::Inconsistent { field, message });
        if self.element_cells != CELLS {
            return fail(
                "element_cells".into(),
                format!("expected {CELLS}, got {}", self.element_cells),
            );
        }
        for (k, e) in self.elements.iter().enumerate() {
            if e.index != k {
                return fail(
                    format!("elements[{k}].index"),
                    format!("expected {k}, got {}", e.index),
                );
            }
            for (r, row) in e.rows.iter().enumerate() {
                if row.chars().count() != CELLS || row.chars().any(|c| c != '#' && c != '.') {
                    return fail(
                        format!("elements[{k}].rows[{r}]"),
                        format!("expected {CELLS} characters of '#' and '.', got {row:?}"),
                    );
                }
            }
        }
        let c = &self.counts;
        for (field, count, len) in [
            ("counts.cycled", c.cycled, self.cycled_units.len()),
            (
                "counts.distinctive",
                c.distinctive,
                self.distinctive_units.len(),
            ),
            ("counts.groups", c.groups, self.distinctive_units.len() / 6),
            (
                "counts.markers",
                c.markers,
                self.cycled_units.len() * (self.distinctive_units.len() / 6),
            ),
        ] {
            if count != len {
                return fail(field.into(), format!("says {count}, the lists give {len}"));
            }
        }
        let n_elements = self.elements.len();
        for (list, units) in [
            ("cycled_units", &self.cycled_units),
            ("distinctive_units", &self.distinctive_units),
        ] {
            for (k, u) in units.iter().enumerate() {
                if let Some(e) = u.iter().find(|&&e| e as usize >= n_elements) {
                    return fail(
                        format!("{list}[{k}]"),
                        format!("element {e} does not exist (the catalog has {n_elements})"),
                    );
                }
            }
        }
        for (k, m) in self.default_markers.iter().enumerate() {
            if m.cycled >= c.cycled {
                return fail(
                    format!("default_markers[{k}].cycled"),
                    format!(
                        "cycled unit {} does not exist (the catalog has {})",
                        m.cycled, c.cycled
                    ),
                );
            }
            if let Some(d) = m.distinctive.iter().find(|&&d| d >= c.distinctive) {
                return fail(
                    format!("default_markers[{k}].distinctive"),
                    format!(
                        "distinctive unit {d} does not exist (the catalog has {})",
                        c.distinctive
                    ),
                );
            }
            // The id names the marker: cycled × groups + group, its six units the group's.
            let group = m.id as usize % c.groups.max(1);
            let consistent = (m.id as usize) < c.markers
                && m.id as usize / c.groups.max(1) == m.cycled
                && m.distinctive == std::array::from_fn(|j| 6 * group + j);
            if !consistent {
                return fail(
                    format!("default_markers[{k}].id"),
                    format!(
                        "id {} does not resolve to cycled unit {} and distinctive units {:?}",
                        m.id, m.cycled, m.distinctive
                    ),
                );
            }
        }
        Ok(())
    }

    /// The committed catalog.
    pub fn committed() -> Result<Self, CatalogError> {
        Self::from_json(COMMITTED_JSON)
    }

    /// The elements as stored.
    pub fn element_set(&self) -> Vec<Element> {
        self.elements
            .iter()
            .map(|e| {
                let mut bits = 0u16;
                for (r, row) in e.rows.iter().enumerate() {
                    for (c, ch) in row.chars().enumerate() {
                        if ch == '#' {
                            bits |= 1 << (CELLS * r + c);
                        }
                    }
                }
                Element(bits)
            })
            .collect()
    }

    /// Marker `id` (any id below `counts.markers`, not only the default set).
    pub fn marker(&self, id: u32) -> Result<MarkerDesign, CatalogError> {
        let groups = self.counts.groups;
        let unknown = || CatalogError::UnknownMarker {
            id,
            count: self.counts.markers,
        };
        if groups == 0 || id as usize >= self.counts.markers {
            return Err(unknown());
        }
        let (c, g) = (id as usize / groups, id as usize % groups);
        // Checked by `validate`, and again here: the fields are public and may have been
        // edited since.
        let cycled = *self.cycled_units.get(c).ok_or_else(unknown)?;
        let units = self
            .distinctive_units
            .get(6 * g..6 * g + 6)
            .ok_or_else(unknown)?;
        Ok(MarkerDesign {
            id,
            cycled: Unit(cycled),
            distinctive: std::array::from_fn(|k| Unit(units[k])),
        })
    }

    /// The default marker set, resolved.
    pub fn default_set(&self) -> Result<Vec<MarkerDesign>, CatalogError> {
        self.default_markers
            .iter()
            .map(|m| self.marker(m.id))
            .collect()
    }
}
