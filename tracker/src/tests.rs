//! The tracker as a whole on exact ray-cast marker images (`synthetic`).

use super::*;
use ctwin_assets::catalog::Catalog;
use ctwin_assets::geometry::BETA;
use ctwin_assets::geometry::corner_positions;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use nalgebra::{Rotation3, Vector3};

/// `ll_T_wm` of a marker `depth` m in front, its axis `tilt` from the optical axis
/// (leaning along x_ll), rolled by `roll` so that corner 0 faces the lens at roll 0.
pub(crate) fn placement(depth: f64, tilt: f64, roll: f64, lateral: [f64; 2]) -> Pose {
    let z = Vector3::new(tilt.sin(), 0.0, tilt.cos());
    let toward = -Vector3::z();
    let x = (toward - z * toward.dot(&z)).normalize();
    let y = z.cross(&x);
    let base = Rotation3::from_basis_unchecked(&[x, y, z]);
    let roll = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(z), roll);
    Pose::new(roll * base, Vector3::new(lateral[0], lateral[1], depth))
}

#[test]
fn a_hint_from_a_pose_covers_the_marker_in_both_lenses_and_its_margin() {
    let rig = StereoRig::default_endoscope();
    let catalog = Catalog::committed().unwrap();
    let tracker = Tracker::new(
        rig.clone(),
        &[catalog.marker(3).unwrap()],
        TrackerConfig::default(),
    )
    .unwrap();
    let pose = placement(0.06, 1.2, 0.3, [0.004, -0.003]);
    let tight = tracker.hint_from_pose(3, &pose, 0.0).unwrap();
    let wide = tracker.hint_from_pose(3, &pose, 0.005).unwrap();
    let rl_t_ll = rig.ll_t_rl.inverse();
    for (lens, camera) in [&rig.left, &rig.right].into_iter().enumerate() {
        // Every corner of the marker projects inside the tight region.
        for c in corner_positions() {
            let ll_p = pose.transform_point(&c);
            let p = if lens == 0 {
                ll_p
            } else {
                rl_t_ll.transform_point(&ll_p)
            };
            let uv = camera.project(&p).unwrap();
            let r = tight.rects[lens];
            assert!(
                uv.x >= r.x0 as f64
                    && uv.x < r.x1 as f64
                    && uv.y >= r.y0 as f64
                    && uv.y < r.y1 as f64,
                "lens {lens}: {uv:?} outside {r:?}"
            );
        }
        // 5 mm at ≤ 60 mm is at least 5·1150/60 ≈ 96 px on each side.
        let (t, w) = (tight.rects[lens], wide.rects[lens]);
        assert!(t.x0 - w.x0 >= 90 && w.y1 - t.y1 >= 90, "{t:?} {w:?}");
        // The marker spans about 2·4 mm·1150/60 ≈ 150 px across.
        assert!((100..400).contains(&(t.x1 - t.x0)), "{t:?}");
    }
    // The right lens sees it shifted left by the disparity (f·b/z ≈ 96 px).
    assert!(tight.rects[0].x0 - tight.rects[1].x0 > 60);
    assert!(
        tracker.hint_from_pose(4, &pose, 0.0).is_none(),
        "not deployed"
    );
    let behind = Pose::from_translation(Vector3::new(0.0, 0.0, -0.05));
    assert!(tracker.hint_from_pose(3, &behind, 0.0).is_none());
}

fn track_synthetic(poses: &[(u32, Pose)]) -> (Vec<MarkerEstimate>, StereoRig) {
    track_synthetic_believing(poses, |rig| rig)
}

