//! docs/design.md §1 as a test. Every arrow between ctwin's crates points down its layers
//! (geometry, assets; tracker; controller; sim, render, hil; twin; scenarios; identify, eval,
//! sandbox; cli and tests), so
//! the graph has no cycle and each crate builds without anything above it. The controller runs
//! on the real robot: its tree holds no simulator, renderer, wgpu, rapier or transport. `sim`
//! and `render` never depend on each other; only the twin wires them. The GUI stack (eframe,
//! winit, egui) lives in the sandbox and the command-line stack (clap, indicatif, plotters) in
//! the CLI: what the end-to-end tests and the fuzz targets link holds neither.
//!
//! Reads the resolved graph from `cargo metadata` (the same resolution cargo builds with) and
//! walks each crate's normal (non-dev, non-build) dependencies transitively.

use serde_json::Value;
use std::collections::{BTreeSet, HashMap};
use std::process::Command;

struct Graph {
    /// package id → (name, normal-dependency ids)
    nodes: HashMap<String, (String, Vec<String>)>,
    id_of: HashMap<String, String>,
}

fn graph() -> Graph {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--filter-platform",
            &host_triple(),
        ])
        .current_dir(ctwin_tests::workspace_root())
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: HashMap<String, String> = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["id"].as_str().unwrap().to_string(),
                p["name"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let mut nodes = HashMap::new();
    for node in meta["resolve"]["nodes"].as_array().unwrap() {
        let id = node["id"].as_str().unwrap().to_string();
        let deps = node["deps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|k| k["kind"].is_null())
            })
            .map(|d| d["pkg"].as_str().unwrap().to_string())
            .collect();
        nodes.insert(id.clone(), (names[&id].clone(), deps));
    }
    let id_of = names
        .iter()
        .map(|(id, name)| (name.clone(), id.clone()))
        .collect();
    Graph { nodes, id_of }
}

/// The host target triple, so that only the dependencies built here are resolved.
fn host_triple() -> String {
    let out = Command::new("rustc")
        .arg("-vV")
        .output()
        .expect("rustc runs");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: "))
        .expect("rustc -vV names the host")
        .trim()
        .to_string()
}

impl Graph {
    fn closure(&self, name: &str) -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut stack = vec![self.id_of[name].clone()];
        let mut names = BTreeSet::new();
        while let Some(id) = stack.pop() {
            if !seen.insert(id.clone()) {
                continue;
            }
            let (n, deps) = &self.nodes[&id];
            names.insert(n.clone());
            stack.extend(deps.iter().cloned());
        }
        names.remove(name);
        names
    }
}

fn assert_free_of(g: &Graph, krate: &str, forbidden: &[&str]) {
    let deps = g.closure(krate);
    for f in forbidden {
        assert!(
            !deps.contains(*f),
            "{krate} must not depend on {f}, but its tree holds it"
        );
    }
}

/// ctwin's crates by layer: a crate may depend only on crates of lower layers.
const LAYERS: &[(&str, u32)] = &[
    ("ctwin-geometry", 0),
    ("ctwin-assets", 0),
    ("ctwin-tracker", 1),
    ("ctwin-controller", 2),
    ("ctwin-sim", 3),
    ("ctwin-render", 3),
    ("ctwin-hil", 3),
    ("ctwin-twin", 4),
    ("ctwin-scenarios", 5),
    ("ctwin-identify", 6),
    ("ctwin-eval", 6),
    ("ctwin-sandbox", 6),
    ("ctwin-cli", 7),
    ("ctwin-tests", 7),
];

/// The window toolkit and its GUI stack: only the sandbox (and the CLI above it) may hold them.
const GUI: &[&str] = &[
    "eframe",
    "winit",
    "egui",
    "egui_plot",
    "egui-winit",
    "egui-wgpu",
];

/// The command line's stack: only the CLI may hold it.
const CLI: &[&str] = &["clap", "indicatif", "plotters"];

#[test]
fn every_arrow_between_ctwin_crates_points_to_a_lower_layer() {
    let g = graph();
    let layer: HashMap<&str, u32> = LAYERS.iter().copied().collect();
    let members: BTreeSet<String> = g
        .nodes
        .values()
        .map(|(n, _)| n.clone())
        .filter(|n| n.starts_with("ctwin-"))
        .collect();
    let listed: BTreeSet<String> = LAYERS.iter().map(|(n, _)| n.to_string()).collect();
    assert_eq!(members, listed, "every ctwin crate has a layer here");
    for (name, deps) in g.nodes.values() {
        let Some(&from) = layer.get(name.as_str()) else {
            continue;
        };
        for d in deps {
            let to_name = &g.nodes[d].0;
            if let Some(&to) = layer.get(to_name.as_str()) {
                assert!(
                    to < from,
                    "{name} (layer {from}) depends on {to_name} (layer {to}): arrows point down"
                );
            }
        }
    }
}

