//! The wrist-marker design of Wu et al. (RA-L 2021, §II) and everything the renderer and the
//! tracker need from it: the 26 pattern elements, pattern units selected by the paper's two
//! criteria, the marker catalog, marker geometry in `{wm}`, template patches, the unwrapped
//! cylinder texture with its exact mapping, and printable 1:1 sheets.
//!
//! It sits at the bottom of the dependency graph (docs/design.md §1), so the controller's tracker
//! and the renderer share one marker geometry.
#![deny(missing_docs)]

pub mod catalog;
pub mod element;
pub mod error;
pub mod geometry;
pub mod independent_set;
pub mod selection;
pub mod sheet;
pub mod template;
pub mod texture;
pub mod unit;

pub use catalog::{Catalog, MarkerDesign};