/// Markers drawn through the default endoscope and tracked by a tracker that believes the rig
/// `believed` makes of it (a calibration error).
fn track_synthetic_believing(
    poses: &[(u32, Pose)],
    believed: impl Fn(StereoRig) -> StereoRig,
) -> (Vec<MarkerEstimate>, StereoRig) {
    let rig = StereoRig::default_endoscope();
    let catalog = Catalog::committed().unwrap();
    let designs: Vec<_> = poses
        .iter()
        .map(|(id, _)| catalog.marker(*id).unwrap())
        .collect();
    let rl_t_ll = rig.ll_t_rl.inverse();
    let left: Vec<_> = poses
        .iter()
        .zip(&designs)
        .map(|((_, p), d)| (*p, d))
        .collect();
    let right: Vec<_> = poses
        .iter()
        .zip(&designs)
        .map(|((_, p), d)| (rl_t_ll * *p, d))
        .collect();
    let l = synthetic::draw_markers(&rig.left, &left);
    let r = synthetic::draw_markers(&rig.right, &right);
    let mut tracker =
        Tracker::new(believed(rig.clone()), &designs, TrackerConfig::default()).unwrap();
    (tracker.track(&l, &r, &[]).unwrap(), rig)
}

/// A calibration whose principal points are off vertically in opposite directions: the two
/// lenses' rows disagree by `dy` px, which no pose explains, so a correct reading keeps a
/// common shift per lens in its residuals.
fn rows_disagreeing(rig: StereoRig, dy: f64) -> StereoRig {
    let shifted = |lens: &ctwin_geometry::camera::CameraModel, d: f64| {
        let mut k = lens.intrinsics;
        k.cy += d;
        ctwin_geometry::camera::CameraModel::new(lens.width, lens.height, k, lens.distortion)
            .unwrap()
    };
    StereoRig::new(
        shifted(&rig.left, -dy / 2.0),
        shifted(&rig.right, dy / 2.0),
        rig.ll_t_rl,
    )
    .unwrap()
}

#[test]
fn a_calibration_whose_rows_disagree_by_two_pixels_still_tracks_the_marker() {
    // Calibration errors of σ 0.5 px on each lens's cy make rows disagree by more than 1.2 px
    // in one rig of ten; a gate on the plain RMS lost such a marker for good.
    let f = StereoRig::default_endoscope().left.intrinsics.fy;
    for dy in [0.0, 1.0, 1.7, 2.0] {
        for (depth, tilt, roll) in [
            (0.06, 90f64.to_radians(), 0.0),
            (0.05, 60f64.to_radians(), 5.0 * BETA),
        ] {
            let truth = placement(depth, tilt, roll, [0.002, -0.001]);
            let (out, _) = track_synthetic_believing(&[(3, truth)], |r| rows_disagreeing(r, dy));
            let e = &out[0];
            assert_eq!(
                e.status,
                TrackStatus::Tracked,
                "dy {dy} px, {depth} m: {e:?}"
            );
            let p = e.ll_t_wm.unwrap();
            let dp = (p.translation - truth.translation).norm();
            // The disagreement seen at the marker's depth, twice (the fit shares it between
            // position and tilt), or the perfect calibration's 0.05 mm.
            let bound = (2.0 * depth * dy / f).max(0.05e-3);
            eprintln!(
                "dy {dy} px, {depth} m: {:.3} mm (bound {:.3}), rms {:?}",
                dp * 1e3,
                bound * 1e3,
                e.rms_px
            );
            assert!(dp < bound, "dy {dy} px, {depth} m: {dp} m");
        }
    }
    // Rows 6 px apart are a broken calibration (or one lens misreading): still refused, by
    // the lens that cannot find its points where the other lens's pose puts them.
    let truth = placement(0.06, 90f64.to_radians(), 0.0, [0.002, -0.001]);
    let (out, _) = track_synthetic_believing(&[(3, truth)], |r| rows_disagreeing(r, 6.0));
    assert_eq!(out[0].status, TrackStatus::Lost, "{:?}", out[0]);
    assert!(
        matches!(
            out[0].loss,
            Some(LossReason::RmsGate | LossReason::StereoDisagreement)
        ),
        "{:?}",
        out[0].loss
    );
}

