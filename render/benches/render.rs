//! Frame cost on the adapter found (lavapipe in CI): a full 1920×1080 stereo pair at default
//! quality (2×2 supersampling), the same with 4× MSAA instead, without anti-aliasing, and a
//! 256×256 region pair.

use criterion::{Criterion, criterion_group, criterion_main};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::scene::example_scene;
use ctwin_render::{RenderSettings, Roi, StereoRenderer};

fn render(c: &mut Criterion) {
    let scene = example_scene(3, false);
    let mut group = c.benchmark_group("render");
    group.sample_size(10);
    for (name, supersampling, msaa_samples) in [
        ("pair_1080p_aa2x", 2, 1),
        ("pair_1080p_msaa4", 1, 4),
        ("pair_1080p_no_aa", 1, 1),
    ] {
        let settings = RenderSettings {
            supersampling,
            msaa_samples,
            ..RenderSettings::default()
        };
        let mut r = StereoRenderer::new(StereoRig::default_endoscope(), settings).unwrap();
        let mut seed = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                seed += 1;
                r.render(&scene, &Pose::identity(), None, seed, false)
                    .unwrap()
            })
        });
    }
    let mut r =
        StereoRenderer::new(StereoRig::default_endoscope(), RenderSettings::default()).unwrap();
    let roi = Roi {
        x: 832,
        y: 412,
        width: 256,
        height: 256,
    };
    let mut seed = 0;
    group.bench_function("pair_roi_256_aa2x", |b| {
        b.iter(|| {
            seed += 1;
            r.render(&scene, &Pose::identity(), Some(roi), seed, false)
                .unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
