//! One closed-loop frame of the twin at 1080p stereo (sim step → render of the regions the
//! tracker reads → track → control → command), along the paper's full-size cube path under
//! 120 g, after the first detection and the settling hold. With 2×2 supersampling (the
//! renderer's default) and without (the shipped scenarios' real-time setting); per-stage wall
//! times of the same frames are printed after each.

use criterion::{Criterion, criterion_group, criterion_main};
use ctwin_render::RenderSettings;
use ctwin_scenarios::runner::scenario::cube_path;
use ctwin_scenarios::runner::{ArmSpec, LoopRunner, LoopSpec};

fn closed_loop(c: &mut Criterion) {
    let mut group = c.benchmark_group("closed_loop");
    group.sample_size(10);
    for supersampling in [1, 2] {
        let spec = LoopSpec {
            seed: 1,
            render: RenderSettings {
                supersampling,
                ..RenderSettings::default()
            },
            ..LoopSpec::single_arm(ArmSpec {
                load_kg: 0.12,
                targets: cube_path(
                    [0.02, 0.04, 0.04],
                    [0.025, 0.0, 0.095],
                    0.005,
                    std::f64::consts::FRAC_PI_4,
                    1.0 / 60.0,
                ),
                ..ArmSpec::default()
            })
        };
        let mut runner = LoopRunner::new(&spec).unwrap();
        // The first detection (whole frames) and the settling hold.
        for _ in 0..150 {
            runner.step().unwrap();
        }
        group.bench_function(format!("frame_1080p_stereo_ss{supersampling}"), |b| {
            b.iter(|| runner.step().unwrap().is_some())
        });
        let record = runner.finish().unwrap();
        let s = record.stages;
        eprintln!(
            "supersampling {supersampling}: mean over {} frames (incl. the first detection): render {:.1} ms, track {:.1} ms, sim {:.2} ms, control {:.3} ms",
            record.samples().len(),
            s.render * 1e3,
            s.track * 1e3,
            s.sim * 1e3,
            s.control * 1e3
        );
    }
    group.finish();
}

criterion_group!(benches, closed_loop);
criterion_main!(benches);
