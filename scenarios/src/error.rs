//! Error types of the scenarios library (replay), each variant carrying
//! what a user needs to act on it. The `ctwin` binary turns them into one-line messages.

use crate::recording::records::SETUP_TOPIC;

/// Why a file cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the system said.
        source: std::io::Error,
    },
    /// Not an MCAP file at all.
    #[error("{0}: not an MCAP file ({1})")]
    NotMcap(String, String),
    /// The file ends before its summary: a run killed midway, or a partial copy.
    #[error("{0}: truncated MCAP file ({1}); a killed run can be read but not replayed")]
    Truncated(String, String),
    /// The file was not written by `ctwin run` (no setup record).
    #[error("{0}: no {SETUP_TOPIC} record: not a ctwin run")]
    NoSetup(String),
    /// A record does not parse.
    #[error("{path}: {topic} at {stamp_ns} ns: {message}")]
    BadRecord {
        /// The file.
        path: String,
        /// The topic.
        topic: String,
        /// The message's log time (ns).
        stamp_ns: u64,
        /// What is wrong.
        message: String,
    },
    /// The file holds none of the tracker's regions.
    #[error(
        "{0}: no tracker regions recorded; replay needs them (run with [output] regions_every = 1)"
    )]
    NoImages(String),
    /// The recorded calibration is not a valid rig.
    #[error("recorded calibration: {0}")]
    Calibration(#[from] ctwin_geometry::CameraError),
    /// A recorded marker is not in the committed catalog.
    #[error("recorded marker: {0}")]
    Catalog(#[from] ctwin_assets::catalog::CatalogError),
    /// The recorded cycle cannot be rebuilt or run.
    #[error("replayed cycle: {0}")]
    Cycle(#[from] ctwin_controller::CycleError),
}