#[test]
fn tracks_a_synthetic_marker_to_a_few_hundredths_of_a_millimetre() {
    for (depth, tilt, roll) in [
        (0.06, 90f64.to_radians(), 0.0),
        (0.05, 60f64.to_radians(), 5.0 * BETA),
        (0.09, 75f64.to_radians(), -7.3 * BETA),
    ] {
        let truth = placement(depth, tilt, roll, [0.002, -0.001]);
        let (out, _) = track_synthetic(&[(3, truth)]);
        assert_eq!(out.len(), 1);
        let e = &out[0];
        assert_eq!(
            e.status,
            TrackStatus::Tracked,
            "{depth} {tilt} {roll}: {e:?}"
        );
        let p = e.ll_t_wm.unwrap();
        let dp = (p.translation - truth.translation).norm();
        let dr = ctwin_geometry::pose::angle_error(&p.rotation, &truth.rotation).norm();
        eprintln!(
            "synthetic {depth} m, tilt {:.0}°, roll {roll:.2}: {:.4} mm, {:.3}°, rms {:?}, points {:?}",
            tilt.to_degrees(),
            dp * 1e3,
            dr.to_degrees(),
            e.rms_px,
            e.points
        );
        assert!(dp < 0.05e-3, "{dp}");
        assert!(dr < 0.3f64.to_radians(), "{dr}");
    }
}

#[test]
fn bad_deployments_and_images_are_errors() {
    let rig = StereoRig::default_endoscope();
    let catalog = Catalog::committed().unwrap();
    let m = catalog.marker(3).unwrap();
    assert_eq!(
        Tracker::new(rig.clone(), &[], TrackerConfig::default()).err(),
        Some(TrackerError::NoMarkers)
    );
    assert_eq!(
        Tracker::new(
            rig.clone(),
            &[m.clone(), m.clone()],
            TrackerConfig::default()
        )
        .err(),
        Some(TrackerError::DuplicateMarker(3))
    );
    let mut t = Tracker::new(rig, &[m], TrackerConfig::default()).unwrap();
    let small = GreyImage::new(
        640,
        480,
        Rect {
            x0: 0,
            y0: 0,
            x1: 640,
            y1: 480,
        },
        vec![0.5; 640 * 480],
    )
    .expect("a whole frame");
    assert!(matches!(
        t.track(&small, &small, &[]),
        Err(TrackerError::ImageSize { .. })
    ));
}

#[test]
fn regions_follow_the_marker_grow_on_misses_and_fall_back_to_the_whole_image() {
    let truth = placement(0.06, 80f64.to_radians(), 0.3, [0.003, 0.001]);
    let rig = StereoRig::default_endoscope();
    let catalog = Catalog::committed().unwrap();
    let design = catalog.marker(3).unwrap();
    let l = synthetic::draw_markers(&rig.left, &[(truth, &design)]);
    let r = synthetic::draw_markers(&rig.right, &[(rig.ll_t_rl.inverse() * truth, &design)]);
    let blank = l.filled(0.45);
    let mut t = Tracker::new(rig.clone(), &[design], TrackerConfig::default()).unwrap();
    let full = t.full_rect(0);
    assert_eq!(
        t.regions_needed(&[])[0],
        full,
        "the first frame searches everything"
    );
    assert_eq!(
        t.track(&l, &r, &[]).unwrap()[0].status,
        TrackStatus::Tracked
    );
    let first = t.regions_needed(&[])[0];
    let centre = rig
        .left
        .project(&nalgebra::Point3::from(truth.translation))
        .unwrap();
    assert!(first.contains(centre.x, centre.y));
    // 10 × the mean corner spacing: at 60 mm, a corner spacing is 10–20 px.
    assert!((100..=260).contains(&first.width()), "{first:?}");
    // Misses grow the region by 1.05 each; after ten the whole image is searched again.
    let mut side = first.width() as f64;
    for miss in 1..=9 {
        assert_eq!(
            t.track(&blank, &blank, &[]).unwrap()[0].status,
            TrackStatus::Lost
        );
        let now = t.regions_needed(&[])[0].width() as f64;
        assert!(
            (now / side - 1.05).abs() < 0.03,
            "miss {miss}: {side} -> {now}"
        );
        side = now;
    }
    t.track(&blank, &blank, &[]).unwrap();
    assert_eq!(t.regions_needed(&[])[0], full);
    // A caller's hint wins over the memory; what is read around it is the filters' support
    // (no memory is left to add an element's template patch).
    let hint = RoiHint {
        id: 3,
        rects: [Rect::square(500.0, 500.0, 50.0); 2],
    };
    assert_eq!(t.regions_needed(&[hint])[0], hint.rects[0].grown(6));
}

