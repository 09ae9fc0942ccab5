//! `ctwin sandbox` without a window: what it says when it cannot open one.

use crate::common::stderr_lines;
use std::process::Command;

#[test]
fn without_a_display_it_says_so_in_one_line_and_exits_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_ctwin"))
        .args([
            "sandbox",
            "--scenario",
            "../scenarios/scenarios/cube-120g-closed.toml",
        ])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let lines = stderr_lines(&out);
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert!(lines[0].contains("display"), "{lines:?}");
}

#[test]
fn a_screenshot_needs_its_frame_count() {
    let out = Command::new(env!("CARGO_BIN_EXE_ctwin"))
        .args(["sandbox", "--screenshot", "x.png"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr_lines(&out)[0].contains("--frames"),
        "{:?}",
        stderr_lines(&out)
    );
}
