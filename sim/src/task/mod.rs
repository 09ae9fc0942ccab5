//! Task physics of the suture (paper §V.C, docs/design.md §10) in rapier3d: the needle, the grape
//! phantom, the instruments' jaws and their grasps. The arms stay Cosserat rods
//! ([`crate::manipulator`]); a jaw's load (its grasp's wrench, its blades' contacts) is the tip load of its arm's rod,
//! solved together with the rods within each step (the twin's task coupling).

mod convert;
pub mod jaw;
pub mod needle;
pub mod spec;
pub mod tissue;
pub mod world;

pub use jaw::{BladeContact, JawContacts, JawSpec, WireSamples};
pub use needle::NeedleSpec;
pub use spec::{GraspSpec, PhantomSpec, TaskSpec};
pub use tissue::{SpringKind, Tissue, TissueEvent, TissueSpec, TissueSpring, TissueState};
pub use world::{JawInput, TaskEvent, TaskWorld};

#[cfg(test)]
mod tests;
