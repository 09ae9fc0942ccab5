//! Markers of the whole catalog, rendered and tracked with every id deployed, read as
//! themselves and never as another marker (`ctwin eval identity` runs the same sweep over
//! every marker, at least 5000 frames).

use ctwin_eval::identity::{MarkerChoice, run};

#[test]
fn rendered_markers_of_the_whole_catalog_read_as_themselves_and_never_as_others() {
    let frames = 16;
    let report = run(frames, MarkerChoice::Sample(frames), 19, 2, &|_| {}).unwrap();
    assert_eq!(report.frames, frames);
    assert_eq!(report.distinct_ids_drawn, frames);
    assert!(report.catalog_markers >= 1862, "{}", report.catalog_markers);
    assert_eq!(
        report.total.wrong, 0,
        "wrong identities: {:?}",
        report.wrong
    );
    // Every bin row adds up to the total.
    let binned: usize = report.bins.iter().map(|b| b.counts.frames).sum();
    assert_eq!(binned, frames);
    assert!(report.total.identified > 0, "{:?}", report.total);
    assert_eq!(
        report.total.identified + report.total.lost + report.total.ambiguous,
        report.total.in_view
    );
}

/// Frames of the seed-1 sweep, each as in the whole sweep, with the whole catalog deployed.
fn sweep_frames(frames: &[usize]) -> ctwin_eval::identity::IdentityReport {
    let report =
        ctwin_eval::identity::run_frames(frames, MarkerChoice::All, 1, 1, None, &|_| {}).unwrap();
    assert_eq!(report.total.in_view, frames.len());
    assert_eq!(report.total.wrong, 0, "{:?}", report.wrong);
    report
}

/// Frame 107 of the seed-1 sweep (a marker 74 mm away, its axis 41° to the optical axis, noise
/// high, blur on, a hex key over 12 % of its corners) shows a row of four corners: with rows
/// of five its search stopped at the ray search; with four it reads as itself.
#[test]
fn a_shallow_marker_whose_row_shows_four_corners_reads_as_itself() {
    let report = sweep_frames(&[107]);
    assert_eq!(
        report.total.identified, 1,
        "missed: {:?}",
        report.missed_by_reason
    );
}

/// Frames 2 and 11 of the seed-1 sweep. In frame 2 (85 mm, 43°, a hex key over 30 %) the key
/// cuts the corner row in two, and neither piece held four corners: the ray search stopped
/// short. Frame 11 (83 mm, 66°, clean) read ambiguous: its row's span showed too little of
/// the distinctive row to beat the next marker of its cycled unit by the margin. A short row
/// is now read from its first corner's frame and a row whose span leaves the identity open
/// from the whole arc, both under poses polished on the cycled band's edges.
#[test]
fn a_row_cut_short_by_a_key_and_a_row_whose_span_is_ambiguous_read_as_themselves() {
    let report = sweep_frames(&[2, 11]);
    assert_eq!(
        report.total.identified, 2,
        "missed: {:?}",
        report.missed_by_reason
    );
}

/// Frames 641, 1290 and 4916 of the seed-1 sweep: far or shallow markers (82–110 mm, 32–37°)
/// whose corners lie on a short arc of five or six per lens, which leaves the axis' tilt
/// loose (the corner fit's deviations 1–4°). Their edge polish ended near the corners but
/// with a third of the edges that read at all reading against the print, and lent its own
/// 0.2–0.3° deviations: they were reported 4–8° off. They must be refused, or read within
/// the sweep's 2° and 0.3 mm.
#[test]
fn a_short_arc_of_corners_under_a_polish_that_does_not_read_as_printed_is_not_reported_degrees_off()
{
    let report = sweep_frames(&[641, 1290, 4916]);
    assert!(report.outliers.is_empty(), "{:?}", report.outliers);
}

/// Five frames of the seed-1 sweep (62–104 mm, 38–50°) that a pose polished on the cycled
/// band read as the marker of the same distinctive group two cycled units away (id − 112):
/// the two cycled units differ by an element, and only the first corner had chosen between
/// them. The cycled unit must now read best over the whole arc as well.
#[test]
fn a_pose_polished_on_the_cycled_band_does_not_read_a_neighbouring_cycled_units_marker() {
    let frames = [1379, 2866, 3206, 3226, 4593];
    let report = sweep_frames(&frames);
    assert_eq!(
        report.total.identified,
        frames.len(),
        "missed: {:?}",
        report.missed_by_reason
    );
}

/// Frames 264 and 1062 of a 2400-frame sweep of seed 11 (the whole catalog deployed), both
/// clean and at default noise, once read as other markers: 3180 as 3168 (41 mm, 52°, roll 93°),
/// where the left lens read 3168 on one distinctive unit of its row and the right lens read
/// 3180 on two; and 995 as 883 (87 mm, 37°, roll 225°) from one unit of a two-corner row the
/// right lens did not see. A reading on a single unit now stands only beside the other lens's
/// reading of the same marker: frame 264 reads as 3180 from the right lens, frame 1062 is lost
/// rather than wrong.
#[test]
fn a_reading_on_one_distinctive_unit_alone_does_not_name_another_marker() {
    let run = |frames: &[usize]| {
        ctwin_eval::identity::run_frames(frames, MarkerChoice::All, 11, 1, None, &|_| {}).unwrap()
    };
    let both = run(&[264, 1062]);
    assert_eq!(both.total.in_view, 2);
    assert_eq!(both.total.wrong, 0, "{:?}", both.wrong);
    let first = run(&[264]);
    assert_eq!(
        first.total.identified, 1,
        "missed: {:?}",
        first.missed_by_reason
    );
}

/// Frames 1030 and 1034 of the seed-1 sweep (95 and 114 mm, tilts 46° and 75°, default noise,
/// no blur, no key): their poses are off by 0.11 and 0.13 mm, which the deviations that
/// counted a thousand edges as independent put at five of them (0.021 and 0.026 mm). Counting
/// each lens's shared error field and the neighbouring edges' correlation
/// (`tracker::image_bias`), both errors lie within twice the reported deviation, in position
/// and in orientation.
#[test]
fn the_reported_deviation_covers_the_error_that_independent_edges_under_reported() {
    let report = sweep_frames(&[1030, 1034]);
    let rows: Vec<_> = report
        .per_frame
        .iter()
        .filter(|r| r.reading.is_some())
        .collect();
    assert_eq!(
        rows.len(),
        2,
        "both identified: {:?}",
        report.missed_by_reason
    );
    for row in rows {
        let (error, std) = (row.error_mm_deg.unwrap(), row.reading.unwrap().std_mm_deg);
        assert!(
            error[0] <= 2.0 * std[0] && error[1] <= 2.0 * std[1],
            "frame {}: error {error:?} (mm, deg), deviation {std:?}",
            row.frame
        );
    }
}

/// Frame 1446 of the seed-2 sweep (marker 1000 at 75 mm, 43°, default noise, blur on, a key
/// over 12 %): the left lens reads 888 from a two-corner row on two units while the right lens
/// reads 1000 on six corners, in one place; 1000's fit fails and 888 used to be reported
/// alone. Readings of different markers in one place refuse each other
/// (`tracker::one_place`): no identity is reported rather than a wrong one.
#[test]
fn two_lenses_reading_different_markers_in_one_place_report_neither() {
    let report =
        ctwin_eval::identity::run_frames(&[1446], MarkerChoice::All, 2, 1, None, &|_| {}).unwrap();
    assert_eq!(report.total.in_view, 1);
    assert_eq!(report.total.wrong, 0, "{:?}", report.wrong);
}
