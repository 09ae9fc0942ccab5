//! Two markers cannot stand in one place. A lens that reads another marker's pattern into
//! the corners of the marker in view (a short row, one distinctive unit shared by chance)
//! yields a second reading whose fit gathers the same corners and sits where the first does.
//! Which of the two is right the corners cannot say, and a wrong identity is the tracker's
//! worst failure (the controller servoes on another instrument): both are reported ambiguous.

use super::{LossReason, MarkerEstimate, TrackStatus};
use ctwin_assets::geometry::RADIUS;

/// Distance (m) between two reported markers' origins under which they are one marker read
/// twice: nearer than the band's radius, one origin lies inside the other's body.
pub const ONE_PLACE: f64 = RADIUS;

/// Every tracked estimate whose origin lies within [`ONE_PLACE`] of another's becomes
/// ambiguous.
pub(super) fn refuse_readings_in_one_place(estimates: &mut [MarkerEstimate]) {
    let origins: Vec<Option<nalgebra::Vector3<f64>>> = estimates
        .iter()
        .map(|e| {
            (e.status == TrackStatus::Tracked)
                .then_some(e.ll_t_wm)
                .flatten()
                .map(|p| p.translation)
        })
        .collect();
    let crowded: Vec<bool> = origins
        .iter()
        .enumerate()
        .map(|(i, a)| {
            a.is_some_and(|a| {
                origins
                    .iter()
                    .enumerate()
                    .any(|(j, b)| j != i && b.is_some_and(|b| (a - b).norm() < ONE_PLACE))
            })
        })
        .collect();
    for (e, crowded) in estimates.iter_mut().zip(crowded) {
        if crowded {
            e.status = TrackStatus::Ambiguous;
            e.loss = Some(LossReason::Ambiguous);
            e.ll_t_wm = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctwin_geometry::Pose;
    use nalgebra::Vector3;

    fn tracked(id: u32, at: [f64; 3]) -> MarkerEstimate {
        MarkerEstimate {
            id,
            status: TrackStatus::Tracked,
            ll_t_wm: Some(Pose::from_rpy(0.0, 0.0, 0.0, Vector3::from(at))),
            rms_px: [0.1; 2],
            points: [8, 8],
            corners: [8, 8],
            std: [1e-5, 1e-3],
            loss: None,
            measured_px: [Vec::new(), Vec::new()],
        }
    }

    #[test]
    fn two_readings_in_one_place_are_both_ambiguous_and_others_stand() {
        let mut e = vec![
            tracked(1000, [0.0, 0.0, 0.075]),
            tracked(888, [0.001, 0.0, 0.075]),
            tracked(5, [0.02, 0.0, 0.075]),
        ];
        refuse_readings_in_one_place(&mut e);
        assert_eq!(e[0].status, TrackStatus::Ambiguous);
        assert_eq!(e[1].status, TrackStatus::Ambiguous);
        assert!(e[0].ll_t_wm.is_none() && e[1].ll_t_wm.is_none());
        assert_eq!(e[2].status, TrackStatus::Tracked);
    }
}
