//! The sandbox's window in egui_kittest's harness (rendered with wgpu on lavapipe): a snapshot
//! of the main layout, and interactions that assert on the twin behind the window, not only
//! on its pixels. The loop runs inline, one frame per Step click, so every assertion sees the
//! twin between frames.

use ctwin_controller::control::Mode;
use ctwin_sandbox::{Engine, SandboxApp, Session};
use ctwin_tracker::TrackStatus;
use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, SnapshotOptions};

/// Relative to the crate (where cargo runs its tests), so that the path the window shows is
/// the same on every checkout.
const SCENARIO: &str = "../scenarios/scenarios/cube-120g-closed.toml";

fn harness() -> Harness<'static, SandboxApp> {
    let session = Session::open(std::path::Path::new(SCENARIO), None).expect("the scenario opens");
    let app = SandboxApp::new(Engine::inline(session)).without_timings();
    Harness::builder()
        .with_size(egui::Vec2::new(1400.0, 940.0))
        .wgpu()
        .build_ui_state(|ui, app: &mut SandboxApp| app.show(ui), app)
}

fn session<'h>(h: &'h Harness<'_, SandboxApp>) -> &'h Session {
    h.state().engine().session().expect("inline")
}

fn click(h: &mut Harness<'_, SandboxApp>, label: &str) {
    h.get_by_label(label).click();
    h.step();
    h.step();
}

fn steps(h: &mut Harness<'_, SandboxApp>, frames: usize) {
    for _ in 0..frames {
        click(h, "Step");
    }
}

#[test]
fn step_advances_exactly_one_frame() {
    let mut h = harness();
    assert_eq!(session(&h).runner().frame(), 0);
    for k in 1..=3 {
        click(&mut h, "Step");
        assert_eq!(session(&h).runner().frame(), k, "after {k} clicks");
    }
    // Idle updates of the window (paused) run nothing.
    h.run_steps(5);
    assert_eq!(session(&h).runner().frame(), 3);
}

#[test]
fn clicking_open_loop_switches_the_arms_mode() {
    let mut h = harness();
    steps(&mut h, 2);
    let mode =
        |h: &Harness<'_, SandboxApp>| session(h).runner().cycle().controller(0).unwrap().mode();
    assert_eq!(mode(&h), Mode::ClosedLoop);
    click(&mut h, "Open loop");
    steps(&mut h, 1);
    assert_eq!(mode(&h), Mode::OpenLoop);
    click(&mut h, "Open loop");
    steps(&mut h, 2);
    assert_eq!(mode(&h), Mode::ClosedLoop);
}

#[test]
fn the_load_slider_makes_the_open_loop_sag_grow() {
    let mut h = harness();
    click(&mut h, "Open loop");
    let gravity = {
        let spec = session(&h).runner().spec();
        spec.arms[0].params.gravity_in_tc().normalize()
    };
    let sag_after = |h: &mut Harness<'_, SandboxApp>, grams: f64| {
        h.get_by_role_and_label(egui::accesskit::Role::Slider, "Tip load (g)")
            .set_value_accesskit(grams);
        h.step();
        h.step();
        steps(h, 3);
        let s = session(h);
        let load = s.runner().twin().arms()[0].sim().load().tip_mass;
        assert!(
            (load - grams * 1e-3).abs() < 1e-9,
            "the slider set {load} kg, not {grams} g"
        );
        let sample = s.runner().records()[0].samples.last().unwrap();
        assert_eq!(sample.mode, Mode::OpenLoop);
        sample.truth.translation.dot(&gravity)
    };
    let unloaded = sag_after(&mut h, 0.0);
    let loaded = sag_after(&mut h, 120.0);
    let sag_mm = (loaded - unloaded) * 1e3;
    println!("open-loop sag from 0 to 120 g: {sag_mm:.2} mm along gravity");
    // The default plant sags 12.2 mm at its reference configuration under 120 g; this
    // configuration bends the arm less, but the stem yields at any.
    assert!(sag_mm > 5.0, "the tip sagged {sag_mm:.2} mm along gravity");
}