#[test]
fn two_markers_side_by_side_keep_their_identities() {
    let a = placement(0.07, 90f64.to_radians(), 0.2, [-0.006, 0.0]);
    let b = placement(0.07, 85f64.to_radians(), 2.0, [0.006, 0.0]);
    // 3 and 59 share their distinctive units, 3 and 4 their cycled unit.
    let c = placement(0.07, 75f64.to_radians(), 4.0, [0.0, 0.012]);
    let (out, _) = track_synthetic(&[(3, a), (59, b), (4, c)]);
    for (e, truth) in out.iter().zip([a, b, c]) {
        assert_eq!(e.status, TrackStatus::Tracked, "{e:?}");
        let d = (e.ll_t_wm.unwrap().translation - truth.translation).norm();
        assert!(d < 0.1e-3, "marker {}: {d}", e.id);
    }
}

#[test]
fn a_region_read_out_of_exactly_the_regions_needed_loses_no_corner() {
    // The regions needed include what the filters and a corner's template read around the
    // search region: a camera sending exactly those pixels gives the same pose as whole
    // frames.
    let truth = placement(0.06, 80f64.to_radians(), 0.3, [0.003, 0.001]);
    let rig = StereoRig::default_endoscope();
    let design = Catalog::committed().unwrap().marker(3).unwrap();
    let rl_t_ll = rig.ll_t_rl.inverse();
    let l = synthetic::draw_markers(&rig.left, &[(truth, &design)]);
    let r = synthetic::draw_markers(&rig.right, &[(rl_t_ll * truth, &design)]);
    let mut whole = Tracker::new(
        rig.clone(),
        std::slice::from_ref(&design),
        TrackerConfig::default(),
    )
    .unwrap();
    let mut cropped = Tracker::new(
        rig.clone(),
        std::slice::from_ref(&design),
        TrackerConfig::default(),
    )
    .unwrap();
    for frame in 0..3 {
        let needed = cropped.regions_needed(&[]);
        let crop = |img: &GreyImage, rect: &Rect| {
            let data = (rect.y0..rect.y1)
                .flat_map(|y| (rect.x0..rect.x1).map(move |x| (x, y)))
                .map(|(x, y)| img.get(x, y).unwrap())
                .collect();
            GreyImage::new(img.frame_width(), img.frame_height(), *rect, data).unwrap()
        };
        let a = whole.track(&l, &r, &[]).unwrap().remove(0);
        let b = cropped
            .track(&crop(&l, &needed[0]), &crop(&r, &needed[1]), &[])
            .unwrap()
            .remove(0);
        assert_eq!(b.status, TrackStatus::Tracked, "frame {frame}");
        let (pa, pb) = (a.ll_t_wm.unwrap(), b.ll_t_wm.unwrap());
        assert!(
            (pa.translation - pb.translation).norm() < 1e-6,
            "frame {frame}: {a:?} vs {b:?}"
        );
        assert_eq!(a.points, b.points, "frame {frame}");
    }
}

