//! The shape of the last integration, recorded node by node while Newton iterates, so that the
//! converged shape never needs an integration of its own.

use super::ode;
use ctwin_geometry::Pose;
use nalgebra::{Matrix3, Rotation3, Vector3};

/// The value part of every node of the last integration, so that the converged shape never
/// needs an integration of its own.
#[derive(Default)]
pub(super) struct Recorder {
    pub(super) nodes: Vec<[f64; 18]>,
    /// Arc length from the chain's base of every node (m).
    pub(super) arc: Vec<f64>,
    /// Index into `nodes` of the end of every element.
    pub(super) ends: Vec<usize>,
}

impl Recorder {
    pub(super) fn start(&mut self, y: [f64; 18]) {
        self.nodes.clear();
        self.arc.clear();
        self.ends.clear();
        self.nodes.push(y);
        self.arc.push(0.0);
    }

    pub(super) fn push(&mut self, y: [f64; 18], ds: f64) {
        let s = self.arc.last().copied().unwrap_or(0.0) + ds;
        self.nodes.push(y);
        self.arc.push(s);
    }

    /// A point load changed the wrench at the last node (not its pose).
    pub(super) fn replace_last(&mut self, y: [f64; 18]) {
        if let Some(last) = self.nodes.last_mut() {
            *last = y;
        }
    }

    pub(super) fn end_element(&mut self) {
        self.ends.push(self.nodes.len() - 1);
    }

    /// Element end poses, per-element samples and per-element arc lengths.
    pub(super) fn finish(&self) -> (Vec<Pose>, Vec<Vec<Pose>>, Vec<Vec<f64>>) {
        let mut begin = 0;
        let (mut ends, mut samples, mut arcs) = (Vec::new(), Vec::new(), Vec::new());
        for &end in &self.ends {
            ends.push(pose_of(&self.nodes[end]));
            samples.push(self.nodes[begin..=end].iter().map(pose_of).collect());
            arcs.push(
                self.arc[begin..=end]
                    .iter()
                    .map(|s| s - self.arc[begin])
                    .collect(),
            );
            begin = end;
        }
        (ends, samples, arcs)
    }
}

pub(super) fn pose_of(y: &[f64; 18]) -> Pose {
    let r = Matrix3::from_row_slice(&y[ode::R..ode::R + 9]);
    Pose::new(
        Rotation3::from_matrix_unchecked(r),
        Vector3::new(y[ode::P], y[ode::P + 1], y[ode::P + 2]),
    )
}
