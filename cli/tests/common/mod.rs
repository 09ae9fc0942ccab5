//! Helpers of the CLI tests: the `ctwin` binary as a user calls it.
#![allow(dead_code)] // each test binary uses a part of these

use std::process::{Command, Output};

/// Run `ctwin` with `args`.
pub fn ctwin(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ctwin"))
        .args(args)
        .output()
        .expect("ctwin runs")
}

/// Its stdout as JSON.
pub fn json_of(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

/// The lines of stderr a user reads (without the Vulkan loader's environment warning).
pub fn stderr_lines(out: &Output) -> Vec<String> {
    String::from_utf8_lossy(&out.stderr)
        .lines()
        .filter(|l| !l.contains("XDG_RUNTIME_DIR"))
        .map(str::to_string)
        .collect()
}