#[test]
fn markers_far_apart_are_read_as_separate_parts_and_near_ones_as_one() {
    let rig = StereoRig::default_endoscope();
    let catalog = Catalog::committed().unwrap();
    let parts_for = |a: Pose, b: Pose| {
        let designs = [catalog.marker(3).unwrap(), catalog.marker(59).unwrap()];
        let rl_t_ll = rig.ll_t_rl.inverse();
        let l = synthetic::draw_markers(&rig.left, &[(a, &designs[0]), (b, &designs[1])]);
        let r = synthetic::draw_markers(
            &rig.right,
            &[(rl_t_ll * a, &designs[0]), (rl_t_ll * b, &designs[1])],
        );
        let mut t = Tracker::new(rig.clone(), &designs, TrackerConfig::default()).unwrap();
        let out = t.track(&l, &r, &[]).unwrap();
        assert!(
            out.iter().all(|e| e.status == TrackStatus::Tracked),
            "{out:?}"
        );
        (t.region_parts_needed(&[]), t.regions_needed(&[]))
    };
    // 36 mm apart at 70 mm: one part each, and their bounding box is what a one-rectangle
    // camera is asked for.
    let (parts, bounds) = parts_for(
        placement(0.07, 90f64.to_radians(), 0.2, [-0.018, 0.0]),
        placement(0.07, 85f64.to_radians(), 2.0, [0.018, 0.0]),
    );
    for lens in 0..2 {
        assert_eq!(parts[lens].len(), 2, "lens {lens}: {:?}", parts[lens]);
        assert!(parts[lens][0].intersect(&parts[lens][1]).is_empty());
        assert_eq!(Rect::bounding(&parts[lens]), bounds[lens]);
        let area: usize = parts[lens].iter().map(|p| p.width() * p.height()).sum();
        assert!(area * 2 < bounds[lens].width() * bounds[lens].height());
    }
    // 9 mm apart, their regions overlap: one part.
    let (parts, bounds) = parts_for(
        placement(0.07, 90f64.to_radians(), 0.2, [-0.0045, 0.0]),
        placement(0.07, 85f64.to_radians(), 2.0, [0.0045, 0.0]),
    );
    assert_eq!(parts[0], vec![bounds[0]]);
}

#[test]
fn every_marker_not_tracked_says_which_stage_gave_up() {
    let rig = StereoRig::default_endoscope();
    let catalog = Catalog::committed().unwrap();
    let designs = [catalog.marker(3).unwrap(), catalog.marker(59).unwrap()];
    let pose = placement(0.06, 90f64.to_radians(), 0.3, [0.0, 0.0]);
    let rl_t_ll = rig.ll_t_rl.inverse();
    let l = synthetic::draw_markers(&rig.left, &[(pose, &designs[0])]);
    let r = synthetic::draw_markers(&rig.right, &[(rl_t_ll * pose, &designs[0])]);
    let blank = synthetic::draw_markers(&rig.left, &[]);
    let mut t = Tracker::new(rig.clone(), &designs, TrackerConfig::default()).unwrap();
    // First frame: the whole images are searched; 59 is not in them, so the search gives up
    // at a detection stage (3's corners may pass a first-corner test for 59's templates and
    // then end in a short ray search), never at a fit.
    let out = t.track(&l, &r, &[]).unwrap();
    assert_eq!(out[0].status, TrackStatus::Tracked);
    assert_eq!(out[0].loss, None);
    assert!(
        matches!(
            out[1].loss,
            Some(LossReason::FirstCornerNotFound | LossReason::RaySearchShort)
        ),
        "{:?}",
        out[1].loss
    );
    // Next frame: 3 is tracked in its region; 59 has no region and waits for the next
    // whole-image search.
    let out = t.track(&l, &r, &[]).unwrap();
    assert_eq!(out[0].loss, None);
    assert_eq!(out[1].loss, Some(LossReason::NotSearched));
    // 3 vanishes: its region is read and no corner matches.
    let out = t.track(&blank, &blank, &[]).unwrap();
    assert_eq!(out[0].status, TrackStatus::Lost);
    assert_eq!(out[0].loss, Some(LossReason::FirstCornerNotFound));
}