#[test]
fn dragging_the_key_over_the_marker_makes_the_tracker_lose_it_and_the_controller_predict() {
    let mut h = harness();
    steps(&mut h, 3);
    let tracked = |h: &Harness<'_, SandboxApp>| {
        session(h)
            .runner()
            .last_report()
            .and_then(|r| r.arms[0].estimate.as_ref())
            .map(|e| e.status)
    };
    assert_eq!(tracked(&h), Some(TrackStatus::Tracked));
    click(&mut h, "Hex key over the marker");
    steps(&mut h, 2);
    // With the key 20 mm to the side, the marker is still seen.
    assert_eq!(tracked(&h), Some(TrackStatus::Tracked));
    let snapshot = h.state().snapshot().unwrap().clone();
    let (marker_px, _) = snapshot.arms[0]
        .marker_in_left
        .expect("the marker is in view");
    let view = h.get_by_label("left view").rect();
    let scale = view.width() / snapshot.camera_size[0] as f32;
    let marker = view.min + egui::Vec2::new(marker_px[0] as f32, marker_px[1] as f32) * scale;
    let start = marker + egui::Vec2::new(-120.0 * scale, 0.0);
    h.drag_at(start);
    h.step();
    for k in 1..=6 {
        h.hover_at(start + (marker - start) * k as f32 / 6.0);
        h.step();
    }
    h.drop_at(marker);
    h.step();
    let key = session(&h)
        .runner()
        .live()
        .key
        .flatten()
        .expect("the key is on");
    assert!(
        key.offset.abs() < 1.5e-3,
        "the key rests {:.2} mm from the marker",
        key.offset * 1e3
    );
    steps(&mut h, 3);
    let s = session(&h);
    let estimate = s.runner().last_report().unwrap().arms[0]
        .estimate
        .clone()
        .unwrap();
    assert_ne!(
        estimate.status,
        TrackStatus::Tracked,
        "the tracker still sees the marker"
    );
    assert!(estimate.loss.is_some());
    assert_eq!(
        s.runner().cycle().controller(0).unwrap().mode(),
        Mode::Predicted
    );
}

#[test]
fn the_main_layout_matches_its_snapshot() {
    let mut h = harness();
    steps(&mut h, 4);
    h.remove_cursor();
    h.run_steps(2);
    let options = SnapshotOptions::new().output_path(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/sandbox/snapshots"
    ));
    h.snapshot_options("main_layout", &options);
}

