//! Identification on the twin's own recordings, where the truth is known: the shipped
//! excitation (`scenarios/scenarios/identify-excitation*.toml`, fast form) run on a plant
//! that is not the default one, recorded, read back from the MCAP files and identified from
//! the default plant. The registration must land within 0.3 mm / 0.2° of the true one,
//! every parameter the fit calls identified within 10 % of its true value (and the ones that
//! matter must be among them), and the identified twin's open-loop error on another path (the
//! paper's cube under 120 g) within 15 % of the true plant's.

use ctwin_identify::data::read_runs;
use ctwin_identify::model::PARAMETERS;
use ctwin_identify::open_loop::open_loop_figures;
use ctwin_identify::{Identification, IdentifyOptions, identify};
use ctwin_scenarios::plant_file::PlantValues;
use ctwin_scenarios::runner::run;
use ctwin_scenarios::scenario::load_scenario;
use ctwin_scenarios::spec::{ImageOptions, Recording};
use ctwin_scenarios::stats::pose_gap;
use ctwin_sim::manipulator::{ArmParameters, StemCompliance};
use std::sync::OnceLock;

/// The plant the recordings are made on: every identified value 10–40 % away from the
/// default plant's (the fit's start), the stem's pivot and length as the default's.
fn true_plant() -> PlantValues {
    let d = PlantValues::of(&ArmParameters::default());
    let mut v = d;
    v.bending_stiffness = [1.3 * d.bending_stiffness[0], 0.8 * d.bending_stiffness[1]];
    v.torsional_stiffness = [
        1.3 * d.torsional_stiffness[0],
        0.8 * d.torsional_stiffness[1],
    ];
    v.theta_gain = [0.905, 0.98];
    v.delta_offset = [3.0f64.to_radians(), -1.2f64.to_radians()];
    v.backlash.phi = 0.5f64.to_radians();
    v.backlash.feed = 0.15e-3;
    v.backlash.bending = [1.5f64.to_radians(), 0.7f64.to_radians()];
    let stem = d.stem_compliance.expect("the default stem is compliant");
    v.stem_compliance = Some(StemCompliance {
        bending: 0.7 * stem.bending,
        torsion: 1.4 * stem.torsion,
        ..stem
    });
    v
}

struct Fixture {
    result: Identification,
    true_ll_t_tc: ctwin_geometry::Pose,
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let root = ctwin_tests::workspace_root().join("scenarios/scenarios");
        let dir = std::env::temp_dir().join(format!("ctwin-identify-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut runs = Vec::new();
        let mut true_ll_t_tc = None;
        for name in ["identify-excitation-0g", "identify-excitation-100g"] {
            let scenario = load_scenario(&root.join(format!("{name}.toml"))).unwrap();
            let mcap = dir.join(format!("{name}.mcap"));
            let _ = std::fs::remove_file(&mcap);
            let mut spec = scenario.loop_spec(
                true,
                Some(Recording {
                    path: mcap.clone(),
                    images: ImageOptions {
                        every: 0,
                        ..ImageOptions::default()
                    },
                    scenario: name.into(),
                }),
            );
            let arm = &mut spec.arms[0];
            arm.params = true_plant().apply(&arm.params);
            let truth = spec.world_t_ll.inverse() * arm.params.true_world_t_tc();
            true_ll_t_tc = Some(truth);
            let record = run(&spec).unwrap();
            let seen = record
                .samples()
                .iter()
                .filter(|s| s.vision.is_some())
                .count();
            assert!(
                seen * 10 > record.samples().len() * 9,
                "{name}: vision in {seen} frames"
            );
            runs.extend(read_runs(&mcap).unwrap());
        }
        let _ = std::fs::remove_dir_all(&dir);
        let result = identify(&runs, &IdentifyOptions::default()).unwrap();
        eprintln!("{}", result.report());
        Fixture {
            result,
            true_ll_t_tc: true_ll_t_tc.unwrap(),
        }
    })
}

#[test]
fn the_registration_is_found_within_a_third_of_a_millimetre_and_a_fifth_of_a_degree() {
    let f = fixture();
    let (dp, dr) = pose_gap(&f.result.ll_t_tc, &f.true_ll_t_tc);
    let (bp, br) = pose_gap(&f.result.believed_ll_t_tc, &f.true_ll_t_tc);
    eprintln!(
        "registration error {:.3} mm / {:.3}° (the believed one: {:.3} mm / {:.3}°)",
        dp * 1e3,
        dr.to_degrees(),
        bp * 1e3,
        br.to_degrees()
    );
    assert!(dp < 0.3e-3, "{} mm", dp * 1e3);
    assert!(dr < 0.2f64.to_radians(), "{}°", dr.to_degrees());
}