/// The geometry is the ground floor; the tracker stands on it and the marker designs alone.
#[test]
fn geometry_depends_on_no_ctwin_crate_and_the_tracker_on_geometry_and_assets_alone() {
    let g = graph();
    let ctwin = |krate: &str| -> BTreeSet<String> {
        g.closure(krate)
            .into_iter()
            .filter(|n| n.starts_with("ctwin-"))
            .collect()
    };
    assert!(
        ctwin("ctwin-geometry").is_empty(),
        "{:?}",
        ctwin("ctwin-geometry")
    );
    assert_eq!(
        ctwin("ctwin-tracker"),
        BTreeSet::from(["ctwin-assets".to_string(), "ctwin-geometry".to_string()])
    );
    for krate in ["ctwin-geometry", "ctwin-tracker"] {
        assert_free_of(&g, krate, &["wgpu", "rapier3d", "zenoh", "egui", "mcap"]);
    }
}

#[test]
fn controller_depends_on_no_simulator_renderer_or_gpu() {
    let g = graph();
    assert_free_of(
        &g,
        "ctwin-controller",
        &[
            "ctwin-sim",
            "ctwin-render",
            "ctwin-twin",
            "ctwin-scenarios",
            "wgpu",
            "rapier3d",
            "egui",
            "ctwin-hil",
            "zenoh",
        ],
    );
    let controller = g.closure("ctwin-controller");
    for needed in ["ctwin-assets", "ctwin-geometry", "ctwin-tracker"] {
        assert!(
            controller.contains(needed),
            "ctwin-controller should depend on {needed}"
        );
    }
}

#[test]
fn the_transport_depends_on_the_controller_and_never_on_the_twin() {
    let g = graph();
    assert_free_of(
        &g,
        "ctwin-hil",
        &[
            "ctwin-sim",
            "ctwin-render",
            "ctwin-twin",
            "ctwin-scenarios",
            "wgpu",
            "rapier3d",
        ],
    );
    let deps = g.closure("ctwin-hil");
    assert!(deps.contains("ctwin-controller") && deps.contains("zenoh"));
}

#[test]
fn sim_and_render_do_not_depend_on_each_other_and_the_twin_wires_them() {
    let g = graph();
    assert_free_of(&g, "ctwin-sim", &["ctwin-render", "ctwin-twin", "wgpu"]);
    assert_free_of(&g, "ctwin-render", &["ctwin-sim", "ctwin-twin", "rapier3d"]);
    assert_free_of(
        &g,
        "ctwin-assets",
        &["ctwin-controller", "ctwin-sim", "ctwin-render"],
    );
    let twin = g.closure("ctwin-twin");
    for needed in ["ctwin-controller", "ctwin-sim", "ctwin-render"] {
        assert!(
            twin.contains(needed),
            "ctwin-twin should depend on {needed}"
        );
    }
    assert_free_of(
        &g,
        "ctwin-twin",
        &["ctwin-hil", "zenoh", "mcap", "foxglove"],
    );
}

#[test]
fn only_the_sandbox_holds_the_gui_and_only_the_cli_the_command_line_stack() {
    let g = graph();
    for krate in [
        "ctwin-assets",
        "ctwin-controller",
        "ctwin-sim",
        "ctwin-render",
        "ctwin-hil",
        "ctwin-twin",
        "ctwin-scenarios",
        "ctwin-identify",
        "ctwin-eval",
        "ctwin-tests",
    ] {
        assert_free_of(&g, krate, GUI);
        assert_free_of(&g, krate, CLI);
    }
    assert_free_of(&g, "ctwin-sandbox", CLI);
    assert!(g.closure("ctwin-sandbox").contains("eframe"));
    let cli = g.closure("ctwin-cli");
    assert!(cli.contains("clap") && cli.contains("ctwin-sandbox"));
}

/// The fuzz workspace links the `tests` crate's bodies and libFuzzer, nothing else; the test
/// above keeps the GUI and the command line out of `tests`, so out of the fuzz targets too.
#[test]
fn the_fuzz_targets_depend_only_on_the_tests_crate_and_libfuzzer() {
    let manifest = std::fs::read_to_string(ctwin_tests::workspace_root().join("fuzz/Cargo.toml"))
        .expect("fuzz/Cargo.toml is readable");
    let mut deps = BTreeSet::new();
    let mut in_deps = false;
    for line in manifest.lines().map(str::trim) {
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
        } else if in_deps && let Some((name, _)) = line.split_once('=') {
            deps.insert(name.trim().to_string());
        }
    }
    assert_eq!(
        deps,
        BTreeSet::from(["ctwin-tests".to_string(), "libfuzzer-sys".to_string()])
    );
}

#[test]
fn scenarios_run_the_twin_and_the_tests_reach_every_library() {
    let g = graph();
    let deps = g.closure("ctwin-scenarios");
    for needed in [
        "ctwin-assets",
        "ctwin-controller",
        "ctwin-sim",
        "ctwin-render",
        "ctwin-twin",
        "ctwin-hil",
    ] {
        assert!(
            deps.contains(needed),
            "ctwin-scenarios should depend on {needed}"
        );
    }
    let tests = g.closure("ctwin-tests");
    for needed in ["ctwin-scenarios", "ctwin-identify", "ctwin-eval"] {
        assert!(
            tests.contains(needed),
            "ctwin-tests should depend on {needed}"
        );
    }
}
