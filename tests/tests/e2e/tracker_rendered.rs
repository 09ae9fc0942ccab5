//! The tracker on rendered frames (lavapipe in CI): clean frames are tracked with the right
//! identity and sub-millimetre error, failures are reported honestly, fifteen markers are told
//! apart, and the region-of-interest loop keeps a moving marker.

use ctwin_assets::catalog::Catalog;
use ctwin_eval::{
    Bench, Noise, Placement, ll_t_wm, marker_scene, markers_only_scene, occluder_over, pose_error,
    settings, visible_corners,
};
use ctwin_geometry::Pose;
use ctwin_geometry::grey::GreyImage;
use ctwin_render::Roi;
use ctwin_tracker::{LossReason, TrackStatus, Tracker, TrackerConfig};

fn placement(depth_mm: f64, tilt_deg: f64, roll_deg: f64) -> Placement {
    Placement {
        depth: depth_mm * 1e-3,
        tilt: tilt_deg.to_radians(),
        roll: roll_deg.to_radians(),
        lateral: [0.004, -0.003],
        azimuth: 0.7,
    }
}

#[test]
fn clean_frames_are_tracked_with_the_right_id_and_small_error() {
    let mut bench = Bench::new(settings(Noise::Off, false)).unwrap();
    let mut worst = (0.0f64, 0.0f64);
    for (d, t, r) in [
        (40.0, 90.0, 0.0),
        (60.0, 60.0, 100.0),
        (60.0, 90.0, 215.0),
        (90.0, 75.0, 300.0),
    ] {
        let truth = ll_t_wm(&placement(d, t, r));
        let scene = marker_scene(&[(3, truth)]);
        let result = bench.track(&scene, &[3], 7).unwrap();
        let e = &result.estimates[0];
        assert_eq!(e.id, 3);
        assert_eq!(e.status, TrackStatus::Tracked, "{d} mm {t}° {r}°: {e:?}");
        let err = pose_error(&e.ll_t_wm.unwrap(), &truth);
        eprintln!(
            "{d} mm, tilt {t}°, roll {r}°: {:.3} mm, {:.3}°, rms {:.2}/{:.2} px, points {:?}",
            err.position * 1e3,
            err.orientation.to_degrees(),
            e.rms_px[0],
            e.rms_px[1],
            e.points
        );
        worst = (worst.0.max(err.position), worst.1.max(err.orientation));
    }
    // The pipeline is right when every frame is within a fraction of a millimetre and well
    // under one corner step of roll (15°); the mean over the working range is what
    // `ctwin eval tracker` reports against the 0.2 mm / 0.4° goal (at 90 mm a single clean
    // frame reads 0.6–0.7°: the corner circle is small there).
    assert!(
        worst.0 < 0.2e-3,
        "worst position error {} mm",
        worst.0 * 1e3
    );
    assert!(
        worst.1 < 1f64.to_radians(),
        "worst orientation error {}°",
        worst.1.to_degrees()
    );
}

#[test]
fn a_far_blurred_marker_is_read_and_reported_without_a_prediction() {
    // At 120 mm a corner is ~10 px from the next, its elements' cell junctions 2–3 px from
    // it: the 9×9 cells keep the junctions, the corner's small edge window reads their edges,
    // and the next corner has no likelihood maximum of its own, so the search stopped at the
    // first corner or a short row (0 of these 6 were read). The corner ring alone then left
    // the orientation's deviation over its 1.5° gate (1–2.5° off); polished on the cell
    // edges the pose is reported, within half a degree.
    let mut bench = Bench::new(settings(Noise::Default, true)).unwrap();
    let (mut read, mut tracked) = (0, 0);
    for k in 0..6 {
        let truth = ll_t_wm(&placement(120.0, 60.0, 60.0 * k as f64 + 10.0));
        let scene = marker_scene(&[(3, truth)]);
        let result = bench.track(&scene, &[3], 11 + k).unwrap();
        let e = &result.estimates[0];
        eprintln!("roll {}°: {:?} {:?}", 60 * k + 10, e.status, e.loss);
        let searched_out = matches!(
            e.loss,
            Some(LossReason::FirstCornerNotFound | LossReason::RaySearchShort)
        );
        read += usize::from(!searched_out);
        if e.status == TrackStatus::Tracked {
            let err = pose_error(&e.ll_t_wm.unwrap(), &truth);
            eprintln!(
                "  {:.3} mm, {:.3}°",
                err.position * 1e3,
                err.orientation.to_degrees()
            );
            assert!(err.position < 0.3e-3, "{} mm", err.position * 1e3);
            assert!(
                err.orientation < 0.6f64.to_radians(),
                "{}°",
                err.orientation.to_degrees()
            );
            tracked += 1;
        }
    }
    eprintln!("read {read} of 6, tracked {tracked}");
    assert!(read >= 5, "the search gave up on {} of 6", 6 - read);
    assert!(tracked >= 4, "tracked {tracked} of 6");
}

