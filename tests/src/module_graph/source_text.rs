//! The source text as the module graph reads it: comments, strings and test-only items
//! blanked out, the modules a file declares, its `use` trees and the paths it writes.

use std::collections::{BTreeMap, BTreeSet};

/// The code with comments (doc comments too), string and char literals blanked; every line
/// break stays, so lines count as in the file.
pub(super) fn strip_comments_and_strings(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            b'/' if b.get(i + 1) == Some(&b'*') => {
                let mut depth = 0;
                while i < b.len() {
                    if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
                        depth += 1;
                        i += 2;
                    } else if b[i] == b'*' && b.get(i + 1) == Some(&b'/') {
                        depth -= 1;
                        i += 2;
                        if depth == 0 {
                            break;
                        }
                    } else {
                        if b[i] == b'\n' {
                            out.push('\n');
                        }
                        i += 1;
                    }
                }
            }
            b'r' if (b.get(i + 1) == Some(&b'"') || b.get(i + 1) == Some(&b'#'))
                && (i == 0 || !is_ident(b[i - 1])) =>
            {
                let mut j = i + 1;
                let mut hashes = 0;
                while b.get(j) == Some(&b'#') {
                    hashes += 1;
                    j += 1;
                }
                if b.get(j) != Some(&b'"') {
                    out.push('r');
                    i += 1;
                    continue;
                }
                j += 1;
                loop {
                    if j >= b.len() {
                        break;
                    }
                    if b[j] == b'"' && (0..hashes).all(|k| b.get(j + 1 + k) == Some(&b'#')) {
                        j += 1 + hashes;
                        break;
                    }
                    if b[j] == b'\n' {
                        out.push('\n');
                    }
                    j += 1;
                }
                out.push_str("\"\"");
                i = j;
            }
            b'"' => {
                i += 1;
                while i < b.len() && b[i] != b'"' {
                    if b[i] == b'\\' {
                        i += 1;
                    }
                    if b.get(i) == Some(&b'\n') {
                        out.push('\n');
                    }
                    i += 1;
                }
                i += 1;
                out.push_str("\"\"");
            }
            b'\'' => {
                // A char literal ('x', '\n', '\'', '\u{..}') or a lifetime ('a).
                let c = text[i + 1..].chars().next().map_or(1, char::len_utf8);
                if b.get(i + 1) == Some(&b'\\') {
                    let mut j = i + 3;
                    while j < b.len() && b[j] != b'\'' {
                        j += 1;
                    }
                    i = j + 1;
                    out.push_str("' '");
                } else if b.get(i + 1 + c) == Some(&b'\'') {
                    i += c + 2;
                    out.push_str("' '");
                } else {
                    out.push('\'');
                    i += 1;
                }
            }
            _ => {
                // Copy one whole UTF-8 character.
                let len = utf8_len(b[i]);
                out.push_str(std::str::from_utf8(&b[i..(i + len).min(b.len())]).unwrap_or(" "));
                i += len;
            }
        }
    }
    out
}

fn utf8_len(first: u8) -> usize {
    match first {
        0x00..=0x7f => 1,
        0xc0..=0xdf => 2,
        0xe0..=0xef => 3,
        _ => 4,
    }
}

