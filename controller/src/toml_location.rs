//! Turning a byte offset in a TOML file into the line and dotted field name a user can find.
//!
//! Shared by every ctwin file format so that each bad file is reported as `file:line: field:`.

use std::ops::Range;
use std::path::{Path, PathBuf};

/// A file that could not be read or is wrong at a place a user can find.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{line}: {field}: {message}", path.display())]
pub struct FileError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line of the offending entry (0 when the file could not be read at all).
    pub line: usize,
    /// Dotted path of the offending field (`left.K`), or `file` for I/O errors.
    pub field: String,
    /// What was expected.
    pub message: String,
}

impl FileError {
    /// The file could not be read.
    pub fn io(path: &Path, error: &std::io::Error) -> Self {
        Self {
            path: path.to_path_buf(),
            line: 0,
            field: "file".into(),
            message: error.to_string(),
        }
    }

    /// The TOML parser (or serde) refused the text.
    pub fn toml(path: &Path, source: &str, error: &toml::de::Error) -> Self {
        let offset = error.span().map(|s| s.start).unwrap_or(0);
        Self {
            path: path.to_path_buf(),
            line: line_of(source, offset),
            field: field_at(source, offset),
            message: error.message().trim().to_string(),
        }
    }

    /// A value at `span` of field `field` is wrong.
    pub fn at(
        path: &Path,
        source: &str,
        span: Range<usize>,
        field: &str,
        message: impl Into<String>,
    ) -> Self {
        Self {
            path: path.to_path_buf(),
            line: line_of(source, span.start),
            field: field.to_string(),
            message: message.into(),
        }
    }
}

/// Read a whole file, as a [`FileError`] on failure.
pub fn read_file(path: &Path) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(|e| FileError::io(path, &e))
}

/// 1-based line number of byte `offset` in `source`.
pub fn line_of(source: &str, offset: usize) -> usize {
    let offset = offset.min(source.len());
    source.as_bytes()[..offset]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
        + 1
}

/// Dotted name (`section.key`) of the entry on the line holding byte `offset`: the nearest
/// `[section]` header above it and the key before `=` on that line.
pub fn field_at(source: &str, offset: usize) -> String {
    let line_index = line_of(source, offset) - 1;
    let mut section = String::new();
    let mut key = String::new();
    for (i, line) in source.lines().enumerate() {
        let trimmed = line.trim();
        if i > line_index {
            break;
        }
        if trimmed.starts_with('[') {
            section = trimmed
                .trim_matches(|c| c == '[' || c == ']')
                .trim()
                .to_string();
            key.clear();
        }
        if i == line_index
            && let Some((k, _)) = trimmed.split_once('=')
        {
            key = k.trim().trim_matches('"').to_string();
        }
    }
    match (section.is_empty(), key.is_empty()) {
        (true, true) => "(top level)".into(),
        (true, false) => key,
        (false, true) => section,
        (false, false) => format!("{section}.{key}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_lines_and_fields() {
        let src = "a = 1\n[left]\nK = [1]\n\n[right]\nD = 2\n";
        let at = |needle: &str| src.find(needle).unwrap();
        assert_eq!(line_of(src, at("a =")), 1);
        assert_eq!(field_at(src, at("a =")), "a");
        assert_eq!(
            (line_of(src, at("K =")), field_at(src, at("[1]"))),
            (3, "left.K".into())
        );
        assert_eq!(field_at(src, at("[right]")), "right");
        assert_eq!(field_at(src, at("D =")), "right.D");
    }
}