#[test]
fn out_of_view_occluded_and_undeployed_markers_are_reported_lost() {
    let mut bench = Bench::new(settings(Noise::Default, false)).unwrap();
    // Out of view: 60 mm to the side at 60 mm depth.
    let mut p = placement(60.0, 90.0, 0.0);
    p.lateral = [0.09, 0.0];
    let away = marker_scene(&[(3, ll_t_wm(&p))]);
    let r = bench.track(&away, &[3], 1).unwrap();
    assert_eq!(visible_corners(&r.truth, 3), 0);
    assert_eq!(r.estimates[0].status, TrackStatus::Lost);
    assert!(r.estimates[0].ll_t_wm.is_none());
    // 90 % of the visible corners under a hex key.
    let pose = ll_t_wm(&placement(60.0, 90.0, 0.0));
    let mut scene = marker_scene(&[(3, pose)]);
    let clear = bench.track(&scene, &[3], 1).unwrap();
    let corners = ctwin_assets::geometry::corner_positions();
    let visible: Vec<_> = clear.truth.left.markers[0]
        .corners
        .iter()
        .filter(|c| c.visible())
        .map(|c| pose.transform_point(&corners[c.index]))
        .collect();
    scene
        .occluders
        .push(occluder_over(&pose, &visible, 0.9).unwrap());
    let hidden = bench.track(&scene, &[3], 1).unwrap();
    let left_after = visible_corners(&hidden.truth, 3);
    eprintln!(
        "occluded: {} of {} corners still visible",
        left_after,
        visible.len()
    );
    assert!(left_after <= visible.len() / 5);
    assert_ne!(
        hidden.estimates[0].status,
        TrackStatus::Tracked,
        "{:?}",
        hidden.estimates[0]
    );
    // Marker 3 in view, marker 4 deployed: 4 is lost, not mistaken for 3.
    let r = bench.track(&marker_scene(&[(3, pose)]), &[4], 1).unwrap();
    assert_eq!(r.estimates[0].id, 4);
    assert_eq!(r.estimates[0].status, TrackStatus::Lost);
}

#[test]
fn fifteen_markers_are_told_apart() {
    let catalog = Catalog::committed().unwrap();
    let ids: Vec<u32> = catalog
        .default_set()
        .unwrap()
        .iter()
        .map(|m| m.id)
        .collect();
    assert_eq!(ids.len(), 15);
    // A 5 × 3 grid at 70 mm, axes along y of the lens (across the rows, so that no marker is
    // seen end-on), tilts 70–90°, rolls spread.
    let mut markers = Vec::new();
    for (k, &id) in ids.iter().enumerate() {
        let (col, row) = ((k % 5) as f64, (k / 5) as f64);
        let mut p = placement(70.0, 90.0 - 10.0 * row, 37.0 * k as f64);
        p.lateral = [(col - 2.0) * 0.02, (row - 1.0) * 0.019];
        p.azimuth = std::f64::consts::FRAC_PI_2;
        markers.push((id, ll_t_wm(&p)));
    }
    let scene = markers_only_scene(&markers);
    let mut bench = Bench::new(settings(Noise::Default, false)).unwrap();
    let r = bench.track(&scene, &ids, 3).unwrap();
    let mut tracked = 0;
    for (id, truth) in &markers {
        let e = r.estimates.iter().find(|e| e.id == *id).unwrap();
        if let Some(p) = e.ll_t_wm {
            let err = pose_error(&p, truth);
            // A swap would put it 16–19 mm away.
            assert!(
                err.position < 0.5e-3,
                "marker {id}: {:.3} mm",
                err.position * 1e3
            );
            tracked += 1;
        } else {
            eprintln!("marker {id} not tracked: {e:?}");
        }
    }
    eprintln!("{tracked} of 15 markers tracked");
    assert_eq!(tracked, 15);
}

