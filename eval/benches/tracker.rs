//! Tracker cost per 1920×1080 stereo pair (frames rendered once on the adapter found, then
//! tracked repeatedly; default noise, blur on for one marker): one marker in ROI mode (followed
//! from its last pose, and searched for as the paper does), fifteen markers in ROI mode, the first
//! full-image detection of one and of fifteen markers, of one with the whole catalog deployed,
//! and the stages that dominate.

use criterion::{Criterion, criterion_group, criterion_main};
use ctwin_assets::catalog::Catalog;
use ctwin_eval::{Bench, Noise, Placement, ll_t_wm, marker_scene, markers_only_scene, settings};
use ctwin_geometry::Pose;
use ctwin_geometry::grey::{GreyImage, Rect};
use ctwin_render::Scene;
use ctwin_tracker::corner_likelihood::CornerMaps;
use ctwin_tracker::{Tracker, TrackerConfig};

fn frame(bench: &mut Bench, scene: &Scene, seed: u64) -> (GreyImage, GreyImage) {
    let f = bench
        .renderer
        .render(scene, &Pose::identity(), None, seed, false)
        .unwrap();
    (GreyImage::from_rgb(&f.left), GreyImage::from_rgb(&f.right))
}

fn fifteen(catalog: &Catalog) -> (Scene, Vec<u32>) {
    let ids: Vec<u32> = catalog
        .default_set()
        .unwrap()
        .iter()
        .map(|m| m.id)
        .collect();
    let markers: Vec<(u32, Pose)> = ids
        .iter()
        .enumerate()
        .map(|(k, &id)| {
            let (col, row) = ((k % 5) as f64, (k / 5) as f64);
            let p = Placement {
                depth: 0.07,
                tilt: (90.0 - 10.0 * row).to_radians(),
                roll: (37.0 * k as f64).to_radians(),
                lateral: [(col - 2.0) * 0.02, (row - 1.0) * 0.019],
                azimuth: std::f64::consts::FRAC_PI_2,
            };
            (id, ll_t_wm(&p))
        })
        .collect();
    (markers_only_scene(&markers), ids)
}

fn tracker(c: &mut Criterion) {
    let mut bench = Bench::new(settings(Noise::Default, true)).unwrap();
    let catalog = Catalog::committed().unwrap();
    let one = marker_scene(&[(
        3,
        ll_t_wm(&Placement {
            depth: 0.06,
            tilt: 75f64.to_radians(),
            roll: 0.5,
            lateral: [0.003, -0.002],
            azimuth: 0.4,
        }),
    )]);
    let (l1, r1) = frame(&mut bench, &one, 1);
    // The fifteen-marker frame without blur and with the noise seed of the test that tracks
    // all fifteen, so that the ROI figure is the steady state with fifteen tracked (a lost
    // marker adds a whole-image search every `full_search_interval` frames, which
    // `first_detection_fifteen_markers` measures).
    let (scene15, ids) = fifteen(&catalog);
    let mut sharp = Bench::new(settings(Noise::Default, false)).unwrap();
    let (l15, r15) = frame(&mut sharp, &scene15, 3);
    let designs15: Vec<_> = ids.iter().map(|&id| catalog.marker(id).unwrap()).collect();
    let rig = bench.rig.clone();
    let mut group = c.benchmark_group("tracker");
    group.sample_size(20);

    let mut t1 = Tracker::new(
        rig.clone(),
        &[catalog.marker(3).unwrap()],
        TrackerConfig::default(),
    )
    .unwrap();
    assert!(t1.track(&l1, &r1, &[]).unwrap()[0].ll_t_wm.is_some());
    group.bench_function("one_marker_roi", |b| {
        b.iter(|| t1.track(&l1, &r1, &[]).unwrap())
    });
    // The same with every frame read by the paper's search (no follow).
    let mut searching = Tracker::new(
        rig.clone(),
        &[catalog.marker(3).unwrap()],
        TrackerConfig {
            follow: false,
            ..TrackerConfig::default()
        },
    )
    .unwrap();
    assert!(searching.track(&l1, &r1, &[]).unwrap()[0].ll_t_wm.is_some());
    group.bench_function("one_marker_roi_search_only", |b| {
        b.iter(|| searching.track(&l1, &r1, &[]).unwrap())
    });

    let mut t15 = Tracker::new(rig.clone(), &designs15, TrackerConfig::default()).unwrap();
    let first = t15.track(&l15, &r15, &[]).unwrap();
    eprintln!(
        "fifteen-marker frame: {} of 15 tracked at the first detection",
        first.iter().filter(|e| e.ll_t_wm.is_some()).count()
    );
    group.bench_function("fifteen_markers_roi", |b| {
        b.iter(|| t15.track(&l15, &r15, &[]).unwrap())
    });

    group.bench_function("first_detection_one_marker", |b| {
        b.iter(|| {
            t1.reset();
            t1.track(&l1, &r1, &[]).unwrap()
        })
    });
    group.bench_function("first_detection_fifteen_markers", |b| {
        b.iter(|| {
            t15.reset();
            t15.track(&l15, &r15, &[]).unwrap()
        })
    });

    // The same first detection with every marker of the catalog deployed (4088 candidates,
    // 73 cycled units matched at every first-corner candidate).
    let all: Vec<_> = (0..catalog.counts.markers as u32)
        .map(|id| catalog.marker(id).unwrap())
        .collect();
    let mut whole = Tracker::new(rig.clone(), &all, TrackerConfig::default()).unwrap();
    assert!(whole.track(&l1, &r1, &[]).unwrap()[3].ll_t_wm.is_some());
    for (label, tracker) in [("one marker", &mut t1), ("whole catalog", &mut whole)] {
        tracker.reset();
        let (_, t) = tracker.track_timed(&l1, &r1, &[]).unwrap();
        eprintln!(
            "first detection, {label}: total {:.1} ms; per lens (left, right) corner maps \
             {:.1}, {:.1} ms, detection {:.1}, {:.1} ms; fusion {:.1} ms",
            t.total * 1e3,
            t.lens[0].corner_maps * 1e3,
            t.lens[1].corner_maps * 1e3,
            t.lens[0].detect * 1e3,
            t.lens[1].detect * 1e3,
            t.fuse * 1e3,
        );
    }
    group.bench_function("first_detection_one_marker_whole_catalog", |b| {
        b.iter(|| {
            whole.reset();
            whole.track(&l1, &r1, &[]).unwrap()
        })
    });

    // Stages: corner likelihood over a 200×200 region (one marker's ROI at 60 mm) and over
    // the whole image.
    let roi = Rect::square(960.0, 540.0, 200.0);
    group.bench_function("corner_maps_roi_200", |b| {
        b.iter(|| CornerMaps::compute(&l1, &roi).unwrap())
    });
    group.bench_function("corner_maps_full_image", |b| {
        b.iter(|| CornerMaps::compute(&l1, l1.rect()).unwrap())
    });
    group.finish();
}

criterion_group!(benches, tracker);
criterion_main!(benches);
