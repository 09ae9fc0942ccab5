//! A lab's own marker tracker in ctwin's identical cycle: ctwin's tracker wrapped with a
//! constant-velocity predictor (`source.rs`), registered by name, against ctwin's tracker alone
//! on the same bench with the marker hidden for 0.2 s (ray-cast frames, an in-memory arm whose
//! geometry differs from the model, the paper's PD law).
//!
//! `cargo run --release -p ctwin-controller --example predictive_tracker`

#[path = "../common/mod.rs"]
mod common;
mod source;

use ctwin_controller::plugin::build_marker_source;
use ctwin_geometry::camera::StereoRig;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    source::register();
    let (ours, plain) = compare()?;
    println!("with the predictor:    {}", common::line(&ours));
    println!("ctwin's tracker alone: {}", common::line(&plain));
    Ok(())
}

/// 3 s of the bench, the marker hidden from 2.0 to 2.2 s, with the predictor and without.
fn compare() -> Result<(common::DemoFigures, common::DemoFigures), Box<dyn std::error::Error>> {
    let run = |name: Option<&str>| -> Result<common::DemoFigures, Box<dyn std::error::Error>> {
        let setup = common::arm_setup(None);
        let source = build_marker_source(
            name,
            StereoRig::default_endoscope(),
            std::slice::from_ref(&setup.marker),
            Default::default(),
        )?;
        common::run(setup, Some(source), 3.0, 2.0..2.2)
    };
    Ok((run(Some(source::NAME))?, run(None)?))
}

#[test]
fn the_predictor_bridges_a_short_occlusion_in_the_identical_cycle() {
    source::register();
    let (ours, plain) = compare().unwrap();
    eprintln!("with the predictor:    {}", common::line(&ours));
    eprintln!("ctwin's tracker alone: {}", common::line(&plain));
    // ctwin's tracker alone loses the 12 hidden frames (the controller predicts by eq. 10);
    // with the predictor most are fed back as vision (the jump gate may still refuse a
    // prediction that the turn has carried off), and the loop does no worse for it.
    assert!(
        ours.closed_loop_frames >= plain.closed_loop_frames + 6,
        "{} vs {}",
        ours.closed_loop_frames,
        plain.closed_loop_frames
    );
    assert!(
        ours.position[0] < plain.position[0] + 0.1e-3,
        "{:?}",
        ours.position
    );
}
