//! The gates a fitted pose passes before it is reported (points, both lenses' support, RMS,
//! deviations) and the polish on the print's cell edges.

use super::edge_align::{EdgeLens, PolishSettings, Polished, polish};
use super::stereo_fusion::{Fitted, POLISH_MARGIN, hidden_by};
use super::stereo_refine::{self};
use super::{LossReason, MarkerEstimate, TrackStatus, Tracker};
use ctwin_geometry::Pose;
use ctwin_geometry::grey::GreyImage;

impl Tracker {
    /// A fit of marker `k` through the gates: enough points, both lenses agreeing, the RMS
    /// and the deviations within their limits. A `searched` fit (a reading found without a
    /// prediction) needs twice `min_corners` points and both lenses' support; a followed one
    /// `min_corners`, whatever the lenses' shares (something the tracker does not know of
    /// may hide a part of the row from one lens only).
    pub(super) fn judge(
        &self,
        k: usize,
        fitted: Fitted,
        images: [&GreyImage; 2],
        ll_occluders: &[Pose],
        searched: bool,
    ) -> MarkerEstimate {
        let (fitted, polished, edges_over_corners) = self.polished(k, fitted, images, ll_occluders);
        let Fitted {
            fit: f,
            observations,
        } = fitted;
        let points = [observations[0].len(), observations[1].len()];
        // A lens whose cell edges read as the print has them under the pose confirms it
        // (edge_align::CONFIRMING_POLARITY): the pattern itself, not the count of corners,
        // says the reading is the marker's.
        // Edges that read as the print's where they read at all support it the same way: a
        // hex key over the row hides corners and edges alike (`Polished::supports`).
        let confirmed: [bool; 2] =
            std::array::from_fn(|l| polished.as_ref().is_some_and(|p| p.supports(l)));
        let min_points = if searched && !(confirmed[0] && confirmed[1]) {
            2 * self.config.min_corners
        } else {
            self.config.min_corners
        };
        // Left/right agreement: a pose under which a lens should see a row's worth of points
        // but that lens supports it with almost none, nor with its edges, is one lens's
        // misreading (a monocular fit pins depth down poorly and passes the deviation gates
        // at 2 mm off).
        let disagrees = searched
            && (0..2).any(|l| {
                points[l] < 3
                    && !confirmed[l]
                    && self
                        .visible_points(l, &(self.lens_t_ll(l) * f.ll_t_wm), ll_occluders)
                        .iter()
                        .filter(|p| p.corner.is_some())
                        .count()
                        >= self.config.min_corners
            });
        // A lens that should see the row and does not is named first: it says more than the
        // count of points it left.
        let gate = if disagrees {
            Some(LossReason::StereoDisagreement)
        } else if points.iter().sum::<usize>() < min_points {
            Some(LossReason::FitFailed)
        } else if !edges_over_corners && !self.within_rms_gate(&observations, &f.ll_t_wm) {
            Some(LossReason::RmsGate)
        } else if f.std[0].is_nan() || f.std[0] > self.config.max_position_std {
            Some(LossReason::PositionStdGate)
        } else if f.std[1].is_nan() || f.std[1] > self.config.max_orientation_std {
            Some(LossReason::OrientationStdGate)
        } else {
            None
        };
        if let Some(reason) = gate {
            return self.not_tracked(k, TrackStatus::Lost, reason);
        }
        // Corners lie on z = 0 of {wm}; pattern centres above it.
        let corners =
            std::array::from_fn(|l| observations[l].iter().filter(|o| o.wm_p.z == 0.0).count());
        MarkerEstimate {
            id: self.templates[k].id,
            status: TrackStatus::Tracked,
            ll_t_wm: Some(f.ll_t_wm),
            rms_px: std::array::from_fn(|l| if points[l] > 0 { f.rms_px[l] } else { f64::NAN }),
            points,
            corners,
            std: f.std,
            loss: None,
            measured_px: observations
                .each_ref()
                .map(|o| o.iter().map(|o| [o.pixel.x, o.pixel.y]).collect()),
        }
    }

    /// `fitted` polished on the marker's cell edges ([`edge_align`](super::edge_align)): the
    /// pose and its deviations become the polish's, the RMS that of the corners at the
    /// polished pose (the RMS gate still judges the corners). A polish that fails, or leaves
    /// the corners' RMS over the gate, leaves the fit as it was; one that moves the pose
    /// beyond three of the corner fit's deviations ([`POLISH_MARGIN`]) stands only for a far
    /// marker that both lenses' edges confirm (the third value: the edges stand over the
    /// corners, whose RMS gate then does not judge the pose), else leaves the fit with the
    /// disagreement as its deviations.
    fn polished(
        &self,
        k: usize,
        fitted: Fitted,
        images: [&GreyImage; 2],
        ll_occluders: &[Pose],
    ) -> (Fitted, Option<Polished>, bool) {
        if !self.config.polish {
            return (fitted, None, false);
        }
        let lens_t_occluders = self.occluders_in_view(&fitted.fit.ll_t_wm, ll_occluders);
        let hidden = |l: usize, p: &nalgebra::Point3<f64>| {
            lens_t_occluders[l].iter().any(|o| hidden_by(p, o))
        };
        let lenses: [EdgeLens; 2] = std::array::from_fn(|l| EdgeLens {
            camera: self.camera(l),
            lens_t_ll: self.lens_t_ll(l),
            image: images[l],
            points: &fitted.observations[l],
        });
        let settings = PolishSettings {
            min_facing_cosine: self.config.min_facing_cosine,
            ..PolishSettings::default()
        };
        let Some(p) = polish(
            &lenses,
            &self.edge_models[k],
            &fitted.fit.ll_t_wm,
            &settings,
            &hidden,
        ) else {
            return (fitted, None, false);
        };
        self.judge_polish(fitted, p)
    }

