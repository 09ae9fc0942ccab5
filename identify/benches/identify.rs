//! Identification's cost: one evaluation of the model over a recorded run (actuators replayed
//! over every cycle, the Cosserat arm solved at the compared ones) and a whole fit, on a
//! synthetic run whose marker poses the model itself made (no rendering), 887 cycles at
//! 30 Hz of which 296 are compared — the size of one fast excitation run.

use criterion::{Criterion, criterion_group, criterion_main};
use ctwin_controller::kinematics::{Configuration, ManipulatorGeometry};
use ctwin_geometry::Pose;
use ctwin_identify::data::{ArmRun, Observation};
use ctwin_identify::model::{FitRun, Problem, to_vector};
use ctwin_identify::{IdentifyOptions, identify};
use ctwin_scenarios::plant_file::PlantValues;
use ctwin_scenarios::spec::KnownLoad;
use ctwin_sim::manipulator::ArmParameters;

/// A sweep of every joint, the marker poses from the model at `truth` seen from a camera 60 mm
/// to the side.
fn synthetic_run(truth: &PlantValues, tip_mass_kg: f64) -> ArmRun {
    let n = 887;
    let observations: Vec<Observation> = (0..n)
        .map(|k| {
            let s = k as f64 / n as f64 * std::f64::consts::TAU;
            Observation {
                measured: Configuration::new(
                    0.3 * s.sin(),
                    0.04 + 0.01 * (2.0 * s).sin(),
                    0.6 + 0.3 * (3.0 * s).sin(),
                    0.8 * (s + 0.3).cos(),
                    0.7 + 0.4 * (2.0 * s).cos(),
                    2.5 + 0.6 * s.sin(),
                ),
                ll_t_wm: Some(Pose::identity()),
            }
        })
        .collect();
    let believed = Pose::looking_at(
        nalgebra::Vector3::new(-0.035, -0.015, 0.12),
        nalgebra::Vector3::new(0.025, -0.015, 0.12),
        nalgebra::Vector3::y(),
    )
    .unwrap();
    let mut run = ArmRun {
        source: "synthetic".into(),
        geometry: ManipulatorGeometry::default(),
        wm_t_tip: Pose::translation_z(0.0105),
        believed_tc_t_ll: believed,
        load: KnownLoad {
            tip_mass_kg,
            gravity_ll: (believed.rotation.inverse() * nalgebra::Vector3::new(0.0, 9.81, 0.0))
                .into(),
        },
        observations,
    };
    // The marker where the true plant puts it.
    let frames: Vec<usize> = (0..n).collect();
    let problem = Problem {
        runs: vec![FitRun {
            run: &run,
            frames: frames.clone(),
        }],
        base: ArmParameters::default(),
        template: *truth,
        start_ll_t_tc: believed.inverse(),
    };
    let prediction = problem.predict(&to_vector(truth), None).unwrap();
    let ll_t_tc = believed.inverse();
    let tip_t_wm = run.wm_t_tip.inverse();
    let seen: Vec<Pose> = prediction.tips[0]
        .iter()
        .map(|t| ll_t_tc * *t * tip_t_wm)
        .collect();
    for (o, p) in run.observations.iter_mut().zip(seen) {
        o.ll_t_wm = Some(p);
    }
    run
}

fn bench(c: &mut Criterion) {
    let start = PlantValues::of(&ArmParameters::default());
    let mut truth = start;
    truth.theta_gain = [0.92, 0.97];
    truth.bending_stiffness = [0.12, 0.055];
    let runs = [synthetic_run(&truth, 0.0), synthetic_run(&truth, 0.1)];
    let frames: Vec<usize> = (0..runs[0].observations.len()).step_by(3).collect();
    let problem = Problem {
        runs: vec![FitRun {
            run: &runs[0],
            frames: frames.clone(),
        }],
        base: ArmParameters::default(),
        template: start,
        start_ll_t_tc: runs[0].believed_tc_t_ll.inverse(),
    };
    let x = to_vector(&start);
    let warm = problem.predict(&x, None).unwrap();
    let mut group = c.benchmark_group("identify");
    group.sample_size(10);
    group.bench_function("model over one run (887 cycles, 296 solved), warm", |b| {
        b.iter(|| problem.predict(&x, Some(&warm)).unwrap())
    });
    group.bench_function("model over one run (887 cycles, 296 solved), cold", |b| {
        b.iter(|| problem.predict(&x, None).unwrap())
    });
    group.bench_function("whole fit, two runs (592 compared cycles)", |b| {
        b.iter(|| identify(&runs, &IdentifyOptions::default()).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
