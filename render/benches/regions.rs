//! The closed loop's frame on the adapter found (lavapipe in CI): a grey region pair (one
//! region per lens, centred on the example scene's marker) of 100², 200², 300² and 400² px, at
//! 1×1 and 2×2 supersampling, beside the fill-rate floor.
//!
//! The floor: the same region pairs of a scene that is nothing but the tissue plane filling
//! the view (every sample shaded, one cheap triangle pair), timed over the four sizes and
//! fitted as `t = fixed + per_pixel · n²`. `per_pixel` is what shading and remapping a pixel
//! costs on this machine with no geometry and no fixed cost; `per_pixel · n²` is the floor of
//! a case, and the printed ratio is how far the real frame is from it. The fit's `fixed` is the
//! cost of a frame of no pixels (set-up, submission, the wait).

use criterion::{Criterion, criterion_group, criterion_main};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::scene::example_scene;
use ctwin_render::{RenderSettings, Roi, Scene, StereoRenderer, Tissue};
use std::time::Instant;

const SIZES: [u32; 4] = [100, 200, 300, 400];

/// A region of `n`² px centred on (`cx`, `cy`), inside the 1920×1080 image.
fn region(n: u32, (cx, cy): (u32, u32)) -> Roi {
    Roi {
        x: cx.saturating_sub(n / 2).min(1920 - n),
        y: cy.saturating_sub(n / 2).min(1080 - n),
        width: n,
        height: n,
    }
}

/// The median wall time (s) of `f` over 9 calls, after one.
fn median(mut f: impl FnMut(u64)) -> f64 {
    f(0);
    let mut t: Vec<f64> = (1..=9)
        .map(|k| {
            let start = Instant::now();
            f(k);
            start.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[4]
}

/// Least squares `t = a + b·x`.
fn fit(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (x, y) in points {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx) * (x - mx);
    }
    let b = sxy / sxx;
    (my - b * mx, b)
}

fn regions(c: &mut Criterion) {
    let scene = example_scene(3, false);
    let flat = Scene {
        tissue: Some(Tissue::facing_lens(0.16, 0.4)),
        ..Scene::default()
    };
    let pose = Pose::identity();
    // Where the example's marker is seen (left lens; the right lens looks at the same place).
    let centre = (960, 560);
    let mut group = c.benchmark_group("render_regions");
    group.sample_size(10);
    let mut report = Vec::new();
    for ss in [1, 2] {
        let settings = RenderSettings {
            supersampling: ss,
            ..RenderSettings::default()
        };
        let mut r = StereoRenderer::new(StereoRig::default_endoscope(), settings).unwrap();
        let floor_points: Vec<(f64, f64)> = SIZES
            .iter()
            .map(|&n| {
                let roi = region(n, centre);
                let t = median(|k| {
                    r.render_regions(&flat, &pose, [roi; 2], k).unwrap();
                });
                ((n * n) as f64, t)
            })
            .collect();
        let (fixed, per_pixel) = fit(&floor_points);
        for n in SIZES {
            let roi = region(n, centre);
            let t = median(|k| {
                r.render_regions(&scene, &pose, [roi; 2], k).unwrap();
            });
            report.push((ss, n, t, per_pixel * (n * n) as f64, fixed));
            let mut seed = 0;
            group.bench_function(format!("pair_{n}x{n}_ss{ss}"), |b| {
                b.iter(|| {
                    seed += 1;
                    r.render_regions(&scene, &pose, [roi; 2], seed).unwrap()
                })
            });
        }
        // Two lenses, (n·ss)² scene samples and n² remapped pixels each.
        eprintln!(
            "ss{ss} fill rate (flat tissue, fit over {SIZES:?}): {:.1} M scene samples/s with their remap, \
             {:.2} ms fixed per frame",
            2.0 * (ss * ss) as f64 / per_pixel / 1e6,
            fixed * 1e3
        );
    }
    group.finish();
    eprintln!("case: frame (median) / fill-rate floor = ratio");
    for (ss, n, t, floor, fixed) in report {
        eprintln!(
            "  ss{ss} {n}²: {:.1} ms / {:.1} ms = {:.1}× (floor + fixed {:.1} ms: {:.1}×)",
            t * 1e3,
            floor * 1e3,
            t / floor,
            (floor + fixed) * 1e3,
            t / (floor + fixed)
        );
    }
}

criterion_group!(benches, regions);
criterion_main!(benches);
