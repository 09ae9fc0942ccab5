//! Two markers cannot stand in one place. A lens that reads another marker's pattern into
//! the corners of the marker in view (a short row, one distinctive unit shared by chance)
//! yields a second reading whose fit gathers the same corners and sits where the first does.
//! Which of the two is right the corners cannot say, and a wrong identity is the tracker's
//! worst failure (the controller servoes on another instrument): both are reported ambiguous.
//! The same holds of the lenses' readings before any fit: one lens that reads a marker where
//! the other reads another cannot both be right, and the fit of the right one may fail while
//! the wrong one's stands.

use super::distinctive::Identified;
use super::{LossReason, MarkerEstimate, TrackStatus};
use ctwin_assets::geometry::RADIUS;
use ctwin_geometry::Pose;
use nalgebra::Vector3;

/// Share of the nearer reading's distance by which two readings' distances from the left
/// lens may differ and still be one place: a reading of a short row pins its distance down to
/// a few millimetres only.
const DEPTH_SHARE: f64 = 0.25;

/// Whether two marker origins in `{ll}` are one place as a single lens's reading places it:
/// in one direction within the band's angular radius, at about one distance.
fn one_place_seen(a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
    let (da, db) = (a.norm(), b.norm());
    let near = da.min(db);
    near > 0.0 && a.angle(b) < (RADIUS / near).atan() && (da - db).abs() < DEPTH_SHARE * near
}

/// Readings of different markers in one place (`ll_t_lens[l]` maps lens `l` into `{ll}`)
/// refuse each other: each is marked ambiguous, except that a marker both lenses read stands
/// against one only a single lens read. A marker's lens whose reading stood beside the other
/// lens's before still does unless it is in one place with another marker's.
pub(super) fn refuse_conflicting_readings(
    readings: &mut [[Option<Identified>; 2]],
    ll_t_lens: [Pose; 2],
) {
    let read: Vec<(usize, usize, Vector3<f64>)> = readings
        .iter()
        .enumerate()
        .flat_map(|(k, pair)| {
            (0..2).filter_map(move |l| {
                let r = pair[l].as_ref().filter(|r| !r.ambiguous)?;
                Some((k, l, (ll_t_lens[l] * r.lens_t_wm).translation))
            })
        })
        .collect();
    if read.len() < 2 {
        return;
    }
    let both = |k: usize| readings[k].iter().all(Option::is_some);
    let mut refused: Vec<(usize, usize)> = Vec::new();
    for (i, &(ka, la, pa)) in read.iter().enumerate() {
        for &(kb, lb, pb) in &read[i + 1..] {
            if ka == kb || !one_place_seen(&pa, &pb) {
                continue;
            }
            match (both(ka), both(kb)) {
                (true, false) => refused.push((kb, lb)),
                (false, true) => refused.push((ka, la)),
                _ => refused.extend([(ka, la), (kb, lb)]),
            }
        }
    }
    for (k, l) in refused {
        if let Some(r) = readings[k][l].as_mut() {
            r.ambiguous = true;
        }
    }
}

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

    fn reading(marker: usize, lens_t_wm: Pose) -> Identified {
        Identified {
            marker,
            lens_t_wm,
            corners: Vec::new(),
            score: 1.5,
            units_seen: 2,
            ambiguous: false,
            margin: 1.0,
        }
    }

    #[test]
    fn lenses_reading_different_markers_in_one_place_refuse_each_other() {
        // The right lens 5 mm to the right of the left: a marker 75 mm ahead of the left lens
        // sits 5 mm to the left of the right lens's axis.
        let ll_t_rl = Pose::from_rpy(0.0, 0.0, 0.0, Vector3::new(0.005, 0.0, 0.0));
        let at = |x: f64, z: f64| Pose::from_rpy(0.3, 0.2, 0.1, Vector3::new(x, 0.0, z));
        let lenses = [Pose::identity(), ll_t_rl];
        // Marker 0 read by the left lens, marker 1 by the right one 3 mm deeper (a short
        // row's depth): one place, both refused.
        let mut readings = vec![
            [Some(reading(0, at(0.0, 0.075))), None],
            [None, Some(reading(1, at(-0.005, 0.078)))],
            [None, None],
        ];
        refuse_conflicting_readings(&mut readings, lenses);
        assert!(readings[0][0].as_ref().unwrap().ambiguous);
        assert!(readings[1][1].as_ref().unwrap().ambiguous);
        // Marker 1 read by both lenses stands against marker 0 read by one.
        let mut readings = vec![
            [Some(reading(0, at(0.0, 0.075))), None],
            [
                Some(reading(1, at(0.0005, 0.075))),
                Some(reading(1, at(-0.0045, 0.075))),
            ],
        ];
        refuse_conflicting_readings(&mut readings, lenses);
        assert!(readings[0][0].as_ref().unwrap().ambiguous);
        assert!(readings[1].iter().all(|r| !r.as_ref().unwrap().ambiguous));
        // Two markers 10 mm apart, or one behind the other by 30 mm, are two places.
        for other in [at(0.010, 0.075), at(0.0, 0.105)] {
            let mut readings = vec![
                [Some(reading(0, at(0.0, 0.075))), None],
                [Some(reading(1, other)), None],
            ];
            refuse_conflicting_readings(&mut readings, lenses);
            assert!(readings.iter().all(|p| !p[0].as_ref().unwrap().ambiguous));
        }
    }
}
