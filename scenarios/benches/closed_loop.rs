//! One closed-loop frame of the twin at 1080p stereo (sim step → render of the regions the
//! tracker reads → track → control → command), after the first detection and the settling
//! hold: the paper's full-size cube path under 120 g with one arm, and the two-arm scenario
//! (`scenarios/scenarios/two-arm-cube-closed.toml`, full size), each with 2×2 supersampling
//! (the renderer's default) and without (the shipped scenarios' real-time setting), each with
//! a recording (MCAP, a whole view every 30 frames, the default images) and without. Per-stage
//! wall times of the same frames, the tracker's per lens, are printed after each.

use criterion::{Criterion, criterion_group, criterion_main};
use ctwin_render::RenderSettings;
use ctwin_scenarios::runner::LoopRunner;
use ctwin_scenarios::scenario::{cube_path, load_scenario};
use ctwin_scenarios::spec::{ArmSpec, ImageOptions, LoopSpec, Recording};

fn one_arm(supersampling: u32) -> LoopSpec {
    LoopSpec {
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
    }
}

fn two_arms(supersampling: u32) -> LoopSpec {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join("two-arm-cube-closed.toml");
    let mut spec = load_scenario(&path).unwrap().loop_spec(false, None);
    spec.render.supersampling = supersampling;
    spec
}

/// A case's spec for a supersampling factor.
type SpecFor = fn(u32) -> LoopSpec;

fn closed_loop(c: &mut Criterion) {
    let mut group = c.benchmark_group("closed_loop");
    group.sample_size(10);
    let cases: [(&str, SpecFor); 2] = [("", one_arm), ("two_arms_", two_arms)];
    let scratch = std::env::temp_dir().join(format!("ctwin-bench-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    for (name, spec_for) in cases {
        for (supersampling, recorded) in [(1, false), (1, true), (2, false), (2, true)] {
            let mut spec = spec_for(supersampling);
            let tag = if recorded { "_recorded" } else { "" };
            let name = format!("{name}frame_1080p_stereo_ss{supersampling}{tag}");
            if recorded {
                let path = scratch.join(format!("{name}.mcap"));
                let _ = std::fs::remove_file(&path);
                spec.record = Some(Recording {
                    path,
                    images: ImageOptions::default(),
                    scenario: name.clone(),
                });
            }
            let mut runner = LoopRunner::new(&spec).unwrap();
            // The first detection (whole frames) and the settling hold.
            for _ in 0..150 {
                runner.step().unwrap();
            }
            group.bench_function(&name, |b| b.iter(|| runner.step().unwrap().is_some()));
            let record = runner.finish().unwrap();
            let s = record.stages;
            let t = s.tracker;
            eprintln!(
                "{name}: mean over {} frames (incl. the first detection): render {:.1} ms, track {:.1} ms \
                 (follow {:.2} ms, {:.1} % of markers followed; corner maps {:.1} / {:.1} ms, detect {:.1} / {:.1} ms left / right, fuse {:.2} ms), sim {:.2} ms, control {:.3} ms, record {:.2} ms",
                record.arms[0].samples.len(),
                s.render * 1e3,
                s.track * 1e3,
                t.follow * 1e3,
                100.0 * t.followed_share,
                t.corner_maps[0] * 1e3,
                t.corner_maps[1] * 1e3,
                t.detect[0] * 1e3,
                t.detect[1] * 1e3,
                t.fuse * 1e3,
                s.sim * 1e3,
                s.control * 1e3,
                s.record * 1e3
            );
        }
    }
    group.finish();
    let _ = std::fs::remove_dir_all(&scratch);
}

criterion_group!(benches, closed_loop);
criterion_main!(benches);