    /// Only the other markers that can stand between the marker at `ll_t_wm` and each lens:
    /// nearer than its far side, and within the two bodies' reach of its line of sight.
    fn occluders_in_view(&self, ll_t_wm: &Pose, ll_occluders: &[Pose]) -> [Vec<Pose>; 2] {
        std::array::from_fn(|l| {
            let lens_t_wm = self.lens_t_ll(l) * *ll_t_wm;
            let to_marker = lens_t_wm.translation;
            ll_occluders
                .iter()
                .map(|o| self.lens_t_ll(l) * *o)
                .filter(|o| {
                    const REACH: f64 = 15e-3;
                    let to_other = o.translation;
                    let d = to_other.norm();
                    d < to_marker.norm() + REACH
                        && to_other.angle(&to_marker) < (2.0 * REACH / d.max(REACH)).atan()
                })
                .collect()
        })
    }

    /// Whether the edge polish `p` of the corner fit `fitted` stands, and what is reported:
    /// the polished pose (with whether the edges stand against the corners), or the corner
    /// fit with the disagreement as its uncertainty.
    fn judge_polish(&self, fitted: Fitted, p: Polished) -> (Fitted, Option<Polished>, bool) {
        // The polish refines within what the corners allow: three of the corner fit's
        // deviations and a margin. Beyond them the two disagree, and the corners' deviations
        // count their noise, not their bias: a marker small in the image
        // ([`FAR_CORNER_SPACING_PX`](super::stereo_fusion::FAR_CORNER_SPACING_PX)) has
        // saddles pulled by its cells' junctions, and there the edges stand where both lenses'
        // confirm the pose (in 600 frames of the identity sweep, every polish refused so
        // turned the pose by about its whole error, 2.2–4.0°). Elsewhere the corner fit stands
        // with the disagreement as its uncertainty: its deviations become at least the
        // distance between the two, and the gates judge them.
        let moved = p.ll_t_wm.translation - fitted.fit.ll_t_wm.translation;
        let turned =
            ctwin_geometry::pose::angle_error(&p.ll_t_wm.rotation, &fitted.fit.ll_t_wm.rotation);
        // The margins beyond the corners' deviations are for their bias, which the edges
        // measure only where all of them that should show read as printed: with a part of the
        // band hidden (a hex key: 0.7–0.9 of them) the hiding thing's outline pulls the edges
        // next to it, and the polish stands within the corners' own deviations only (in the
        // identity sweep, a key over 31 % moved a far marker 0.43 mm off in depth).
        let margin = if p.confirms(0) && p.confirms(1) {
            POLISH_MARGIN
        } else {
            [0.0, 0.0]
        };
        let within = moved.norm() <= 3.0 * fitted.fit.std[0] + margin[0]
            && turned.norm() <= 3.0 * fitted.fit.std[1] + margin[1];
        // A polish whose edges do not read as the print where they read at all has not found
        // the marker's pattern: it lends neither its pose nor its (small) deviations, however
        // near the corner fit it ends. Where the corners leave the pose loose (a short arc of
        // them: 3–4° deviations), such a polish ended 2–8° off with 0.2–0.3° deviations.
        let read_as_printed = (0..2).all(|l| !p.doubts(l));
        let within = within && read_as_printed;
        let edges_stand =
            !within && p.confirms(0) && p.confirms(1) && self.far(&fitted.fit.ll_t_wm);
        let rms = if edges_stand {
            // The corners' RMS at the edges' pose, reported; the biased saddles may lie
            // beyond the gate there.
            self.rms_of(&fitted.observations, &p.ll_t_wm)
        } else {
            self.rms_within_gate(&fitted.observations, &p.ll_t_wm)
        };
        let Some(rms_px) = rms.filter(|_| within || edges_stand) else {
            let mut fitted = fitted;
            if !within {
                fitted.fit.std = [
                    fitted.fit.std[0].max(moved.norm()),
                    fitted.fit.std[1].max(turned.norm()),
                ];
            }
            return (fitted, None, false);
        };
        (
            Fitted {
                fit: stereo_refine::Refined {
                    ll_t_wm: p.ll_t_wm,
                    rms_px,
                    iterations: fitted.fit.iterations,
                    std: p.std,
                },
                observations: fitted.observations,
            },
            Some(p),
            edges_stand,
        )
    }
}
