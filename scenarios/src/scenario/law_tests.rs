//! The control law and the marker source a scenario names, and `--law` over them.

use super::tests::GOOD;
use super::*;
use ctwin_controller::control::ControlLaw;
use std::path::Path;

#[test]
fn the_law_is_the_papers_unless_the_file_or_the_command_line_says() {
    let s = parse_scenario(GOOD, Path::new("t.toml")).unwrap();
    assert_eq!(s.arms[0].control.law, ControlLaw::PaperPd);
    assert_eq!(s.law().as_deref(), Some("paper_pd"));
    let mut s = parse_scenario(
        &GOOD.replace("mode = \"closed\"", "mode = \"closed\"\nlaw = \"tracking\""),
        Path::new("t.toml"),
    )
    .unwrap();
    assert_eq!(s.arms[0].control.law, ControlLaw::Tracking);
    assert_eq!(s.arms[0].controller, None);
    assert_eq!(
        s.loop_spec(true, None).arms[0].control.law,
        s.arms[0].control.law
    );
    s.set_law("paper_pd").unwrap();
    assert_eq!(s.law().as_deref(), Some("paper_pd"));
    assert!(s.set_law("nope").unwrap_err().contains("known:"));
    let s = parse_scenario(
        &format!("{GOOD}\n[tracker]\nsource = \"ctwin\"\n"),
        Path::new("t.toml"),
    )
    .unwrap();
    assert_eq!(s.marker_source, None);
}
