//! The marker trackers a binary can build, by name: the built-in one (`ctwin`) and those a lab
//! registers (`[tracker] source = "NAME"` in a scenario). `ctwin_controller::plugin` holds the
//! controllers' registry beside it and re-exports this one, so a lab registers both in one
//! place.
//!
//! The registry is process-wide (a campaign's runs and a sandbox's session are threads of one
//! process); a name can be registered once, and the built-in name is taken.

pub use crate::error::PluginError;
use crate::{MarkerPoseSource, Tracker, TrackerConfig, TrackerError};
use ctwin_assets::catalog::MarkerDesign;
use ctwin_geometry::camera::StereoRig;
use std::collections::BTreeMap;
use std::sync::RwLock;

/// Builds a marker-pose source for the deployed `markers`, reading images with the rig.
pub type MarkerSourceFactory = fn(
    StereoRig,
    &[MarkerDesign],
    TrackerConfig,
) -> Result<Box<dyn MarkerPoseSource>, TrackerError>;

/// The built-in marker tracker's name.
pub const BUILT_IN_MARKER_SOURCE: &str = "ctwin";

static MARKER_SOURCES: Registry<MarkerSourceFactory> = Registry::new("marker source");

/// A process-wide table of factories by name (the marker sources here, the controllers in
/// `ctwin_controller::plugin`): a name is taken once, and a built-in one never.
pub struct Registry<F: Copy> {
    kind: &'static str,
    map: RwLock<BTreeMap<String, F>>,
}

impl<F: Copy> Registry<F> {
    /// An empty table of `kind`s (`"controller"`, `"marker source"`: the errors' word).
    pub const fn new(kind: &'static str) -> Self {
        Self {
            kind,
            map: RwLock::new(BTreeMap::new()),
        }
    }

    /// Register `factory` as `name`; `built_in` says the name is one of the binary's own.
    pub fn register(&self, name: &str, built_in: bool, factory: F) -> Result<(), PluginError> {
        check_name(name)?;
        let mut map = self.map.write().unwrap_or_else(|p| p.into_inner());
        if built_in || map.contains_key(name) {
            return Err(PluginError::Taken {
                kind: self.kind,
                name: name.into(),
            });
        }
        map.insert(name.into(), factory);
        Ok(())
    }

    /// The registered names, in order.
    pub fn names(&self) -> Vec<String> {
        let map = self.map.read().unwrap_or_else(|p| p.into_inner());
        map.keys().cloned().collect()
    }

    /// The factory registered as `name`; unknown, the error lists `known()`.
    pub fn get(&self, name: &str, known: impl FnOnce() -> Vec<String>) -> Result<F, PluginError> {
        let factory = {
            let map = self.map.read().unwrap_or_else(|p| p.into_inner());
            map.get(name).copied()
        };
        factory.ok_or_else(|| unknown(self.kind, name, known()))
    }
}

/// Whether `name` may be registered: `[a-z0-9_-]`, not empty.
fn check_name(name: &str) -> Result<(), PluginError> {
    let ok = !name.is_empty()
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(PluginError::BadName(name.into()))
    }
}

/// Register a marker-pose source as `name` (then `[tracker] source = "name"` builds it).
pub fn register_marker_source(name: &str, factory: MarkerSourceFactory) -> Result<(), PluginError> {
    MARKER_SOURCES.register(name, name == BUILT_IN_MARKER_SOURCE, factory)
}

/// Every marker source a scenario may name: the built-in one, then the registered ones.
pub fn marker_source_names() -> Vec<String> {
    let mut names = vec![BUILT_IN_MARKER_SOURCE.to_string()];
    names.extend(MARKER_SOURCES.names());
    names
}

/// Whether `name` is a marker source this binary can build.
pub fn is_marker_source(name: &str) -> bool {
    marker_source_names().iter().any(|n| n == name)
}

/// The marker source named `name` (`None` or `"ctwin"`: the built-in [`Tracker`]).
pub fn build_marker_source(
    name: Option<&str>,
    rig: StereoRig,
    markers: &[MarkerDesign],
    config: TrackerConfig,
) -> Result<Box<dyn MarkerPoseSource>, TrackerError> {
    match name {
        None | Some(BUILT_IN_MARKER_SOURCE) => Ok(Box::new(Tracker::new(rig, markers, config)?)),
        Some(name) => {
            let factory = MARKER_SOURCES
                .get(name, marker_source_names)
                .map_err(TrackerError::Plugin)?;
            factory(rig, markers, config)
        }
    }
}

/// The error for a lookup of `name` among `known`.
fn unknown(kind: &'static str, name: &str, known: Vec<String>) -> PluginError {
    PluginError::Unknown {
        kind,
        name: name.into(),
        known,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marker_source_names_are_checked_and_listed() {
        assert!(matches!(
            register_marker_source("ctwin", |_, _, _| Err(TrackerError::NoMarkers)),
            Err(PluginError::Taken { .. })
        ));
        assert!(matches!(
            register_marker_source("Bad Name", |_, _, _| Err(TrackerError::NoMarkers)),
            Err(PluginError::BadName(_))
        ));
        assert!(is_marker_source("ctwin") && !is_marker_source("nope"));
    }
}
