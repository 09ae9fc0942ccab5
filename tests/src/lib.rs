//! Headless end-to-end tests of ctwin; the tests live in `tests/tests/e2e/` (one binary). This library holds
//! helpers they share.
#![deny(missing_docs)]

pub mod fuzz_targets;
pub mod module_graph;

use std::path::PathBuf;

/// The workspace root (the folder holding the top-level `Cargo.toml`).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits inside the workspace")
        .to_path_buf()
}
