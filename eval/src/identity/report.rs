//! The identity sweep's counts per depth and tilt bin, its wrong identities and errors, and
//! its Markdown table.

use super::frames_csv::{FrameRow, frame_row, miss_reason};
use super::{DEPTH_BINS_MM, Draw, MarkerChoice, Outcome, Reading, TILT_BINS_DEG};
use ctwin_assets::catalog::Catalog;
use ctwin_geometry::camera::StereoRig;
use ctwin_tracker::TrackStatus;
use serde::Serialize;

/// Counts of one bin (or of all frames).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Counts {
    /// Frames.
    pub frames: usize,
    /// Frames where a lens saw at least [`MIN_VISIBLE_CORNERS`](super::MIN_VISIBLE_CORNERS) corners.
    pub in_view: usize,
    /// Of those, in view with the instruments counted as occluders too (the stem, its disks,
    /// the wrist and the blades hide corners).
    pub unhidden: usize,
    /// The drawn id tracked.
    pub identified: usize,
    /// Of the `unhidden` frames, the drawn id tracked.
    pub identified_unhidden: usize,
    /// In view, and neither identified nor ambiguous.
    pub lost: usize,
    /// In view, and the drawn marker reported ambiguous.
    pub ambiguous: usize,
    /// Frames in which any other id was reported with a pose (in view or not).
    pub wrong: usize,
}

impl Counts {
    fn add(&mut self, o: &Outcome) {
        self.frames += 1;
        self.wrong += usize::from(!o.wrong.is_empty());
        if o.in_view && o.unhidden {
            self.unhidden += 1;
            self.identified_unhidden += usize::from(o.status == TrackStatus::Tracked);
        }
        if o.in_view {
            self.in_view += 1;
            match o.status {
                TrackStatus::Tracked => self.identified += 1,
                TrackStatus::Ambiguous => self.ambiguous += 1,
                TrackStatus::Lost => self.lost += 1,
            }
        }
    }

    /// Identified over in view with the instruments counted.
    pub fn identified_unhidden_rate(&self) -> f64 {
        if self.unhidden == 0 {
            f64::NAN
        } else {
            self.identified_unhidden as f64 / self.unhidden as f64
        }
    }

    /// Identified over in view.
    pub fn identified_rate(&self) -> f64 {
        if self.in_view == 0 {
            f64::NAN
        } else {
            self.identified as f64 / self.in_view as f64
        }
    }
}

/// One bin's row.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BinRow {
    /// Depth range (mm).
    pub depth_mm: [f64; 2],
    /// Tilt range (deg).
    pub tilt_deg: [f64; 2],
    /// Its counts.
    pub counts: Counts,
}

/// A frame in which another marker was reported.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WrongIdentity {
    /// Frame index.
    pub frame: usize,
    /// What was drawn.
    pub draw: Draw,
    /// The ids reported instead of (or beside) it.
    pub reported: Vec<u32>,
}

/// Orientation error beyond which an identified frame is listed (deg): the goal.
pub const OUTLIER_DEG: f64 = 2.0;
/// Position error beyond which an identified frame is listed (mm).
pub const OUTLIER_MM: f64 = 0.3;
/// Frames listed per reason of a miss.
pub const MISSES_LISTED_PER_REASON: usize = 4;

/// An identified frame whose pose is off by more than [`OUTLIER_DEG`] or [`OUTLIER_MM`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Outlier {
    /// Frame index (`--only` runs it again).
    pub frame: usize,
    /// What was drawn.
    pub draw: Draw,
    /// Position (mm) and orientation (deg) error.
    pub error_mm_deg: [f64; 2],
    /// What the tracker reported of it.
    pub reading: Option<Reading>,
}

/// An in-view frame not identified.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Miss {
    /// Frame index.
    pub frame: usize,
    /// What was drawn.
    pub draw: Draw,
    /// Whether the instruments hide it below the in-view count.
    pub hidden_by_instrument: bool,
}

