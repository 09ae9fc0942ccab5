//! Turning a byte offset in a TOML file into the line and dotted field name a user can find,
//! and the value checks every ctwin file format shares ([`Fields`]): rig, scene, scenario and
//! rod spec files all report a bad value as `file:line: field: what was expected`.

use std::ops::Range;
use std::path::Path;
use toml::Spanned;

pub use crate::error::FileError;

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

/// The value checks of one file: each refuses what is not finite or out of range with a
/// [`FileError`] at the value's line, naming the field.
#[derive(Clone, Copy, Debug)]
pub struct Fields<'a> {
    path: &'a Path,
    source: &'a str,
}

impl<'a> Fields<'a> {
    /// Checks of the file at `path` whose text is `source`.
    pub fn new(path: &'a Path, source: &'a str) -> Self {
        Self { path, source }
    }

    /// A path the file names: relative ones are taken from the file's folder, as its
    /// reader expects, not from wherever the program runs.
    pub fn beside_file(&self, named: &str) -> std::path::PathBuf {
        self.path.parent().unwrap_or(Path::new(".")).join(named)
    }

    /// The error for the value at `span` of `field`.
    pub fn error(&self, span: Range<usize>, field: &str, message: impl Into<String>) -> FileError {
        FileError::at(self.path, self.source, span, field, message)
    }

    /// A finite number.
    pub fn finite(&self, v: &Spanned<f64>, field: &str) -> Result<f64, FileError> {
        let x = *v.get_ref();
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.error(
                v.span(),
                field,
                format!("expected a finite number, got {x}"),
            ))
        }
    }

    /// A finite number above zero.
    pub fn positive(&self, v: &Spanned<f64>, field: &str) -> Result<f64, FileError> {
        let x = *v.get_ref();
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(self.error(
                v.span(),
                field,
                format!("expected a positive number, got {x}"),
            ))
        }
    }

    /// A finite number, zero or above.
    pub fn non_negative(&self, v: &Spanned<f64>, field: &str) -> Result<f64, FileError> {
        let x = *v.get_ref();
        if x.is_finite() && x >= 0.0 {
            Ok(x)
        } else {
            Err(self.error(v.span(), field, format!("expected a number ≥ 0, got {x}")))
        }
    }

    /// A finite number from `lo` to `hi` (in `unit`, for the message).
    pub fn within(
        &self,
        v: &Spanned<f64>,
        field: &str,
        lo: f64,
        hi: f64,
        unit: &str,
    ) -> Result<f64, FileError> {
        let x = *v.get_ref();
        if x.is_finite() && (lo..=hi).contains(&x) {
            Ok(x)
        } else {
            Err(self.error(
                v.span(),
                field,
                format!("expected {lo} to {hi}{unit}, got {x}"),
            ))
        }
    }

    /// `N` finite numbers (`what` names them in the message: "three finite numbers (mm)").
    pub fn finite_array<const N: usize>(
        &self,
        v: &Spanned<[f64; N]>,
        field: &str,
        what: &str,
    ) -> Result<[f64; N], FileError> {
        let a = *v.get_ref();
        if a.iter().all(|x| x.is_finite()) {
            Ok(a)
        } else {
            Err(self.error(v.span(), field, format!("expected {what}, got {a:?}")))
        }
    }

    /// Three finite numbers.
    pub fn finite3(&self, v: &Spanned<[f64; 3]>, field: &str) -> Result<[f64; 3], FileError> {
        self.finite_array(v, field, "three finite numbers")
    }
}

/// The largest text file ctwin reads (16 MiB): far above any real rig, scene, scenario or
/// spec, and a bound on what a mistyped path (a device, a recording) makes it read.
pub const MAX_TEXT_FILE_BYTES: u64 = 16 << 20;

/// Read a whole text file, as a [`FileError`] on failure. Only regular files of at most
/// [`MAX_TEXT_FILE_BYTES`] are read, so a path to `/dev/zero` or a FIFO is refused instead of
/// read forever.
pub fn read_file(path: &Path) -> Result<String, FileError> {
    let refuse = |message: String| FileError {
        path: path.to_path_buf(),
        line: 0,
        field: "file".into(),
        message,
    };
    let meta = std::fs::metadata(path).map_err(|e| FileError::io(path, &e))?;
    if !meta.is_file() {
        return Err(refuse("not a regular file".into()));
    }
    if meta.len() > MAX_TEXT_FILE_BYTES {
        return Err(refuse(format!(
            "{} bytes, more than the {} a ctwin text file may have",
            meta.len(),
            MAX_TEXT_FILE_BYTES
        )));
    }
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
    fn fields_refuse_what_is_not_finite_or_in_range_at_its_line() {
        #[derive(serde::Deserialize)]
        struct F {
            a: Spanned<f64>,
            b: Spanned<[f64; 3]>,
        }
        let src = "a = -1.0\nb = [1.0, nan, 2.0]\n";
        let f: F = toml::from_str(src).unwrap();
        let fields = Fields::new(Path::new("x.toml"), src);
        let e = fields.positive(&f.a, "a").unwrap_err().to_string();
        assert_eq!(e, "x.toml:1: a: expected a positive number, got -1");
        assert_eq!(fields.finite(&f.a, "a"), Ok(-1.0));
        assert!(fields.non_negative(&f.a, "a").is_err());
        assert!(fields.within(&f.a, "a", -2.0, 0.0, " g").is_ok());
        let e = fields
            .within(&f.a, "a", 0.0, 500.0, " g")
            .unwrap_err()
            .to_string();
        assert!(e.ends_with("expected 0 to 500 g, got -1"), "{e}");
        let e = fields.finite3(&f.b, "b").unwrap_err();
        assert_eq!((e.line, e.field.as_str()), (2, "b"));
    }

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
