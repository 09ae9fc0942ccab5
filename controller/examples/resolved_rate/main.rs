//! A lab's own controller in ctwin's identical cycle: a minimal resolved-rate P controller
//! (`law.rs`), registered by name, beside the paper's PD law and ctwin's `tracking` on the same
//! bench (ray-cast frames, an in-memory arm whose geometry differs from the model).
//!
//! `cargo run --release -p ctwin-controller --example resolved_rate`

#[path = "../common/mod.rs"]
mod common;
mod law;

use ctwin_controller::control::ControlLaw;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    law::register();
    for figures in compare(&[ControlLaw::PaperPd, ControlLaw::Tracking])? {
        println!("{}", common::line(&figures));
    }
    Ok(())
}

/// The bench once round its square (4.5 s) under the plug-in, then under each built-in law.
fn compare(
    built_in: &[ControlLaw],
) -> Result<Vec<common::DemoFigures>, Box<dyn std::error::Error>> {
    let mut out = vec![common::run(
        common::arm_setup(Some(law::NAME)),
        None,
        4.5,
        0.0..0.0,
    )?];
    for law in built_in {
        let mut setup = common::arm_setup(None);
        setup.config.law = *law;
        out.push(common::run(setup, None, 4.5, 0.0..0.0)?);
    }
    Ok(out)
}

#[test]
fn the_plug_in_closes_the_loop_in_the_identical_cycle() {
    law::register();
    let figures = compare(&[ControlLaw::PaperPd]).unwrap();
    for f in &figures {
        eprintln!("{}", common::line(f));
    }
    let (ours, paper) = (&figures[0], &figures[1]);
    assert_eq!(ours.law, "resolved_rate");
    assert_eq!(paper.law, "paper_pd");
    // Closed loop throughout, and the model's millimetres of error gone: what is left is
    // what a P law of 6/s lags a 6 mm/s target by (1 mm), as for the paper's law.
    assert_eq!(ours.open_loop_frames, 0);
    assert!(ours.position[0] < 1.2e-3, "{:?}", ours.position);
}