/// The sweep's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IdentityReport {
    /// Frames rendered.
    pub frames: usize,
    /// Seed.
    pub seed: u64,
    /// Which markers were drawn.
    pub markers: MarkerChoice,
    /// Markers in the catalog (all deployed in every frame).
    pub catalog_markers: usize,
    /// Cycled units and distinctive groups of the catalog.
    pub catalog_cycled: usize,
    /// See `catalog_cycled`.
    pub catalog_groups: usize,
    /// Different ids drawn.
    pub distinct_ids_drawn: usize,
    /// Image size (px) per lens.
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// All frames.
    pub total: Counts,
    /// Per depth × tilt bin.
    pub bins: Vec<BinRow>,
    /// Per sensor setting (`noise/blur`) and occlusion (`key`, `clear`).
    pub by_condition: std::collections::BTreeMap<String, Counts>,
    /// In-view frames not identified, by the tracker's reason.
    pub missed_by_reason: std::collections::BTreeMap<String, usize>,
    /// Every frame with a wrong identity.
    pub wrong: Vec<WrongIdentity>,
    /// Identified frames off by more than [`OUTLIER_DEG`] or [`OUTLIER_MM`], worst first.
    pub outliers: Vec<Outlier>,
    /// The first few missed frames of each reason.
    pub misses: std::collections::BTreeMap<String, Vec<Miss>>,
    /// Position error of the identified frames (mm): mean, p99, max.
    pub position_mm: [f64; 3],
    /// Orientation error of the identified frames (deg): mean, p99, max.
    pub orientation_deg: [f64; 3],
    /// The calibration of the tracker's deviations: of the identified frames, the share whose
    /// true position error is within twice the reported position deviation, and the same of
    /// the orientation (a deviation that tells the truth covers about 95 %).
    pub within_two_sigma: [f64; 2],
    /// Mean read-out region per lens (px): the tracker searches these whole.
    pub region_px_per_lens: f64,
    /// Mean tracker time per frame (ms, wall clock) with the whole catalog deployed.
    pub tracker_ms_whole_catalog: f64,
    /// Mean tracker time per frame (ms) of the same frames with only their own marker
    /// deployed.
    pub tracker_ms_own_marker: f64,
    /// In-view frames also tracked with only their own marker deployed.
    pub own_marker_frames: usize,
    /// Of those, identified with the whole catalog deployed, and with their own marker alone:
    /// what the bigger catalog costs in detection.
    pub own_marker_identified: [usize; 2],
    /// Mean tracker time (ms) with the whole catalog of the frames timed with their own.
    pub tracker_ms_whole_catalog_same_frames: f64,
    /// Every frame's draw and outcome, in sweep order (written as `frames.csv`, not JSON).
    #[serde(skip)]
    pub per_frame: Vec<FrameRow>,
}

/// Index of the bin of `v` in `edges` (the last bin closed).
fn bin_of(v: f64, edges: &[f64]) -> usize {
    (1..edges.len() - 1)
        .find(|&i| v < edges[i])
        .unwrap_or(edges.len() - 1)
        - 1
}

