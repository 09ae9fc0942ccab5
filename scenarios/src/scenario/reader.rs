//! The checks of one scenario file, shared by every table's reader.

use ctwin_assets::catalog::Catalog;
use ctwin_geometry::toml_location::{Fields, FileError};
use std::path::Path;
use toml::Spanned;

/// The checks of one file, with its path for relative rig files.
pub(super) struct Reader<'a> {
    pub(super) fields: Fields<'a>,
    pub(super) path: &'a Path,
    pub(super) catalog: Catalog,
}

impl Reader<'_> {
    pub(super) fn or3(
        &self,
        v: &Option<Spanned<[f64; 3]>>,
        field: &str,
        default: [f64; 3],
    ) -> Result<[f64; 3], FileError> {
        v.as_ref()
            .map_or(Ok(default), |v| self.fields.finite3(v, field))
    }

    pub(super) fn window(
        &self,
        start: &Spanned<f64>,
        end: &Spanned<f64>,
        field: &str,
    ) -> Result<(f64, f64), FileError> {
        let (a, b) = (*start.get_ref(), *end.get_ref());
        if !(a.is_finite() && 0.0 <= a) {
            // The start itself is wrong: point at it, not at the end.
            Err(self.fields.error(
                start.span(),
                &field.replace("end_s", "start_s"),
                format!("expected a finite start_s ≥ 0, got {a}"),
            ))
        } else if b.is_finite() && a < b {
            Ok((a, b))
        } else {
            Err(self.fields.error(
                end.span(),
                field,
                format!("expected 0 ≤ start_s < end_s, got {a} and {b}"),
            ))
        }
    }
}
