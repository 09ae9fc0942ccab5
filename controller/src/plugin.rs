//! A lab's own controller or marker tracker, registered by name, so that the scenario files
//! (`[control] law = "NAME"`, `[tracker] source = "NAME"`), `ctwin run --law NAME`, the
//! sandbox, replay and campaigns build it as they build the built-in ones — without a fork of
//! ctwin. A lab's binary registers its code, then hands over to ctwin's command line:
//!
//! ```ignore
//! fn main() -> std::process::ExitCode {
//!     ctwin_controller::plugin::register_controller("my_law", my_law::build).unwrap();
//!     ctwin_controller::plugin::register_marker_source("my_tracker", my_tracker::build).unwrap();
//!     ctwin_cli::main_entry()
//! }
//! ```
//!
//! The registry is process-wide (a campaign's runs and a sandbox's session are threads of one
//! process); a name can be registered once, and the built-in names are taken.

use crate::control::{ArmController, ArmSetup, ControlError, ControlLaw, PoseController};
use ctwin_tracker::registry::Registry;
pub use ctwin_tracker::registry::{
    BUILT_IN_MARKER_SOURCE, MarkerSourceFactory, PluginError, build_marker_source,
    is_marker_source, marker_source_names, register_marker_source,
};

/// Builds one arm's controller from its setup (model, registration, settings, marker).
pub type ControllerFactory = fn(&ArmSetup) -> Result<Box<dyn ArmController>, ControlError>;

static CONTROLLERS: Registry<ControllerFactory> = Registry::new("controller");

/// Register a controller as `name` (then `law = "name"` in a scenario builds it).
pub fn register_controller(name: &str, factory: ControllerFactory) -> Result<(), PluginError> {
    CONTROLLERS.register(name, ControlLaw::from_name(name).is_some(), factory)
}

/// Every law a scenario may name: the built-in ones, then the registered ones.
pub fn law_names() -> Vec<String> {
    let mut names: Vec<String> = ControlLaw::ALL.iter().map(|l| l.name().into()).collect();
    names.extend(CONTROLLERS.names());
    names
}

/// Whether `name` is a law this binary can build.
pub fn is_law(name: &str) -> bool {
    law_names().iter().any(|n| n == name)
}

/// The controller `setup` asks for: its registered one when it names one
/// ([`ArmSetup::controller`]), else the [`PoseController`] of its `config.law`.
pub fn build_controller(setup: &ArmSetup) -> Result<Box<dyn ArmController>, ControlError> {
    match &setup.controller {
        Some(name) => {
            let factory = CONTROLLERS
                .get(name, law_names)
                .map_err(ControlError::Plugin)?;
            factory(setup)
        }
        None => Ok(Box::new(PoseController::new(
            setup.config,
            setup.geometry,
            setup.tc_t_ll,
            setup.wm_t_tip,
        )?)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctwin_geometry::camera::StereoRig;
    use ctwin_tracker::TrackerConfig;

    fn refuse(_: &ArmSetup) -> Result<Box<dyn ArmController>, ControlError> {
        Err(ControlError::NonFinite("test"))
    }

    #[test]
    fn names_are_checked_taken_once_and_listed() {
        assert!(matches!(
            register_controller("paper_pd", refuse),
            Err(PluginError::Taken { .. })
        ));
        assert!(matches!(
            register_controller("Bad Name", refuse),
            Err(PluginError::BadName(_))
        ));
        register_controller("plugin-test-law", refuse).unwrap();
        assert!(matches!(
            register_controller("plugin-test-law", refuse),
            Err(PluginError::Taken { .. })
        ));
        assert!(is_law("plugin-test-law") && is_law("tracking") && !is_law("nope"));
        assert!(is_marker_source("ctwin") && !is_marker_source("nope"));
        let err = build_marker_source(
            Some("nope"),
            StereoRig::default_endoscope(),
            &[],
            TrackerConfig::default(),
        )
        .err()
        .unwrap();
        assert!(err.to_string().contains("known: ctwin"), "{err}");
    }
}