/// Mean, 99th percentile (nearest rank) and maximum; NaN when empty.
fn summary(v: &mut [f64]) -> [f64; 3] {
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    v.sort_by(f64::total_cmp);
    let p99 = v[((0.99 * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    [v.iter().sum::<f64>() / v.len() as f64, p99, v[v.len() - 1]]
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// Of the identified frames with a reading, the share whose true position and orientation
/// errors lie within twice the deviations reported (NaN without such frames).
fn two_sigma_coverage(results: &[Outcome]) -> [f64; 2] {
    // (true error, reported deviation) of position (mm) and orientation (deg).
    let read: Vec<[(f64, f64); 2]> = results
        .iter()
        .filter_map(|o| {
            let (mm, deg) = o.error?;
            let std = o.reading?.std_mm_deg;
            Some([(mm, std[0]), (deg, std[1])])
        })
        .collect();
    let share = |k: usize| {
        let within = read.iter().filter(|r| r[k].0 <= 2.0 * r[k].1).count();
        within as f64 / read.len() as f64
    };
    [share(0), share(1)]
}

pub(super) fn report(
    results: &[Outcome],
    catalog: &Catalog,
    markers: MarkerChoice,
    seed: u64,
    rig: &StereoRig,
) -> IdentityReport {
    let mut total = Counts::default();
    let mut bins: Vec<BinRow> = Vec::new();
    for d in DEPTH_BINS_MM.windows(2) {
        for t in TILT_BINS_DEG.windows(2) {
            bins.push(BinRow {
                depth_mm: [d[0], d[1]],
                tilt_deg: [t[0], t[1]],
                counts: Counts::default(),
            });
        }
    }
    let tilts = TILT_BINS_DEG.len() - 1;
    let mut by_condition = std::collections::BTreeMap::new();
    let mut wrong = Vec::new();
    for o in results {
        total.add(o);
        let b = bin_of(o.draw.depth_mm, &DEPTH_BINS_MM) * tilts
            + bin_of(o.draw.tilt_deg, &TILT_BINS_DEG);
        bins[b].counts.add(o);
        let sensor = format!(
            "noise {}, blur {}",
            serde_json::to_value(o.draw.noise)
                .map_or_else(|_| "?".into(), |v| v.as_str().unwrap_or("?").to_string()),
            if o.draw.blur { "on" } else { "off" }
        );
        by_condition
            .entry(sensor)
            .or_insert_with(Counts::default)
            .add(o);
        let key = if o.draw.hidden_fraction > 0.0 {
            "hex key over the row"
        } else {
            "no key"
        };
        by_condition
            .entry(key.to_string())
            .or_insert_with(Counts::default)
            .add(o);
        if !o.wrong.is_empty() {
            wrong.push(WrongIdentity {
                frame: o.frame,
                draw: o.draw,
                reported: o.wrong.clone(),
            });
        }
    }
    let mut missed_by_reason = std::collections::BTreeMap::new();
    let mut misses = std::collections::BTreeMap::new();
    for o in results
        .iter()
        .filter(|o| o.in_view && o.status != TrackStatus::Tracked)
    {
        let reason = miss_reason(o);
        *missed_by_reason.entry(reason.clone()).or_insert(0) += 1;
        let listed = misses.entry(reason).or_insert_with(Vec::new);
        if listed.len() < MISSES_LISTED_PER_REASON {
            listed.push(Miss {
                frame: o.frame,
                draw: o.draw,
                hidden_by_instrument: !o.unhidden,
            });
        }
    }
    let mut outliers: Vec<Outlier> = results
        .iter()
        .filter_map(|o| {
            let (mm, deg) = o.error?;
            (deg > OUTLIER_DEG || mm > OUTLIER_MM).then_some(Outlier {
                frame: o.frame,
                draw: o.draw,
                error_mm_deg: [mm, deg],
                reading: o.reading,
            })
        })
        .collect();
    outliers.sort_by(|a, b| b.error_mm_deg[1].total_cmp(&a.error_mm_deg[1]));
    let mut pos: Vec<f64> = results
        .iter()
        .filter_map(|o| o.error.map(|e| e.0))
        .collect();
    let mut rot: Vec<f64> = results
        .iter()
        .filter_map(|o| o.error.map(|e| e.1))
        .collect();
    let within_two_sigma = two_sigma_coverage(results);
    let mut distinct: Vec<u32> = results.iter().map(|o| o.draw.id).collect();
    distinct.sort_unstable();
    distinct.dedup();
    IdentityReport {
        frames: results.len(),
        seed,
        markers,
        catalog_markers: catalog.counts.markers,
        catalog_cycled: catalog.counts.cycled,
        catalog_groups: catalog.counts.groups,
        distinct_ids_drawn: distinct.len(),
        width: rig.left.width,
        height: rig.left.height,
        total,
        bins,
        by_condition,
        missed_by_reason,
        wrong,
        outliers,
        misses,
        position_mm: summary(&mut pos),
        orientation_deg: summary(&mut rot),
        within_two_sigma,
        region_px_per_lens: mean(results.iter().map(|o| o.pixels)),
        tracker_ms_whole_catalog: mean(results.iter().map(|o| o.ms)),
        tracker_ms_own_marker: mean(results.iter().filter_map(|o| o.own_ms.map(|t| t.0))),
        own_marker_frames: results
            .iter()
            .filter(|o| o.in_view && o.own_ms.is_some())
            .count(),
        own_marker_identified: [
            results
                .iter()
                .filter(|o| o.in_view && o.own_ms.is_some() && o.status == TrackStatus::Tracked)
                .count(),
            results
                .iter()
                .filter(|o| o.in_view && o.own_ms.is_some_and(|t| t.1 == TrackStatus::Tracked))
                .count(),
        ],
        tracker_ms_whole_catalog_same_frames: mean(
            results.iter().filter(|o| o.own_ms.is_some()).map(|o| o.ms),
        ),
        per_frame: results.iter().map(frame_row).collect(),
    }
}

/// The report as markdown tables.
pub fn markdown(r: &IdentityReport) -> String {
    let mut s = format!(
        "\nIdentity sweep: {} frames ({}×{} px per lens, seed {}), {} different markers drawn of the catalog's {} ({} cycled units × {} groups), all {} deployed in every frame\n\n",
        r.frames,
        r.width,
        r.height,
        r.seed,
        r.distinct_ids_drawn,
        r.catalog_markers,
        r.catalog_cycled,
        r.catalog_groups,
        r.catalog_markers
    );
    s.push_str("| depth mm | tilt ° | frames | in view | identified | lost | ambiguous | **wrong** | identified / in view | in view, instrument counted | identified / those |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    let row = |label: String, c: &Counts| {
        format!(
            "| {label} | {} | {} | {} | {} | {} | **{}** | {:.1} % | {} | {:.1} % |\n",
            c.frames,
            c.in_view,
            c.identified,
            c.lost,
            c.ambiguous,
            c.wrong,
            100.0 * c.identified_rate(),
            c.unhidden,
            100.0 * c.identified_unhidden_rate()
        )
    };
    for b in &r.bins {
        s.push_str(&row(
            format!(
                "{:.0}–{:.0} | {:.0}–{:.0}",
                b.depth_mm[0], b.depth_mm[1], b.tilt_deg[0], b.tilt_deg[1]
            ),
            &b.counts,
        ));
    }
    s.push_str(&row("**all** | ".into(), &r.total));
    s.push_str("\n| condition | frames | in view | identified | lost | ambiguous | **wrong** | identified / in view | in view, instrument counted | identified / those |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for (k, c) in &r.by_condition {
        let line = row(k.clone(), c);
        // One label column here.
        s.push_str(&line);
    }
    s.push_str("\nIn view and not identified, by the tracker's reason: ");
    let reasons: Vec<String> = r
        .missed_by_reason
        .iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
    s.push_str(&if reasons.is_empty() {
        "none".to_string()
    } else {
        reasons.join(", ")
    });
    s.push('\n');
    s.push_str(&format!(
        "\nIdentified frames: position error mean {:.3} / p99 {:.3} / max {:.3} mm, orientation {:.2} / {:.2} / {:.2}°. Within twice the reported deviation: {:.1} % of the positions, {:.1} % of the orientations.\nEach lens reads out a region round the marker (mean {:.0} px, the marker's projection and a margin), which the tracker searches whole. Tracker (wall clock, a first search): {:.1} ms per frame with all {} markers deployed; on the same frames {:.1} ms with all against {:.1} ms with only its own marker.\n",
        r.position_mm[0],
        r.position_mm[1],
        r.position_mm[2],
        r.orientation_deg[0],
        r.orientation_deg[1],
        r.orientation_deg[2],
        100.0 * r.within_two_sigma[0],
        100.0 * r.within_two_sigma[1],
        r.region_px_per_lens,
        r.tracker_ms_whole_catalog,
        r.catalog_markers,
        r.tracker_ms_whole_catalog_same_frames,
        r.tracker_ms_own_marker
    ));
    s.push_str(&format!(
        "Of the {} in-view frames tracked both ways, {} were identified with the whole catalog deployed and {} with only their own marker.\n",
        r.own_marker_frames, r.own_marker_identified[0], r.own_marker_identified[1]
    ));
    s.push_str(&format!(
        "\nIdentified frames off by more than {OUTLIER_DEG}° or {OUTLIER_MM} mm: {}.\n",
        r.outliers.len()
    ));
    if !r.outliers.is_empty() {
        s.push_str("\n| frame | id | depth mm | tilt ° | noise | blur | key | error mm | error ° | reported std mm | reported std ° | points L/R | corners L/R |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for o in r.outliers.iter().take(20) {
            let d = &o.draw;
            let (std, pts, cor) = o.reading.map_or(
                ("—".to_string(), "—".to_string(), "—".to_string()),
                |g| {
                    (
                        format!("{:.3} | {:.2}", g.std_mm_deg[0], g.std_mm_deg[1]),
                        format!("{}/{}", g.points[0], g.points[1]),
                        format!("{}/{}", g.corners[0], g.corners[1]),
                    )
                },
            );
            s.push_str(&format!(
                "| {} | {} | {:.1} | {:.1} | {:?} | {} | {:.0} % | {:.3} | {:.2} | {std} | {pts} | {cor} |\n",
                o.frame,
                d.id,
                d.depth_mm,
                d.tilt_deg,
                d.noise,
                d.blur,
                100.0 * d.hidden_fraction,
                o.error_mm_deg[0],
                o.error_mm_deg[1],
            ));
        }
    }
    if !r.misses.is_empty() {
        s.push_str("\nMissed frames, the first of each reason (frame: depth mm / tilt °, hidden by the instrument):\n");
        for (reason, list) in &r.misses {
            let frames: Vec<String> = list
                .iter()
                .map(|m| {
                    format!(
                        "{}: {:.0} / {:.0}{}",
                        m.frame,
                        m.draw.depth_mm,
                        m.draw.tilt_deg,
                        if m.hidden_by_instrument {
                            ", hidden"
                        } else {
                            ""
                        }
                    )
                })
                .collect();
            s.push_str(&format!("- {reason}: {}\n", frames.join("; ")));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_cover_their_ranges() {
        assert_eq!(bin_of(35.0, &DEPTH_BINS_MM), 0);
        assert_eq!(bin_of(49.9, &DEPTH_BINS_MM), 0);
        assert_eq!(bin_of(50.0, &DEPTH_BINS_MM), 1);
        assert_eq!(bin_of(120.0, &DEPTH_BINS_MM), 3);
        assert_eq!(bin_of(90.0, &TILT_BINS_DEG), 2);
        assert_eq!(bin_of(30.0, &TILT_BINS_DEG), 0);
    }
}