pub(super) fn is_ident(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

/// The code without the items marked test-only (`cfg(test)`) (test modules, test-only helpers).
pub(super) fn strip_tests(code: &str) -> String {
    // Spelled in two pieces so that this library (built without a test harness) holds no
    // test attribute of its own: `test_targets` checks that.
    const TEST_ONLY: &str = concat!("#[cfg", "(test)]");
    let mut out = String::with_capacity(code.len());
    let mut rest = code;
    while let Some(at) = rest.find(TEST_ONLY) {
        out.push_str(&rest[..at]);
        let after = &rest[at + TEST_ONLY.len()..];
        rest = &after[item_len(after)..];
    }
    out.push_str(rest);
    out
}

/// The length of the item at the start of `code` (after its attributes): up to its `;` or
/// the brace that closes its body, whichever comes first at depth 0.
pub(super) fn item_len(code: &str) -> usize {
    let mut depth = 0i32;
    for (i, c) in code.char_indices() {
        match c {
            '{' | '(' | '[' => depth += 1,
            '}' | ')' | ']' => {
                depth -= 1;
                if depth == 0 && c == '}' {
                    return i + 1;
                }
                if depth < 0 {
                    return i;
                }
            }
            ';' if depth == 0 => return i + 1,
            _ => {}
        }
    }
    code.len()
}

/// The modules declared (`mod x;`, `pub mod x;`, `pub(crate) mod x;`) in stripped code.
pub(super) fn declared_modules(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let words: Vec<&str> = code
        .split(|c: char| c.is_whitespace())
        .filter(|w| !w.is_empty())
        .collect();
    for (k, w) in words.iter().enumerate() {
        if *w == "mod"
            && let Some(name) = words.get(k + 1)
            && let Some(name) = name.strip_suffix(';')
            && name.bytes().all(is_ident)
        {
            out.insert(name.to_string());
        }
    }
    out
}

/// The names re-exported by `pub use` (any visibility) statements.
pub(super) fn reexports(code: &str) -> BTreeMap<String, Vec<String>> {
    let mut out = BTreeMap::new();
    for stmt in use_statements(code) {
        if !stmt.public {
            continue;
        }
        for (path, alias) in expand_use_tree(&stmt.tree) {
            let name = alias.unwrap_or_else(|| path.last().cloned().unwrap_or_default());
            if name != "*" && name != "self" {
                out.insert(name, path);
            }
        }
    }
    out
}

struct UseStatement {
    public: bool,
    tree: String,
}

fn use_statements(code: &str) -> Vec<UseStatement> {
    let mut out = Vec::new();
    let mut search = 0;
    while let Some(found) = code[search..].find("use ") {
        let at = search + found;
        search = at + 4;
        if at > 0 && is_ident(code.as_bytes()[at - 1]) {
            continue;
        }
        let before = code[..at].trim_end();
        let public = before.ends_with("pub") || before.ends_with(')') && before.contains("pub(");
        let Some(end) = code[at..].find(';') else {
            break;
        };
        out.push(UseStatement {
            public,
            tree: tidy_use_tree(&code[at + 4..at + end]),
        });
        search = at + end;
    }
    out
}

/// A use tree with one space only around `as`: `a :: { b as c }` → `a::{b as c}`.
fn tidy_use_tree(tree: &str) -> String {
    let words: Vec<&str> = tree.split_whitespace().collect();
    let mut out = String::new();
    for (k, w) in words.iter().enumerate() {
        if *w == "as" || k > 0 && words[k - 1] == "as" {
            out.push(' ');
        }
        out.push_str(w);
    }
    out
}

/// `a::{b, c::{D as E}}` → `[a, b]`, `[a, c, D]` (alias `E`).
fn expand_use_tree(tree: &str) -> Vec<(Vec<String>, Option<String>)> {
    fn go(prefix: &[String], tree: &str, out: &mut Vec<(Vec<String>, Option<String>)>) {
        let tree = tree.trim_start_matches("::");
        if let Some(open) = tree.find('{') {
            let head: Vec<String> = tree[..open]
                .split("::")
                .filter(|s| !s.is_empty())
                .map(String::from)
                .collect();
            let mut base = prefix.to_vec();
            base.extend(head);
            let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
            let mut depth = 0;
            let mut start = 0;
            for (i, c) in inner.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        go(&base, &inner[start..i], out);
                        start = i + 1;
                    }
                    _ => {}
                }
            }
            go(&base, &inner[start..], out);
        } else if !tree.is_empty() {
            let (path, alias) = match tree.split_once(" as ") {
                Some((p, a)) => (p, Some(a.to_string())),
                None => (tree, None),
            };
            let mut full = prefix.to_vec();
            full.extend(path.split("::").filter(|s| !s.is_empty()).map(String::from));
            if full.last().is_some_and(|s| s == "self") {
                full.pop();
            }
            out.push((full, alias));
        }
    }
    let mut out = Vec::new();
    go(&[], tree, &mut out);
    out
}

/// Every path written in the code: the expanded `use` trees, and `a::b::c` in expressions and
/// types.
pub(super) fn paths(code: &str) -> Vec<Vec<String>> {
    let mut out: Vec<Vec<String>> = use_statements(code)
        .iter()
        .flat_map(|s| expand_use_tree(&s.tree))
        .map(|(p, _)| p)
        .collect();
    let b = code.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if is_ident(b[i]) && (i == 0 || !(is_ident(b[i - 1]) || b[i - 1] == b':')) {
            let mut segments = Vec::new();
            let mut j = i;
            loop {
                let start = j;
                while j < b.len() && is_ident(b[j]) {
                    j += 1;
                }
                segments.push(code[start..j].to_string());
                if code[j..].starts_with("::") && b.get(j + 2).is_some_and(|&c| is_ident(c)) {
                    j += 2;
                } else {
                    break;
                }
            }
            if segments.len() > 1 {
                out.push(segments);
            }
            i = j.max(i + 1);
        } else {
            i += 1;
        }
    }
    out
}
