//! `scripts/house`: the crates' non-test lines and shares, their circles of files and their
//! functions over 80 lines, printed (an ignored test, so that it runs only when asked). Set
//! `CTWIN_HOUSE_ROOT` to read another checkout (a before for an after).

use ctwin_tests::module_graph::ModuleGraph;
use std::path::PathBuf;

/// Functions longer than this many lines are listed.
const LONG_FUNCTION_LINES: usize = 80;

#[test]
#[ignore = "a report: scripts/house prints it"]
fn house_report() {
    let root = std::env::var_os("CTWIN_HOUSE_ROOT")
        .map(PathBuf::from)
        .unwrap_or_else(ctwin_tests::workspace_root);
    let mut rows = Vec::new();
    for (name, roots) in ctwin_tests::module_graph::crate_roots(&root).unwrap() {
        if !roots.iter().any(|r| r.ends_with("src/lib.rs")) {
            continue;
        }
        let graphs: Vec<ModuleGraph> = roots
            .iter()
            .map(|r| ModuleGraph::of_crate(r).unwrap())
            .collect();
        let lines: usize = graphs.iter().map(|g| g.non_test_lines()).sum();
        let circles: Vec<String> = graphs
            .iter()
            .flat_map(|g| g.circles())
            .map(|c| {
                c.iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(" ↔ ")
            })
            .collect();
        let long: Vec<(PathBuf, String, usize)> = graphs
            .iter()
            .flat_map(|g| g.long_functions(LONG_FUNCTION_LINES))
            .collect();
        rows.push((name, lines, circles, long));
    }
    rows.sort_by_key(|r| std::cmp::Reverse(r.1));
    let total: usize = rows.iter().map(|r| r.1).sum();
    println!(
        "| crate | non-test lines | share | circles of files | functions > {LONG_FUNCTION_LINES} lines |"
    );
    println!("|---|---:|---:|---:|---:|");
    for (name, lines, circles, long) in &rows {
        println!(
            "| {name} | {lines} | {:.1} % | {} | {} |",
            100.0 * *lines as f64 / total as f64,
            circles.len(),
            long.len()
        );
    }
    println!(
        "| all | {total} | | {} | {} |",
        rows.iter().map(|r| r.2.len()).sum::<usize>(),
        rows.iter().map(|r| r.3.len()).sum::<usize>()
    );
    println!();
    for (name, _, circles, _) in &rows {
        for c in circles {
            println!("circle in {name}: {c}");
        }
    }
    println!();
    let mut long: Vec<_> = rows
        .iter()
        .flat_map(|(name, _, _, long)| long.iter().map(move |l| (name, l)))
        .collect();
    long.sort_by_key(|l| std::cmp::Reverse(l.1.2));
    for (name, (file, function, lines)) in long {
        println!("{lines:4} lines  {name}/src/{}  {function}", file.display());
    }
}