#[test]
fn every_identified_plant_parameter_is_within_ten_percent() {
    let f = fixture();
    let truth = ctwin_identify::model::to_vector(&true_plant());
    let mut checked = Vec::new();
    for k in 0..12 {
        let (estimate, std) = f.result.fit.si(k);
        let true_value = ctwin_identify::model::si_value(k, truth[k]);
        let relative = (estimate - true_value).abs() / true_value.abs();
        eprintln!(
            "{:<24} truth {:>10.5e} estimate {:>10.5e} std {:>9.2e} ({:+.2} %) {}",
            PARAMETERS[k].name,
            true_value,
            estimate,
            std,
            100.0 * (estimate - true_value) / true_value,
            if f.result.fit.identified(k) {
                "identified"
            } else {
                "not identified"
            }
        );
        if f.result.fit.identified(k) {
            assert!(
                relative < 0.10,
                "{}: {estimate} against {true_value}",
                PARAMETERS[k].name
            );
            checked.push(PARAMETERS[k].name);
        }
    }
    // What the excitation is designed to excite must be among them. (The segments' EI is
    // not: with the calibrated default plant most of the sag is the stem's, and the
    // segments' own share under 100 g — a fraction of a millimetre and of a degree — is
    // within the tracker's slowly varying errors; the fit says so.)
    for must in [
        "θ gain segment 1",
        "θ gain segment 2",
        "δ offset segment 1",
        "δ offset segment 2",
        "backlash φ",
        "backlash bending 1",
        "backlash bending 2",
        "stem bending stiffness",
    ] {
        assert!(checked.contains(&must), "{must} was not identified");
    }
}

#[test]
fn the_identified_twin_predicts_the_open_loop_error_on_another_path() {
    let f = fixture();
    let path = ctwin_tests::workspace_root().join("scenarios/scenarios/cube-120g-open.toml");
    let scenario = load_scenario(&path).unwrap();
    let spec = scenario.loop_spec(false, None);
    let settle = scenario.settle_frames();
    let mut arm = spec.arms[0].clone();
    arm.params = true_plant().apply(&arm.params);
    let truth = open_loop_figures(&arm, spec.dt, settle).unwrap();
    arm.params = f.result.plant.apply(&arm.params);
    let identified = open_loop_figures(&arm, spec.dt, settle).unwrap();
    let start = open_loop_figures(&spec.arms[0], spec.dt, settle).unwrap();
    let pct = |a: f64, b: f64| 100.0 * (a - b) / b;
    eprintln!(
        "cube 120 g open loop: true plant ε_P {:.3} mm ε_R {:.3}°, identified {:.3} mm ({:+.1} %) {:.3}° ({:+.1} %), default plant {:.3} mm ({:+.1} %) {:.3}°",
        truth.position[0] * 1e3,
        truth.orientation[0].to_degrees(),
        identified.position[0] * 1e3,
        pct(identified.position[0], truth.position[0]),
        identified.orientation[0].to_degrees(),
        pct(identified.orientation[0], truth.orientation[0]),
        start.position[0] * 1e3,
        pct(start.position[0], truth.position[0]),
        start.orientation[0].to_degrees(),
    );
    assert!((identified.position[0] - truth.position[0]).abs() < 0.15 * truth.position[0]);
    assert!((identified.orientation[0] - truth.orientation[0]).abs() < 0.15 * truth.orientation[0]);
}

/// The default plant is identified from the paper's OC-120g row (ε_P 14.81 mm, ε_R 7.48°;
/// `scenarios/examples/calibrate_to_paper.rs`): its open loop on that run reproduces both
/// means. A change to the plant's physics or defaults that loses the calibration fails here.
#[test]
fn the_default_plant_reproduces_the_papers_oc_120g_row() {
    let path = ctwin_tests::workspace_root().join("scenarios/scenarios/cube-120g-open.toml");
    let scenario = load_scenario(&path).unwrap();
    let spec = scenario.loop_spec(false, None);
    let f = open_loop_figures(&spec.arms[0], spec.dt, scenario.settle_frames()).unwrap();
    let (p, r) = (f.position[0] * 1e3, f.orientation[0].to_degrees());
    eprintln!(
        "default plant, full cube-120g-open: ε_P {p:.3} mm, ε_R {r:.3}° (paper 14.81 mm, 7.48°)"
    );
    assert!((p - 14.81).abs() < 0.01 * 14.81, "{p} mm");
    assert!((r - 7.48).abs() < 0.01 * 7.48, "{r}°");
}
