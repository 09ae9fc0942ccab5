//! The graph of files inside one crate: which source file uses an item of which other, read
//! from the source text. The end-to-end test `module_cycles` fails on any circle in it, and
//! `scripts/house` prints the circles and the crates' shares.
//!
//! A file uses another when a path in its non-test code (a `use`, or `a::b::Item` in an
//! expression or a type) resolves to an item of the other: `crate::`, `super::`, `self::` and
//! child-module paths are followed down the module tree, and through `pub use` re-exports to
//! the file that defines the item. Comments, strings and test-only items (`cfg(test)`) are not read.
//! A module and the modules inside it are one unit: the parent gathers its children and the
//! children use what the parent shares (`super::`), as Rust splits a long module; the rule is
//! about files side by side (siblings, cousins), whose uses must point one way.
//! This is text, not a compiler: a macro-generated path is invisible, and an item defined
//! inline (`mod x { … }`) belongs to the file it is written in.

mod source_text;

use source_text::{
    declared_modules, is_ident, item_len, paths, reexports, strip_comments_and_strings, strip_tests,
};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// One source file of a crate, as a module.
#[derive(Clone, Debug)]
struct ModuleFile {
    /// The module path from the crate root (`[]` for `lib.rs`).
    path: Vec<String>,
    /// The file, relative to the crate's `src`.
    file: PathBuf,
    /// The code, without comments, strings and test items.
    code: String,
    /// Child modules declared in it (non-test).
    children: BTreeSet<String>,
    /// Names it re-exports (`pub use a::b::X` → `X` ↦ `a::b::X`, as written).
    reexports: BTreeMap<String, Vec<String>>,
}

/// The files of one crate root and the uses between them.
#[derive(Debug)]
pub struct ModuleGraph {
    files: Vec<ModuleFile>,
    /// `edges[i]`: the files file `i` uses.
    edges: Vec<BTreeSet<usize>>,
    /// One path, as written, behind each edge `(i, j)`.
    witness: BTreeMap<(usize, usize), String>,
}

impl ModuleGraph {
    /// The graph of the crate whose root file is `root` (`src/lib.rs`, `src/main.rs`).
    pub fn of_crate(root: &Path) -> std::io::Result<Self> {
        let src = root.parent().unwrap_or(Path::new(".")).to_path_buf();
        let mut files = Vec::new();
        let mut stack = vec![(Vec::<String>::new(), root.to_path_buf(), true)];
        while let Some((path, file, owns_dir)) = stack.pop() {
            let text = std::fs::read_to_string(&file)
                .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", file.display())))?;
            let code = strip_tests(&strip_comments_and_strings(&text));
            let children = declared_modules(&code);
            let dir = if owns_dir {
                file.parent().unwrap().to_path_buf()
            } else {
                file.with_extension("")
            };
            for child in &children {
                let flat = dir.join(format!("{child}.rs"));
                let nested = dir.join(child).join("mod.rs");
                let (child_file, owns) = if flat.exists() {
                    (flat, false)
                } else {
                    (nested, true)
                };
                let mut child_path = path.clone();
                child_path.push(child.clone());
                stack.push((child_path, child_file, owns));
            }
            let reexports = reexports(&code);
            files.push(ModuleFile {
                path,
                file: file.strip_prefix(&src).unwrap_or(&file).to_path_buf(),
                code,
                children,
                reexports,
            });
        }
        files.sort_by(|a, b| a.path.cmp(&b.path));
        let mut graph = Self {
            edges: vec![BTreeSet::new(); files.len()],
            witness: BTreeMap::new(),
            files,
        };
        graph.link();
        Ok(graph)
    }

    fn index_of(&self, path: &[String]) -> Option<usize> {
        self.files.iter().position(|f| f.path == path)
    }

    /// The file defining the item at the absolute path `path`, following re-exports.
    fn resolve(&self, path: &[String], depth: usize) -> Option<usize> {
        if depth > 8 {
            return None;
        }
        // The longest prefix that is a file's module.
        let (module, rest) = (0..=path.len())
            .rev()
            .find_map(|n| self.index_of(&path[..n]).map(|i| (i, &path[n..])))?;
        if let Some(name) = rest.first()
            && let Some(target) = self.files[module].reexports.get(name)
        {
            let base = &self.files[module].path;
            if let Some(mut absolute) = absolutise(base, &self.files[module].children, target) {
                absolute.extend(rest[1..].iter().cloned());
                if let Some(i) = self.resolve(&absolute, depth + 1) {
                    return Some(i);
                }
            }
        }
        Some(module)
    }

    fn link(&mut self) {
        for i in 0..self.files.len() {
            let file = &self.files[i];
            let mut targets = BTreeSet::new();
            for written in paths(&file.code) {
                let Some(absolute) = absolutise(&file.path, &file.children, &written) else {
                    continue;
                };
                if let Some(j) = self.resolve(&absolute, 0)
                    && !nested(&file.path, &self.files[j].path)
                    && !nested(&self.files[j].path, &file.path)
                {
                    targets.insert(j);
                    self.witness
                        .entry((i, j))
                        .or_insert_with(|| written.join("::"));
                }
            }
            self.edges[i] = targets;
        }
    }

    /// Every circle of files (a strongly connected set of two or more), each as its files.
    pub fn circles(&self) -> Vec<Vec<PathBuf>> {
        strongly_connected(&self.edges)
            .into_iter()
            .filter(|c| c.len() > 1)
            .map(|c| c.into_iter().map(|i| self.files[i].file.clone()).collect())
            .collect()
    }

