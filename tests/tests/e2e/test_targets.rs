//! Libraries built without their unit-test harness (`[lib] test = false`, which spares CI
//! building and linking a harness of the whole twin for nothing) must hold no unit test: one
//! added there would never run.

use ctwin_tests::workspace_root;
use std::path::Path;

/// The workspace members whose `[lib]` says `test = false`.
fn libraries_without_a_harness() -> Vec<String> {
    let root = workspace_root();
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).expect("workspace manifest");
    let members: Vec<String> = manifest
        .split_once("members = [")
        .and_then(|(_, rest)| rest.split_once(']'))
        .map(|(list, _)| {
            list.split(',')
                .map(|m| m.trim().trim_matches('"').to_string())
                .filter(|m| !m.is_empty())
                .collect()
        })
        .expect("a members list");
    members
        .into_iter()
        .filter(|m| {
            let text = std::fs::read_to_string(root.join(m).join("Cargo.toml")).unwrap();
            let mut in_lib = false;
            text.lines().any(|l| {
                let l = l.trim();
                if l.starts_with('[') {
                    in_lib = l == "[lib]";
                }
                in_lib && l.replace(' ', "") == "test=false"
            })
        })
        .collect()
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("a source folder").flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn a_library_without_a_test_harness_holds_no_unit_test() {
    let without = libraries_without_a_harness();
    assert!(
        without.iter().any(|m| m == "twin"),
        "the twin's library is one of them: {without:?}"
    );
    let mut offenders = Vec::new();
    for member in &without {
        let mut files = Vec::new();
        rust_files(&workspace_root().join(member).join("src"), &mut files);
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            if text.contains("#[test]") || text.contains("#[cfg(test)]") {
                offenders.push(f.display().to_string());
            }
        }
    }
    assert!(
        offenders.is_empty(),
        "unit tests in a library built with `test = false` never run: {offenders:?}"
    );
}