#[test]
fn a_recording_started_in_the_sandbox_reads_back_with_the_load_it_was_started_under() {
    use ctwin_sandbox::Command;
    let dir = std::env::temp_dir().join(format!("ctwin-sandbox-record-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let path = dir.join("sandbox.mcap");
    let mut session = Session::open(std::path::Path::new(SCENARIO), None).unwrap();
    session.apply(Command::Step).unwrap();
    session
        .apply(Command::LoadGrams {
            arm: 0,
            grams: 50.0,
        })
        .unwrap();
    session.apply(Command::Record(Some(path.clone()))).unwrap();
    for _ in 0..5 {
        session.apply(Command::Step).unwrap();
    }
    session.apply(Command::Record(None)).unwrap();
    // Frames after the recording closed are not in it.
    session.apply(Command::Step).unwrap();
    let recorded = ctwin_scenarios::replay::reader::read_recording(&path).expect("it reads back");
    assert_eq!(recorded.setup.scenario, "cube-120g-closed");
    let load = recorded.setup.arms[0]
        .load
        .as_ref()
        .expect("the load is recorded");
    assert!(
        (load.tip_mass_kg - 0.05).abs() < 1e-12,
        "{} kg",
        load.tip_mass_kg
    );
    assert_eq!(recorded.frames.len(), 5);
    assert_eq!(recorded.cycles[0].len(), 5);
    // What the sandbox saw replays through the identical tracker and controllers.
    let replayed = ctwin_scenarios::replay::replay(&path).expect("it replays");
    assert_eq!(replayed.frames, 5);
    assert_eq!(replayed.frames_with_images, 5);
    println!("replay of the sandbox's recording: {:?}", replayed.arms[0]);
    // The recording starts a frame into the run, so the replayed tracker starts without the
    // live one's memory of the marker: the same decisions, poses within a few µm.
    assert_eq!(replayed.arms[0].frames_compared, 5);
    assert_eq!(replayed.arms[0].vision_presence_differs, 0);
    assert_eq!(replayed.arms[0].mode_differs, 0);
    assert!(replayed.arms[0].vision_position_mm.max < 0.01);
    // A second recording onto the same file is refused, not overwritten.
    let err = session
        .apply(Command::Record(Some(path.clone())))
        .unwrap_err();
    assert!(err.to_string().contains("exists"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_commands_are_refused_with_a_reason_and_change_nothing() {
    use ctwin_sandbox::Command;
    let mut session = Session::open(std::path::Path::new(SCENARIO), None).unwrap();
    session.apply(Command::Step).unwrap();
    let before = session.runner().twin().arms()[0].sim().load().tip_mass;
    for (command, why) in [
        (
            Command::LoadGrams {
                arm: 0,
                grams: f64::NAN,
            },
            "0–1000 g",
        ),
        (
            Command::LoadGrams {
                arm: 0,
                grams: -5.0,
            },
            "0–1000 g",
        ),
        (
            Command::LoadGrams {
                arm: 3,
                grams: 10.0,
            },
            "no arm 3",
        ),
        (Command::Speed(-1.0), "speed"),
        (Command::Noise(1.0), "read noise"),
        (Command::Blur(f64::INFINITY), "defocus"),
        (
            Command::Load("no/such/scenario.toml".into()),
            "no/such/scenario.toml",
        ),
    ] {
        let err = session.apply(command.clone()).unwrap_err();
        assert!(format!("{err:#}").contains(why), "{command:?}: {err:#}");
    }
    assert_eq!(
        session.runner().twin().arms()[0].sim().load().tip_mass,
        before
    );
    assert_eq!(session.runner().frame(), 1);
}

#[test]
fn the_suture_and_two_arm_scenarios_run_in_the_sandbox() {
    use ctwin_sandbox::Command;
    for file in [
        "../scenarios/scenarios/suture-grape.toml",
        "../scenarios/scenarios/two-arm-cube-closed.toml",
    ] {
        let mut session = Session::open(std::path::Path::new(file), None).unwrap();
        for _ in 0..3 {
            session.apply(Command::Step).unwrap();
        }
        let s = session.snapshot(true).unwrap();
        assert_eq!(s.frame, 3, "{file}");
        assert_eq!(s.arms.len(), 2, "{file}");
        assert!(s.views.is_some(), "{file}: no views");
        assert_eq!(s.history.iter().map(Vec::len).collect::<Vec<_>>(), [3, 3]);
    }
}

/// Views drawn on their own thread (as behind a window on a software adapter) are the views
/// drawn in line, pixel for pixel (on their own device, from the frame's scene, pose and
/// seed), and the session picks them up when they are done.
#[test]
fn views_drawn_apart_equal_the_views_drawn_in_line() {
    use ctwin_sandbox::Command;
    let open = || Session::open(std::path::Path::new(SCENARIO), None).unwrap();
    let (mut inline, mut apart) = (open(), open());
    assert!(apart.draw_views_apart());
    for s in [&mut inline, &mut apart] {
        for _ in 0..3 {
            s.apply(Command::Step).unwrap();
        }
    }
    let expected = inline.snapshot(true).unwrap();
    apart.snapshot(true).unwrap();
    let started = std::time::Instant::now();
    while !apart.views_drawn() {
        assert!(
            started.elapsed() < std::time::Duration::from_secs(60),
            "no views"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    // Both pictures, possibly in two pick-ups.
    let mut got = apart.snapshot(false).unwrap();
    while got.orbit_view.is_none() {
        assert!(started.elapsed() < std::time::Duration::from_secs(60));
        std::thread::sleep(std::time::Duration::from_millis(20));
        got = apart.snapshot(false).unwrap();
    }
    assert_eq!(got.frame, 3);
    let images = |s: &ctwin_sandbox::Snapshot| s.views.as_ref().unwrap().images.clone().unwrap();
    let (want, have) = (images(&expected), images(&got));
    assert!(
        *want[0] == *have[0] && *want[1] == *have[1],
        "endoscope views differ"
    );
    assert!(
        **expected.orbit_view.as_ref().unwrap() == **got.orbit_view.as_ref().unwrap(),
        "3-D views differ"
    );
}