    /// The uses inside each circle: `(from, to, a path from uses to)`, for a reader to
    /// decide which one to turn round.
    pub fn circle_uses(&self) -> Vec<Vec<(PathBuf, PathBuf, String)>> {
        strongly_connected(&self.edges)
            .into_iter()
            .filter(|c| c.len() > 1)
            .map(|c| {
                let mut uses = Vec::new();
                for &i in &c {
                    for &j in &self.edges[i] {
                        if c.contains(&j) {
                            uses.push((
                                self.files[i].file.clone(),
                                self.files[j].file.clone(),
                                self.witness[&(i, j)].clone(),
                            ));
                        }
                    }
                }
                uses
            })
            .collect()
    }

    /// Lines of the crate's non-test code (comments and docs included; test modules,
    /// test-only items and files only test code declares left out).
    pub fn non_test_lines(&self) -> usize {
        self.files.iter().map(|f| f.code.lines().count()).sum()
    }

    /// The functions of the non-test code longer than `limit` lines (signature to closing
    /// brace), as (file, name, lines), longest first.
    pub fn long_functions(&self, limit: usize) -> Vec<(PathBuf, String, usize)> {
        let mut out = Vec::new();
        for f in &self.files {
            let b = f.code.as_bytes();
            let mut search = 0;
            while let Some(found) = f.code[search..].find("fn ") {
                let at = search + found;
                search = at + 3;
                if at > 0 && is_ident(b[at - 1]) {
                    continue;
                }
                let name: String = f.code[at + 3..]
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                // The body: the first `{` at depth 0 of the signature's brackets, unless a `;`
                // (a trait's declaration) comes first.
                let mut depth = 0i32;
                let mut open = None;
                for (k, c) in f.code[at..].char_indices() {
                    match c {
                        '(' | '[' | '<' => depth += 1,
                        ')' | ']' | '>' => depth -= 1,
                        ';' if depth <= 0 => break,
                        '{' if depth <= 0 => {
                            open = Some(at + k);
                            break;
                        }
                        _ => {}
                    }
                }
                let Some(open) = open else { continue };
                let len = item_len(&f.code[open..]);
                let lines = f.code[at..open + len].lines().count();
                if lines > limit {
                    out.push((f.file.clone(), name, lines));
                }
            }
        }
        out.sort_by_key(|f| std::cmp::Reverse(f.2));
        out
    }

    /// How many files the crate root holds.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether it holds none (never, for a readable root).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
}

/// The crates of the workspace at `workspace` (each folder with a `Cargo.toml`), by folder
/// name, with their crate roots (`src/lib.rs`, `src/main.rs`, those that exist), in order.
pub fn crate_roots(workspace: &Path) -> std::io::Result<Vec<(String, Vec<PathBuf>)>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(workspace)? {
        let dir = entry?.path();
        if !dir.join("Cargo.toml").exists() {
            continue;
        }
        let roots: Vec<PathBuf> = ["src/lib.rs", "src/main.rs"]
            .iter()
            .map(|f| dir.join(f))
            .filter(|f| f.exists())
            .collect();
        if !roots.is_empty() {
            let name = dir
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .to_string();
            out.push((name, roots));
        }
    }
    out.sort();
    Ok(out)
}

/// Whether the module `inner` is `outer` or inside it.
fn nested(outer: &[String], inner: &[String]) -> bool {
    inner.starts_with(outer)
}

/// `written` (a path as it appears in the module at `base`) as a path from the crate root;
/// `None` for an external crate's or a local name's path.
fn absolutise(
    base: &[String],
    children: &BTreeSet<String>,
    written: &[String],
) -> Option<Vec<String>> {
    let first = written.first()?;
    let mut out: Vec<String> = match first.as_str() {
        "crate" => Vec::new(),
        "self" => base.to_vec(),
        "super" => {
            let mut b = base.to_vec();
            let mut k = 0;
            while written.get(k).is_some_and(|s| s == "super") {
                b.pop()?;
                k += 1;
            }
            b.extend(written[k..].iter().cloned());
            return Some(b);
        }
        name if children.contains(name) => {
            let mut b = base.to_vec();
            b.push(name.to_string());
            b.extend(written[1..].iter().cloned());
            return Some(b);
        }
        _ => return None,
    };
    out.extend(written[1..].iter().cloned());
    Some(out)
}

/// Tarjan's strongly connected components.
fn strongly_connected(edges: &[BTreeSet<usize>]) -> Vec<Vec<usize>> {
    struct State<'a> {
        edges: &'a [BTreeSet<usize>],
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on_stack: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        out: Vec<Vec<usize>>,
    }
    fn visit(s: &mut State, v: usize) {
        s.index[v] = Some(s.next);
        s.low[v] = s.next;
        s.next += 1;
        s.stack.push(v);
        s.on_stack[v] = true;
        for &w in s.edges[v].iter() {
            match s.index[w] {
                None => {
                    visit(s, w);
                    s.low[v] = s.low[v].min(s.low[w]);
                }
                Some(iw) if s.on_stack[w] => s.low[v] = s.low[v].min(iw),
                _ => {}
            }
        }
        if Some(s.low[v]) == s.index[v] {
            let mut component = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on_stack[w] = false;
                component.push(w);
                if w == v {
                    break;
                }
            }
            component.sort();
            s.out.push(component);
        }
    }
    let n = edges.len();
    let mut s = State {
        edges,
        index: vec![None; n],
        low: vec![0; n],
        on_stack: vec![false; n],
        stack: Vec::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in 0..n {
        if s.index[v].is_none() {
            visit(&mut s, v);
        }
    }
    s.out
}
