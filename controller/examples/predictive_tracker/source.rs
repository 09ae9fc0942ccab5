//! ctwin's tracker with a constant-velocity predictor over it, as a lab would extend a tracker
//! through ctwin's [`MarkerPoseSource`] plug-in point: while ctwin's tracker reports a marker,
//! its pose passes through and its velocity in `{ll}` is kept (from the last two readings);
//! for up to `max_gap` seconds after a loss, the marker is reported where that velocity
//! carries it, with its standard deviation grown by `std_growth` per second, so that the
//! controller keeps vision feedback through a short occlusion (its jump gate still judges
//! every pose). Regions are ctwin's tracker's.

use ctwin_assets::catalog::MarkerDesign;
use ctwin_controller::driver::{StereoFrame, Timestamp};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::Rect;
use ctwin_geometry::pose::{angle_error, exp_so3};
use ctwin_tracker::{
    MarkerPoseSource, MarkerPoses, RoiHint, TrackStatus, Tracker, TrackerConfig, TrackerError,
};
use nalgebra::Vector3;
use std::collections::HashMap;

/// The name it is registered under.
pub const NAME: &str = "predictive";

/// A marker's last reading: when, where, how sure, and its velocity (m/s, rad/s in `{ll}`).
#[derive(Clone, Copy)]
struct Reading {
    stamp: Timestamp,
    pose: Pose,
    std: [f64; 2],
    velocity: Option<(Vector3<f64>, Vector3<f64>)>,
}

/// The source.
pub struct PredictiveTracker {
    inner: Tracker,
    last: HashMap<u32, Reading>,
    /// The longest gap bridged (s).
    max_gap: f64,
    /// How fast a prediction's standard deviation grows (m/s, rad/s).
    std_growth: [f64; 2],
}

/// What the registry calls.
pub fn build(
    rig: StereoRig,
    markers: &[MarkerDesign],
    config: TrackerConfig,
) -> Result<Box<dyn MarkerPoseSource>, TrackerError> {
    Ok(Box::new(PredictiveTracker {
        inner: Tracker::new(rig, markers, config)?,
        last: HashMap::new(),
        max_gap: 0.25,
        std_growth: [2e-3, 2f64.to_radians()],
    }))
}

/// Register it (once per process; a second call is refused, and ignored here).
pub fn register() {
    let _ = ctwin_controller::plugin::register_marker_source(NAME, build);
}

fn seconds(a: Timestamp, b: Timestamp) -> f64 {
    (b.0 as f64 - a.0 as f64) * 1e-9
}

impl MarkerPoseSource for PredictiveTracker {
    fn name(&self) -> &str {
        NAME
    }

    fn rig(&self) -> &StereoRig {
        self.inner.rig()
    }

    fn regions_wanted(&self, hints: &[RoiHint]) -> [Vec<Rect>; 2] {
        self.inner.region_parts_needed(hints)
    }

    fn region_for_pose(&self, id: u32, ll_t_wm: &Pose, margin: f64) -> Option<RoiHint> {
        self.inner.hint_from_pose(id, ll_t_wm, margin)
    }

    fn track(
        &mut self,
        frame: &StereoFrame,
        hints: &[RoiHint],
    ) -> Result<MarkerPoses, TrackerError> {
        let mut poses = MarkerPoseSource::track(&mut self.inner, frame, hints)?;
        let now = poses.stamp;
        for e in &mut poses.estimates {
            match (e.ll_t_wm, self.last.get(&e.id).copied()) {
                (Some(pose), last) => {
                    let velocity = last.filter(|l| l.stamp < now).map(|l| {
                        let dt = seconds(l.stamp, now);
                        (
                            (pose.translation - l.pose.translation) / dt,
                            angle_error(&pose.rotation, &l.pose.rotation) / dt,
                        )
                    });
                    let std = e.std;
                    self.last.insert(
                        e.id,
                        Reading {
                            stamp: now,
                            pose,
                            std,
                            velocity,
                        },
                    );
                }
                (None, Some(last)) => {
                    let gap = seconds(last.stamp, now);
                    let Some((v, w)) = last.velocity.filter(|_| gap > 0.0 && gap <= self.max_gap)
                    else {
                        continue;
                    };
                    e.ll_t_wm = Some(Pose::new(
                        exp_so3(&(w * gap)) * last.pose.rotation,
                        last.pose.translation + v * gap,
                    ));
                    e.status = TrackStatus::Tracked;
                    e.std = [0, 1].map(|k| last.std[k].max(0.0) + self.std_growth[k] * gap);
                    e.loss = None;
                }
                (None, None) => {}
            }
        }
        Ok(poses)
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.last.clear();
    }
}
