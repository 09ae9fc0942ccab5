//! Marker-free frames (rendered instruments without markers, checkerboards flat and wrapped
//! round a cylinder, stripes, tissue-like noise, scattered X-corners) never yield an identity
//! (`ctwin eval false-positives` runs the same sweep at 10 000 frames).

use ctwin_eval::false_positives::{KINDS, run};

#[test]
fn marker_free_frames_never_yield_an_identity() {
    let frames = 8 * KINDS.len();
    let report = run(frames, 18, 0.25, 2, &|_| {}).unwrap();
    assert_eq!(report.frames, frames);
    assert_eq!(report.by_kind.len(), KINDS.len());
    assert!(report.by_kind.values().all(|c| c.frames == 8));
    assert_eq!(
        report.frames_with_identity, 0,
        "false identities: {:?}",
        report.identities
    );
}