#[test]
fn the_region_of_interest_loop_keeps_a_moving_marker() {
    let mut bench = Bench::new(settings(Noise::Default, true)).unwrap();
    let catalog = Catalog::committed().unwrap();
    let mut tracker = Tracker::new(
        bench.rig.clone(),
        &[catalog.marker(3).unwrap()],
        TrackerConfig::default(),
    )
    .unwrap();
    let (w, h) = (bench.rig.left.width, bench.rig.left.height);
    let mut regions_used = Vec::new();
    for frame in 0..6 {
        let mut p = placement(60.0, 80.0, 20.0 + 4.0 * frame as f64);
        p.lateral = [0.002 + 0.0008 * frame as f64, -0.001];
        let truth = ll_t_wm(&p);
        let scene = marker_scene(&[(3, truth)]);
        // Render only what the tracker will read (both lenses share one region here).
        let [l, r] = tracker.regions_needed(&[]);
        let x0 = l.x0.min(r.x0).clamp(0, w as i32 - 1) as u32;
        let y0 = l.y0.min(r.y0).clamp(0, h as i32 - 1) as u32;
        let x1 = (l.x1.max(r.x1).clamp(1, w as i32)) as u32;
        let y1 = (l.y1.max(r.y1).clamp(1, h as i32)) as u32;
        let roi = Roi {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        };
        regions_used.push(roi.width * roi.height);
        let images = bench
            .renderer
            .render(&scene, &Pose::identity(), Some(roi), frame, false)
            .unwrap();
        let left = GreyImage::region_from_rgb(&images.left, w, h, roi.x, roi.y).unwrap();
        let right = GreyImage::region_from_rgb(&images.right, w, h, roi.x, roi.y).unwrap();
        let out = tracker.track(&left, &right, &[]).unwrap();
        let e = &out[0];
        assert_eq!(e.status, TrackStatus::Tracked, "frame {frame}: {e:?}");
        let err = pose_error(&e.ll_t_wm.unwrap(), &truth);
        assert!(
            err.position < 0.3e-3,
            "frame {frame}: {} mm",
            err.position * 1e3
        );
    }
    eprintln!("pixels read per frame: {regions_used:?}");
    assert_eq!(
        regions_used[0],
        w * h,
        "the first frame searches the whole image"
    );
    assert!(
        regions_used[1..].iter().all(|&a| a < w * h / 8),
        "{regions_used:?}"
    );
}

#[test]
fn a_tracked_marker_half_behind_a_tissue_flap_or_a_shaft_is_still_tracked() {
    use ctwin_eval::sequences::{OcclusionSpec, Shape, run_occlusion};
    let mut bench = Bench::new(settings(Noise::Default, true)).unwrap();
    for shape in [Shape::Tissue, Shape::Cylinder] {
        let spec = OcclusionSpec {
            shape,
            target_pct: 50,
            depth_mm: 60.0,
            tilt_deg: 80.0,
            frames: 10,
        };
        let r = run_occlusion(&mut bench, &spec, 3, 11).unwrap();
        eprintln!(
            "{shape:?} at 50 %: hidden {:.0} % (max {:.0}), tracked {}/{}, wrong {}, {:.3} mm / {:.3}° mean",
            r.hidden_pct[0],
            r.hidden_pct[1],
            r.tracked,
            r.identifiable,
            r.wrong,
            r.position_mm[0],
            r.orientation_deg[0]
        );
        // About half the visible face is hidden, and enough is left to identify it.
        assert!(
            (35.0..65.0).contains(&r.hidden_pct[0]),
            "{shape:?}: {:?}",
            r.hidden_pct
        );
        assert!(r.identifiable >= 8, "{shape:?}: {}", r.identifiable);
        assert_eq!(r.wrong, 0, "{shape:?}");
        assert!(
            r.tracked as f64 >= 0.95 * r.identifiable as f64,
            "{shape:?}: tracked {} of {}",
            r.tracked,
            r.identifiable
        );
        assert!(r.position_mm[2] < 0.3, "{shape:?}: {:?}", r.position_mm);
    }
}

#[test]
fn two_markers_crossing_on_their_instruments_are_never_swapped() {
    use ctwin_eval::sequences::{CrossingSpec, run_crossing};
    let mut bench = Bench::new(settings(Noise::Default, true)).unwrap();
    let spec = CrossingSpec {
        depth_mm: 55.0,
        separation_mm: 12.0,
        frames: 24,
    };
    // 3 and 4 share their cycled unit: only the distinctive units tell them apart.
    let r = run_crossing(&mut bench, &spec, [3, 4], 5).unwrap();
    eprintln!(
        "crossing: tracked {:?}, occluded {:?}, lost {:?}, wrong {}, max {:.3} mm",
        r.tracked, r.occluded, r.lost, r.wrong, r.max_position_mm
    );
    assert_eq!(r.wrong, 0);
    assert_eq!(r.tracked[0], spec.frames, "the near marker is never hidden");
    assert!(
        (r.tracked[1] + r.occluded[1]) * 10 >= spec.frames * 9,
        "the far one is tracked or said to be behind the other: {r:?}"
    );
}
