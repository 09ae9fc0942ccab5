//! No circles of files inside any crate (docs/architecture.md, "Layers"): when file A uses an
//! item of file B, B uses nothing of A's, directly or around a loop. Shared types (errors,
//! ids) live below the modules that share them. Read from the source text by
//! `ctwin_tests::module_graph`; first checked on small crates written here, whose circles are
//! known, then on every crate root of the workspace.

use ctwin_tests::module_graph::{self, ModuleGraph};
use std::path::{Path, PathBuf};

/// Write `files` (path under `src`, text) as a crate in a fresh folder; its `src/lib.rs`.
fn write_crate(tag: &str, files: &[(&str, &str)]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ctwin-module-graph-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for (path, text) in files {
        let file = dir.join("src").join(path);
        std::fs::create_dir_all(file.parent().unwrap()).unwrap();
        std::fs::write(file, text).unwrap();
    }
    dir.join("src/lib.rs")
}

fn circles_of(root: &Path) -> Vec<Vec<String>> {
    ModuleGraph::of_crate(root)
        .unwrap()
        .circles()
        .into_iter()
        .map(|c| c.iter().map(|p| p.display().to_string()).collect())
        .collect()
}

#[test]
fn the_reader_finds_a_circle_through_a_reexport_and_nested_modules() {
    let root = write_crate(
        "circle",
        &[
            ("lib.rs", "mod a;\npub mod b;\npub use a::Alpha as Aleph;\n"),
            (
                "a.rs",
                "use crate::b::inner::Beta;\npub struct Alpha(Beta);\n",
            ),
            ("b/mod.rs", "pub mod inner;\n"),
            // `crate::Aleph` is a re-export: the use is of `a.rs`, closing a → b/inner → a.
            (
                "b/inner.rs",
                "pub struct Beta;\nfn f() -> Option<crate::Aleph> { None }\n",
            ),
        ],
    );
    assert_eq!(
        circles_of(&root),
        vec![vec!["a.rs".to_string(), "b/inner.rs".to_string()]]
    );
}

#[test]
fn the_reader_ignores_comments_strings_tests_and_other_crates() {
    let root = write_crate(
        "clean",
        &[
            ("lib.rs", "mod a;\nmod b;\n"),
            (
                "a.rs",
                "use super::b::{Beta, passed};\npub struct Alpha(Beta);\n",
            ),
            (
                "b.rs",
                "pub fn passed() {}\n//! See [`crate::a::Alpha`].\npub struct Beta;\n\
                 const S: &str = \"crate::a::Alpha\";\nconst C: char = '\"';\n\
                 fn g<'x>(_: &'x str) -> std::option::Option<other_crate::a::Alpha> { None }\n\
                 #[cfg(test)]\nmod tests {\n    use crate::a::Alpha;\n}\n",
            ),
        ],
    );
    assert!(circles_of(&root).is_empty(), "{:?}", circles_of(&root));
    // The same use outside the test module is a circle.
    let root = write_crate(
        "dirty",
        &[
            ("lib.rs", "mod a;\nmod b;\n"),
            ("a.rs", "use super::b::Beta;\npub struct Alpha(Beta);\n"),
            ("b.rs", "pub struct Beta;\nfn f(_: crate::a::Alpha) {}\n"),
        ],
    );
    assert_eq!(circles_of(&root).len(), 1);
}

/// Every crate root of the workspace: `src/lib.rs` and `src/main.rs` of each member.
fn crate_roots() -> Vec<PathBuf> {
    module_graph::crate_roots(&ctwin_tests::workspace_root())
        .unwrap()
        .into_iter()
        .flat_map(|(_, roots)| roots)
        .collect()
}

#[test]
fn no_crate_has_a_circle_of_files() {
    let roots = crate_roots();
    assert!(roots.len() >= 14, "found only {roots:?}");
    let mut found = Vec::new();
    for root in &roots {
        let graph = ModuleGraph::of_crate(root).unwrap();
        assert!(!graph.is_empty());
        for (circle, uses) in graph.circles().iter().zip(graph.circle_uses()) {
            let files: Vec<String> = circle.iter().map(|p| p.display().to_string()).collect();
            found.push(format!("{}: {}", root.display(), files.join(" ↔ ")));
            for (from, to, path) in uses {
                found.push(format!(
                    "    {} → {} ({path})",
                    from.display(),
                    to.display()
                ));
            }
        }
    }
    assert!(found.is_empty(), "circles of files:\n{}", found.join("\n"));
}

/// No crate is a ground floor that everything leans on: each holds at most a fifth of the
/// workspace's non-test lines (`scripts/house` prints the table).
#[test]
fn no_crate_holds_more_than_a_fifth_of_the_code() {
    let lines: std::collections::BTreeMap<String, usize> =
        module_graph::crate_roots(&ctwin_tests::workspace_root())
            .unwrap()
            .into_iter()
            .map(|(krate, roots)| {
                let n = roots
                    .iter()
                    .map(|r| ModuleGraph::of_crate(r).unwrap().non_test_lines())
                    .sum();
                (krate, n)
            })
            .collect();
    let total: usize = lines.values().sum();
    for (krate, n) in &lines {
        let share = *n as f64 / total as f64;
        assert!(
            share <= 0.20,
            "{krate} holds {n} of {total} non-test lines ({:.1} %)",
            100.0 * share
        );
    }
}
