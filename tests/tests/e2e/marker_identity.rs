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

/// Frame 107 of the seed-1 sweep (a marker 74 mm away, its axis 41° to the optical axis, noise
/// high, blur on, a hex key over 12 % of its corners) shows a row of four corners: with rows
/// of five its search stopped at the ray search; with four it reads as itself.
#[test]
fn a_shallow_marker_whose_row_shows_four_corners_reads_as_itself() {
    use ctwin_eval::identity::run_frames;
    let report = run_frames(&[107], MarkerChoice::All, 1, 1, None, &|_| {}).unwrap();
    assert_eq!(report.total.in_view, 1);
    assert_eq!(report.total.wrong, 0, "{:?}", report.wrong);
    assert_eq!(
        report.total.identified, 1,
        "missed: {:?}",
        report.missed_by_reason
    );
}