#[test]
fn a_pose_one_lens_should_see_but_does_not_is_not_reported() {
    // The marker in the left image only, where the right lens (blank) would see it too: the
    // left's monocular pose is not confirmed by the right and is refused, by that reason.
    let rig = StereoRig::default_endoscope();
    let catalog = Catalog::committed().unwrap();
    let design = catalog.marker(3).unwrap();
    let pose = placement(0.06, 90f64.to_radians(), 0.3, [0.0, 0.0]);
    let l = synthetic::draw_markers(&rig.left, &[(pose, &design)]);
    let blank = synthetic::draw_markers(&rig.right, &[]);
    let mut t = Tracker::new(
        rig.clone(),
        std::slice::from_ref(&design),
        TrackerConfig::default(),
    )
    .unwrap();
    let out = t.track(&l, &blank, &[]).unwrap();
    assert_eq!(out[0].status, TrackStatus::Lost, "{:?}", out[0]);
    assert_eq!(out[0].loss, Some(LossReason::StereoDisagreement));
    // Seen by both, it is tracked.
    let r = synthetic::draw_markers(&rig.right, &[(rig.ll_t_rl.inverse() * pose, &design)]);
    let out = t.track(&l, &r, &[]).unwrap();
    assert_eq!(out[0].status, TrackStatus::Tracked);
}

#[test]
fn every_cycled_unit_reads_as_itself_with_the_whole_catalog_deployed() {
    // Cycled units after the first three are told apart along a row (in place, and half a
    // turn apart), not over quarter turns: a corner whose quarter turn reads like another unit
    // must still end as its own marker once the ray search and the distinctive row have had
    // their say. One marker per cycled unit, each with another distinctive group, half of
    // them turned half a turn in the image, every id of the catalog a candidate.
    let rig = StereoRig::default_endoscope();
    let catalog = Catalog::committed().unwrap();
    let all: Vec<_> = (0..catalog.counts.markers as u32)
        .map(|id| catalog.marker(id).unwrap())
        .collect();
    let mut tracker = Tracker::new(rig.clone(), &all, TrackerConfig::default()).unwrap();
    let groups = catalog.counts.groups as u32;
    let rl_t_ll = rig.ll_t_rl.inverse();
    let half_turn = Pose::from_rotation(Rotation3::from_axis_angle(
        &Vector3::z_axis(),
        std::f64::consts::PI,
    ));
    let (mut wrong, mut missed) = (Vec::new(), Vec::new());
    for c in 0..catalog.counts.cycled as u32 {
        let id = c * groups + (7 * c) % groups;
        let upright = placement(0.06, 75f64.to_radians(), 0.7 * c as f64, [0.001, -0.001]);
        let truth = if c % 2 == 0 {
            upright
        } else {
            half_turn * upright
        };
        let design = &all[id as usize];
        let l = synthetic::draw_markers(&rig.left, &[(truth, design)]);
        let r = synthetic::draw_markers(&rig.right, &[(rl_t_ll * truth, design)]);
        tracker.reset();
        let out = tracker.track(&l, &r, &[]).unwrap();
        wrong.extend(
            out.iter()
                .filter(|e| e.id != id && e.ll_t_wm.is_some())
                .map(|e| (id, e.id)),
        );
        let own = &out[id as usize];
        assert_eq!(own.id, id);
        let close = own
            .ll_t_wm
            .filter(|_| own.status == TrackStatus::Tracked)
            .is_some_and(|p| {
                (p.translation - truth.translation).norm() < 0.5e-3
                    && ctwin_geometry::pose::angle_error(&p.rotation, &truth.rotation).norm()
                        < 2f64.to_radians()
            });
        if !close {
            missed.push((id, own.status, own.loss));
        }
    }
    assert!(
        wrong.is_empty(),
        "read as other markers (drawn, reported): {wrong:?}"
    );
    assert!(missed.is_empty(), "not read as themselves: {missed:?}");
}
