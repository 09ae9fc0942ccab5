//! The wrist-marker design of Wu et al. (RA-L 2021, §II): 26 pattern elements, pattern units
//! chosen by the paper's two criteria, cycled and distinctive rows, the marker catalog, the
//! cylinder texture with its exact mapping, and printable sheets.
//!
//! Empty until the marker-design issue; it sits at the bottom of the dependency graph
//! (DESIGN.md §1) so that the controller's tracker and the renderer share one marker geometry.
#![deny(missing_docs)]
