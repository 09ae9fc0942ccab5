//! DESIGN.md §1 as a test: the controller runs on the real robot, so its dependency tree must
//! not contain the simulator, the renderer, wgpu or rapier; `sim` and `render` never depend
//! on each other.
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

#[test]
fn controller_depends_on_no_simulator_renderer_or_gpu() {
    let g = graph();
    assert_free_of(
        &g,
        "ctwin-controller",
        &[
            "ctwin-sim",
            "ctwin-render",
            "ctwin-scenarios",
            "wgpu",
            "rapier3d",
            "egui",
            "ctwin-hil",
            "zenoh",
        ],
    );
    assert!(g.closure("ctwin-controller").contains("ctwin-assets"));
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
            "ctwin-scenarios",
            "wgpu",
            "rapier3d",
        ],
    );
    let deps = g.closure("ctwin-hil");
    assert!(deps.contains("ctwin-controller") && deps.contains("zenoh"));
}

#[test]
fn sim_and_render_do_not_depend_on_each_other() {
    let g = graph();
    assert_free_of(
        &g,
        "ctwin-sim",
        &["ctwin-render", "ctwin-scenarios", "wgpu"],
    );
    assert_free_of(
        &g,
        "ctwin-render",
        &["ctwin-sim", "ctwin-scenarios", "rapier3d"],
    );
    assert_free_of(
        &g,
        "ctwin-assets",
        &["ctwin-controller", "ctwin-sim", "ctwin-render"],
    );
}

#[test]
fn scenarios_wire_everything() {
    let g = graph();
    let deps = g.closure("ctwin-scenarios");
    for needed in [
        "ctwin-assets",
        "ctwin-controller",
        "ctwin-sim",
        "ctwin-render",
    ] {
        assert!(
            deps.contains(needed),
            "ctwin-scenarios should depend on {needed}"
        );
    }
}
