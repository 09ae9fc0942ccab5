//! Errors of the marker assets, each variant carrying what a user needs to act on it.

/// Errors reading a catalog.
#[derive(Debug, thiserror::Error)]
pub enum CatalogError {
    /// Not valid catalog JSON.
    #[error("invalid marker catalog: {0}")]
    Parse(#[from] serde_json::Error),
    /// A different format version.
    #[error("marker catalog format {found} is not the supported {supported}")]
    Version {
        /// Version in the file.
        found: u32,
        /// The version this build reads.
        supported: u32,
    },
    /// The file parses but contradicts itself (counts against lists, an index past its list).
    #[error("inconsistent marker catalog: {field}: {message}")]
    Inconsistent {
        /// The JSON field that is wrong (`counts.groups`, `default_markers[3].cycled`).
        field: String,
        /// What it disagrees with.
        message: String,
    },
    /// No marker with that id.
    #[error("no marker with id {id} (the catalog has ids 0..{count})")]
    UnknownMarker {
        /// Requested id.
        id: u32,
        /// Number of markers.
        count: usize,
    },
}

/// Errors making a texture.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TextureError {
    /// Scale out of range.
    #[error("px_per_mm must be a finite number in [2, 200], got {0}")]
    Scale(f64),
}
