//! The headless end-to-end tests, one test binary (one link of the whole twin) holding them
//! all; each module is one scenario family.

mod camera_clock;
mod closed_loop;
mod coupling;
mod dependency_direction;
mod false_positives;
mod faults;
mod fuzz_corpus;
mod house;
mod identification;
mod kinematics_round_trip;
mod marker_identity;
mod module_cycles;
mod parser_properties;
mod plugins;
mod suture;
mod test_targets;
mod tracker_never_blinks;
mod tracker_rendered;
mod two_arms;
