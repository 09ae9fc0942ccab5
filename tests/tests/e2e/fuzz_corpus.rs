//! The fuzzers' corpus and every crash they found, replayed through the fuzz targets' own
//! bodies (`ctwin_tests::fuzz_targets`): what once crashed stays fixed, and CI runs the grown
//! corpus without libFuzzer.

use ctwin_tests::fuzz_targets::TARGETS;
use ctwin_tests::workspace_root;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;

/// The inputs of `target`: its corpus and its kept crashes, in name order.
fn inputs(target: &str) -> Vec<PathBuf> {
    let fuzz = workspace_root().join("fuzz");
    let mut files = Vec::new();
    for folder in ["corpus", "regressions"] {
        let dir = fuzz.join(folder).join(target);
        if let Ok(entries) = std::fs::read_dir(&dir) {
            files.extend(
                entries
                    .filter_map(Result::ok)
                    .map(|e| e.path())
                    .filter(|p| p.is_file()),
            );
        }
    }
    files.sort();
    files
}

#[test]
fn every_corpus_and_regression_input_runs_without_a_panic() {
    let mut failures = Vec::new();
    for (target, body) in TARGETS {
        let files = inputs(target);
        assert!(
            !files.is_empty(),
            "fuzz target {target} has no corpus in fuzz/corpus/{target}"
        );
        for path in files {
            let bytes = std::fs::read(&path).expect("corpus file readable");
            if catch_unwind(AssertUnwindSafe(|| body(&bytes))).is_err() {
                failures.push(path.display().to_string());
            }
        }
    }
    assert!(
        failures.is_empty(),
        "fuzz inputs that panic:\n{}",
        failures.join("\n")
    );
}

#[test]
fn every_fuzz_target_has_a_binary_and_the_binaries_name_only_known_targets() {
    let dir = workspace_root().join("fuzz/fuzz_targets");
    let mut binaries: Vec<String> = std::fs::read_dir(&dir)
        .expect("fuzz/fuzz_targets exists")
        .filter_map(Result::ok)
        .filter_map(|e| {
            e.path()
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
        })
        .collect();
    binaries.sort();
    let mut names: Vec<String> = TARGETS.iter().map(|(n, _)| n.to_string()).collect();
    names.sort();
    assert_eq!(binaries, names);
    for name in &names {
        let body = std::fs::read_to_string(dir.join(format!("{name}.rs"))).unwrap();
        assert!(
            body.contains(&format!("ctwin_tests::fuzz_targets::{name}(data)")),
            "fuzz/fuzz_targets/{name}.rs does not call its body"
        );
    }
}
