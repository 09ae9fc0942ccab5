//! Error types of the tracker, one enum per stage that can fail, each variant carrying the
//! data a user needs to act on it.

/// Why a tracker could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TrackerError {
    /// No markers to track.
    #[error("no markers deployed")]
    NoMarkers,
    /// The same id twice.
    #[error("marker {0} is deployed twice")]
    DuplicateMarker(u32),
    /// The images do not match the rig.
    #[error("the {lens} image is {got_w}×{got_h}, the rig expects {want_w}×{want_h}")]
    ImageSize {
        /// Which lens.
        lens: &'static str,
        /// Got.
        got_w: u32,
        /// Got.
        got_h: u32,
        /// Expected.
        want_w: u32,
        /// Expected.
        want_h: u32,
    },
    /// A registered marker source could not be found.
    #[error(transparent)]
    Plugin(#[from] PluginError),
    /// A plug-in marker source failed: its own words.
    #[error("marker source: {0}")]
    Source(String),
}

/// Why the refinement failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RefineError {
    /// Fewer residuals than parameters.
    #[error("{0} observations cannot fix six pose parameters")]
    TooFewObservations(usize),
    /// A point fell behind a lens or outside its valid field, or the system became singular.
    #[error("the pose refinement diverged")]
    Diverged,
}

/// Why IPPE gave no pose.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IppeError {
    /// Fewer than four points, or mismatched lengths.
    #[error("IPPE needs at least four point pairs, got {0}")]
    TooFewPoints(usize),
    /// The points do not determine a homography (collinear, coincident, or non-finite).
    #[error("the points do not determine a plane's pose")]
    Degenerate,
}

/// Why a row gave no reading.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// IPPE failed.
    #[error("no pose from the corner row: {0}")]
    Pose(#[from] IppeError),
    /// A corner could not be undistorted.
    #[error("a corner could not be undistorted")]
    Undistort,
    /// No distinctive unit of the candidate markers was recognised.
    #[error("no distinctive unit recognised")]
    NoDistinctiveUnit,
    /// The row reads best as marker `0` (an index into the templates), deployed but not looked
    /// for: the caller need not try its corners again.
    #[error("the row is deployed marker #{0}'s, which is not looked for")]
    OtherMarker(usize),
}

/// Why a registration or a lookup failed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PluginError {
    /// The name is a built-in one, or registered already.
    #[error("a {kind} named \"{name}\" exists already")]
    Taken {
        /// `controller` or `marker source`.
        kind: &'static str,
        /// The name.
        name: String,
    },
    /// Nothing is registered under the name.
    #[error("no {kind} is named \"{name}\" in this binary (known: {})", known.join(", "))]
    Unknown {
        /// `controller` or `marker source`.
        kind: &'static str,
        /// The name asked for.
        name: String,
        /// The names that are known.
        known: Vec<String>,
    },
    /// The name is empty or not made of `[a-z0-9_-]`.
    #[error("\"{0}\" is not a name: use lower-case letters, digits, '_' and '-'")]
    BadName(String),
}
