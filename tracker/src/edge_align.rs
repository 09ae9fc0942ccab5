//! Pose polish on the marker's own pattern: every boundary between a black and a white cell of
//! the printed design is an edge whose image position the pose predicts, and the fit moves the
//! pose until the image's mid-grey crossings sit on those predictions, in both lenses at once.
//!
//! Why: the corner row lies on one circle (z = 0), so a fit to the corners alone leaves the
//! axis' tilt poorly pinned down when the marker is small (1–2.5° at 120 mm); the pattern
//! centres 2.6 mm above it add a lever but their saddles are pulled by their surroundings once
//! cells shrink below 3 px. The cell edges, a thousand or so in view from −1.5 to 4 elements
//! along the axis, pin the tilt with the whole height of the band and do not need a resolved
//! saddle: the crossing of a blurred step stays where the step is.

use super::facing::facing_cosine;
use super::image_bias::{BiasScores, design_effect};
use super::stereo_refine::{Observation, perturbed, std_of};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::CameraModel;
use ctwin_geometry::grey::GreyImage;
use nalgebra::{Matrix3, Matrix6, Point3, SMatrix, Vector2, Vector3, Vector6};

pub use super::edge_model::EdgeModel;

/// Share of a lens's edges that must read with the print's polarity for that lens to confirm
/// a pose: the right pose reads 0.99–1 on rendered and ray-cast frames, one rolled by a corner
/// spacing ≈ 0.45, by two (the cycled row then agrees) ≈ 0.7, another design ≈ 0.9.
pub const CONFIRMING_POLARITY: f64 = 0.95;
/// Fewest edges a lens must show to confirm a pose.
pub const CONFIRMING_EDGES: usize = 150;

impl Polished {
    /// Whether lens `l`'s edges confirm the pose ([`CONFIRMING_POLARITY`], [`CONFIRMING_EDGES`]),
    /// all of those that should show: enough to stand over the corners.
    pub fn confirms(&self, l: usize) -> bool {
        self.edges[l] >= CONFIRMING_EDGES && self.polarity[l] >= CONFIRMING_POLARITY
    }

    /// Whether lens `l` shows edges enough to judge (a third of [`CONFIRMING_EDGES`]) and
    /// those that read at all do not read as the marker's
    /// ([`voting_polarity`](Self::voting_polarity) under [`CONFIRMING_POLARITY`]).
    pub fn doubts(&self, l: usize) -> bool {
        self.edges[l] >= CONFIRMING_EDGES / 3 && self.voting_polarity[l] < CONFIRMING_POLARITY
    }

    /// Whether lens `l`'s edges that read at all read as the marker's
    /// ([`voting_polarity`](Self::voting_polarity) ≥ [`CONFIRMING_POLARITY`], with
    /// [`CONFIRMING_EDGES`]): enough to support a reading whose row something hides, not to
    /// overrule its corners.
    pub fn supports(&self, l: usize) -> bool {
        self.edges[l] >= CONFIRMING_EDGES && self.voting_polarity[l] >= CONFIRMING_POLARITY
    }
}

/// One lens as the polish sees it.
pub struct EdgeLens<'a> {
    /// Its camera.
    pub camera: &'a CameraModel,
    /// `lens_T_ll`.
    pub lens_t_ll: Pose,
    /// Its image.
    pub image: &'a GreyImage,
    /// The corner-fit observations kept in this lens (fitted beside the edges).
    pub points: &'a [Observation],
}

/// The polished pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Polished {
    /// `ll_T_wm`.
    pub ll_t_wm: Pose,
    /// Position and orientation standard deviations (m, rad), as [`Refined::std`](super::stereo_refine::Refined::std).
    pub std: [f64; 2],
    /// Edges used per lens in the last iteration.
    pub edges: [usize; 2],
    /// Per lens, the share of the edges it should show that read dark and light the way the
    /// print has them there (at the last iteration's start): near 1 when the pose, identity
    /// and roll are right, about ½ for a pose that is not the marker's.
    pub polarity: [f64; 2],
    /// As [`polarity`](Self::polarity), among only the edges that read at all: an edge whose
    /// contrast, either way, is under `min_relative_contrast` of the upper quartile of the
    /// lens's contrasts does not vote. Something uniform over the band (a hex key, a smear)
    /// leaves its edges without contrast and so without a say, where the print's edges read
    /// light against dark one way or the other (a quartile, not the median, so that up to half
    /// the band hidden does not lower the bar). It says whether the pattern in view is this
    /// marker's at this pose, not whether all of it is in view.
    pub voting_polarity: [f64; 2],
}

/// Settings of the polish.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolishSettings {
    /// Least facing cosine of an edge used (as the corners').
    pub min_facing_cosine: f64,
    /// Least distance (px) between the two cell centres across an edge: closer, the step is
    /// blurred flat.
    pub min_cell_px: f64,
    /// Least contrast across an edge, as a fraction of the median contrast (less: hidden or
    /// washed out).
    pub min_relative_contrast: f64,
    /// Huber threshold of the edge offsets (px).
    pub huber_px: f64,
    /// Outer iterations (each measures the edges anew at the current pose).
    pub iterations: usize,
}

impl Default for PolishSettings {
    fn default() -> Self {
        Self {
            min_facing_cosine: 0.35,
            min_cell_px: 1.2,
            min_relative_contrast: 0.3,
            huber_px: 0.5,
            iterations: 4,
        }
    }
}

/// One measured edge: its `{wm}` midpoint, its image normal and the offset of the image's
/// crossing from the predicted position along it (px).
struct Measured {
    lens: usize,
    /// ∂(offset of the prediction along the normal)/∂δ at the pose measured at.
    row: SMatrix<f64, 1, 6>,
    offset: f64,
    /// The image normal the offset is measured along.
    normal: Vector2<f64>,
    /// The predicted crossing (px).
    pixel: Vector2<f64>,
}

/// d(lens point)/dδ for δ = (ω, v) applied on the left of `ll_T_wm`: `R_lens_ll [−[P_ll]× | I]`.
fn point_jacobian(lens_t_ll: &Pose, ll_p: &Point3<f64>) -> SMatrix<f64, 3, 6> {
    let p = ll_p.coords;
    let skew = Matrix3::new(0.0, -p.z, p.y, p.z, 0.0, -p.x, -p.y, p.x, 0.0);
    let r = *lens_t_ll.rotation.matrix();
    let mut j = SMatrix::<f64, 3, 6>::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(r * -skew));
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&r);
    j
}

/// Per edge and lens, whether the edge lies behind something the caller knows of under
/// `ll_t_wm` (`hidden(lens, lens_p)`): asked once per polish, the pose moves too little in it
/// to change the answer.
fn hidden_mask(
    lenses: &[EdgeLens; 2],
    model: &EdgeModel,
    ll_t_wm: &Pose,
    hidden: &dyn Fn(usize, &Point3<f64>) -> bool,
) -> Vec<[bool; 2]> {
    let lens_t_wm: [Pose; 2] = std::array::from_fn(|l| lenses[l].lens_t_ll * *ll_t_wm);
    model
        .edges
        .iter()
        .map(|e| std::array::from_fn(|l| hidden(l, &lens_t_wm[l].transform_point(&e.mid))))
        .collect()
}

/// Measure every usable edge of `model` in every lens under `ll_t_wm`, leaving out those
/// `hidden` marks.
fn measure(
    lenses: &[EdgeLens; 2],
    model: &EdgeModel,
    ll_t_wm: &Pose,
    settings: &PolishSettings,
    hidden: &[[bool; 2]],
) -> (Vec<Measured>, [Agreement; 2]) {
    // (contrast, edge) of every edge read with the print's polarity.
    let mut out: Vec<(f64, Measured)> = Vec::new();
    // Per lens, the contrast (light side minus dark side) of every edge that should show
    // (facing, in the image, resolved).
    let mut contrasts: [Vec<f64>; 2] = Default::default();
    for (l, lens) in lenses.iter().enumerate() {
        let lens_t_wm = lens.lens_t_ll * *ll_t_wm;
        let sample = |q: Vector2<f64>| lens.image.sample(q.x, q.y).map(f64::from);
        for (e, hidden) in model.edges.iter().zip(hidden) {
            if hidden[l] || facing_cosine(&lens_t_wm, e.mid) < settings.min_facing_cosine {
                continue;
            }
            let lens_p = lens_t_wm.transform_point(&e.mid);
            let Ok((q, jp)) = lens.camera.project_with_jacobian(&lens_p) else {
                continue;
            };
            let q = Vector2::new(q.x, q.y);
            // The cell centres either side, through the projection's Jacobian (a cell is a
            // few pixels: the linearisation is exact to far below a pixel).
            let across = jp * lens_t_wm.transform_vector(&(e.light - e.dark));
            let (qd, ql) = (q - 0.5 * across, q + 0.5 * across);
            let s = across.norm();
            if s < settings.min_cell_px {
                continue;
            }
            let n = across / s;
            let (Some(id), Some(il), Some(ie)) = (sample(qd), sample(ql), sample(q)) else {
                continue;
            };
            let c = il - id;
            contrasts[l].push(c);
            if c <= 0.0 {
                continue;
            }
            // The mid-grey crossing, from the slope at the prediction: the steeper of the
            // image's own (over ±½ px) and the ramp from the dark centre to the light one
            // (c / s), so that a sharp edge is not overshot and a flat stretch not run off;
            // at most half a cell away.
            let (Some(ip), Some(im)) = (sample(q + 0.5 * n), sample(q - 0.5 * n)) else {
                continue;
            };
            let slope = (ip - im).max(c / s);
            let offset = ((0.5 * (id + il) - ie) / slope).clamp(-0.5 * s, 0.5 * s);
            let ll_p = ll_t_wm.transform_point(&e.mid);
            let row = n.transpose() * jp * point_jacobian(&lens.lens_t_ll, &ll_p);
            out.push((
                c,
                Measured {
                    lens: l,
                    row,
                    offset,
                    normal: n,
                    pixel: q,
                },
            ));
        }
    }
    let agreement = std::array::from_fn(|l| Agreement::of(&contrasts[l], settings));
    if out.is_empty() {
        return (Vec::new(), agreement);
    }
    let mut contrasts: Vec<f64> = out.iter().map(|(c, _)| *c).collect();
    contrasts.sort_by(f64::total_cmp);
    let median = contrasts[contrasts.len() / 2];
    let kept = out
        .into_iter()
        .filter(|(c, _)| *c >= settings.min_relative_contrast * median)
        .map(|(_, m)| m)
        .collect();
    (kept, agreement)
}

/// How a lens's edges read against the print's polarity.
#[derive(Clone, Copy, Debug)]
struct Agreement {
    /// Share of all the edges that should show.
    all: f64,
    /// Share among those that read at all (see [`Polished::voting_polarity`]).
    voting: f64,
}

impl Agreement {
    fn of(contrasts: &[f64], settings: &PolishSettings) -> Self {
        if contrasts.is_empty() {
            return Self {
                all: 0.0,
                voting: 0.0,
            };
        }
        let mut magnitudes: Vec<f64> = contrasts.iter().map(|c| c.abs()).collect();
        magnitudes.sort_by(f64::total_cmp);
        let bar = settings.min_relative_contrast * magnitudes[3 * magnitudes.len() / 4];
        let agreeing = contrasts.iter().filter(|&&c| c >= bar && c > 0.0).count();
        let contradicting = contrasts.iter().filter(|&&c| c <= -bar && c < 0.0).count();
        Self {
            all: contrasts.iter().filter(|&&c| c > 0.0).count() as f64 / contrasts.len() as f64,
            voting: agreeing as f64 / (agreeing + contradicting).max(1) as f64,
        }
    }
}

/// The normal equations of one round of the polish and what went into them.
struct Round {
    jtj: Matrix6<f64>,
    /// Weighted squared residuals, edges and corners.
    cost: f64,
    /// Residual rows (one per edge, two per corner).
    rows: usize,
    /// Edges per lens.
    counts: [usize; 2],
}

/// Polish `start` (`ll_T_wm`) on the edges of `model` and the lenses' corner observations.
/// `None` when too few edges are in view or a step leaves the lenses.
pub fn polish(
    lenses: &[EdgeLens; 2],
    model: &EdgeModel,
    start: &Pose,
    settings: &PolishSettings,
    hidden: &dyn Fn(usize, &Point3<f64>) -> bool,
) -> Option<Polished> {
    let mut pose = *start;
    let mask = hidden_mask(lenses, model, start, hidden);
    let mut last_agreement = [Agreement {
        all: f64::NAN,
        voting: f64::NAN,
    }; 2];
    // The last round, its edges and the pose they were measured at.
    let mut last: Option<(Round, Vec<Measured>, Pose)> = None;
    for _ in 0..settings.iterations {
        let (measured, agreement) = measure(lenses, model, &pose, settings, &mask);
        last_agreement = agreement;
        if measured.len() < 24 {
            return None;
        }
        let (round, jtr) = normal_equations(lenses, &measured, &pose, settings)?;
        let step = round.jtj.cholesky()?.solve(&(-jtr));
        if !step.iter().all(|v| v.is_finite()) {
            return None;
        }
        last = Some((round, measured, pose));
        pose = perturbed(&pose, &step);
        // Once the marker moves by less than a micrometre and a hundredth of a degree the
        // edges are measured as well as they can be. (The step turns about the {ll} origin:
        // the marker's own motion is v + ω × t.)
        let w = Vector3::new(step[0], step[1], step[2]);
        let moved = Vector3::new(step[3], step[4], step[5]) + w.cross(&pose.translation);
        if w.norm() < 2e-4 && moved.norm() < 1e-6 {
            break;
        }
    }
    let (
        Round {
            jtj,
            cost,
            rows: m,
            counts,
        },
        measured,
        measured_at,
    ) = last?;
    if !pose.is_finite() {
        return None;
    }
    let dof = (m as f64 - 6.0).max(1.0);
    let (bias, design_effect) = shared_error(lenses, &measured, &measured_at, settings)?;
    let sigma2 = (cost / dof).max(0.05 * 0.05) * design_effect;
    let cov = bias.covariance(&jtj.try_inverse()?, sigma2);
    Some(Polished {
        ll_t_wm: pose,
        std: std_of(&pose, &cov),
        edges: counts,
        polarity: last_agreement.map(|a| a.all),
        voting_polarity: last_agreement.map(|a| a.voting),
    })
}

/// One Gauss–Newton round's normal equations at `pose`: the edges measured (Huber-weighted
/// offsets along their normals) and the lenses' corner observations at their pixels. `None`
/// when a corner leaves its lens's valid field.
fn normal_equations(
    lenses: &[EdgeLens; 2],
    measured: &[Measured],
    pose: &Pose,
    settings: &PolishSettings,
) -> Option<(Round, Vector6<f64>)> {
    let mut jtj = Matrix6::zeros();
    let mut jtr = Vector6::zeros();
    let (mut cost, mut m) = (0.0, 0);
    let mut counts = [0usize; 2];
    for e in measured {
        let j = e.row;
        // The prediction should move by `offset` along the normal.
        let r = -e.offset;
        let w = if r.abs() <= settings.huber_px {
            1.0
        } else {
            settings.huber_px / r.abs()
        };
        jtj += w * j.transpose() * j;
        jtr += w * j.transpose() * r;
        cost += w * r * r;
        m += 1;
        counts[e.lens] += 1;
    }
    // The corner observations, at their measured pixels.
    for lens in lenses {
        for o in lens.points {
            let (r, j) = corner_row(lens, o, pose)?;
            jtj += j.transpose() * j;
            jtr += j.transpose() * r;
            cost += r.norm_squared();
            m += 2;
        }
    }
    Some((
        Round {
            jtj,
            cost,
            rows: m,
            counts,
        },
        jtr,
    ))
}

/// A corner observation's residual (px) at `pose` and its Jacobian in `δ`; `None` when it
/// leaves the lens's valid field.
fn corner_row(
    lens: &EdgeLens,
    o: &Observation,
    pose: &Pose,
) -> Option<(Vector2<f64>, SMatrix<f64, 2, 6>)> {
    let ll_p = pose.transform_point(&o.wm_p);
    let lens_p = lens.lens_t_ll.transform_point(&ll_p);
    let (q, jp) = lens.camera.project_with_jacobian(&lens_p).ok()?;
    let r = Vector2::new(q.x - o.pixel.x, q.y - o.pixel.y);
    Some((r, jp * point_jacobian(&lens.lens_t_ll, &ll_p)))
}

/// What many edges do not average down, of the round measured at `pose`: the fit's response
/// to each lens's shared error field ([`BiasScores`]) and the neighbouring edges' correlation
/// ([`design_effect`]). Once per polish, at its last round.
fn shared_error(
    lenses: &[EdgeLens; 2],
    measured: &[Measured],
    pose: &Pose,
    settings: &PolishSettings,
) -> Option<(BiasScores, f64)> {
    let pixels: [Vec<Vector2<f64>>; 2] = std::array::from_fn(|l| {
        let edges = measured.iter().filter(|e| e.lens == l).map(|e| e.pixel);
        edges
            .chain(lenses[l].points.iter().map(|o| o.pixel.coords))
            .collect()
    });
    let mut bias = BiasScores::new([&pixels[0], &pixels[1]]);
    let mut offsets: [Vec<f64>; 2] = Default::default();
    for e in measured {
        offsets[e.lens].push(e.offset);
        let w = if e.offset.abs() <= settings.huber_px {
            1.0
        } else {
            settings.huber_px / e.offset.abs()
        };
        // A shift s of the lens's image moves the crossing by n·s along the normal.
        bias.add(e.lens, e.pixel, e.normal, &(w * e.row));
    }
    for (l, lens) in lenses.iter().enumerate() {
        for o in lens.points {
            let (_, j) = corner_row(lens, o, pose)?;
            for (axis, response) in [Vector2::x(), Vector2::y()].into_iter().enumerate() {
                bias.add(
                    l,
                    o.pixel.coords,
                    response,
                    &j.fixed_rows::<1>(axis).into_owned(),
                );
            }
        }
    }
    Some((bias, design_effect(&offsets.each_ref().map(Vec::as_slice))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::draw_markers;
    use ctwin_assets::catalog::Catalog;
    use ctwin_assets::element::elements;
    use ctwin_assets::geometry::BETA;
    use ctwin_geometry::camera::StereoRig;

    #[test]
    fn edges_without_contrast_do_not_vote_and_edges_against_the_print_do() {
        let settings = PolishSettings::default();
        // 60 edges as printed, 40 under something uniform (a key): noise either way.
        let mut contrasts: Vec<f64> = (0..60).map(|k| 0.3 + 0.001 * k as f64).collect();
        contrasts.extend((0..40).map(|k| if k % 2 == 0 { 0.01 } else { -0.01 }));
        let a = Agreement::of(&contrasts, &settings);
        assert!((a.all - 0.8).abs() < 1e-12, "{a:?}");
        assert_eq!(a.voting, 1.0);
        // Ten edges reading against the print, with contrast: they vote.
        contrasts.extend([-0.3; 10]);
        let a = Agreement::of(&contrasts, &settings);
        assert!((a.voting - 60.0 / 70.0).abs() < 1e-12, "{a:?}");
        assert_eq!(Agreement::of(&[], &settings).voting, 0.0);
    }

    #[test]
    fn a_tilted_start_is_pulled_back_onto_the_pattern() {
        // A far marker drawn by ray casting; the start is tilted by 2° about an axis across
        // the marker and shifted 0.2 mm: the polish brings it back within a tenth of that.
        let rig = StereoRig::default_endoscope();
        let catalog = Catalog::committed().unwrap();
        let design = catalog.marker(3).unwrap();
        let truth = crate::tests::placement(0.12, 1.0, 0.7, [0.003, -0.002]);
        let rl_t_ll = rig.ll_t_rl.inverse();
        let left = draw_markers(&rig.left, &[(truth, &design)]);
        let right = draw_markers(&rig.right, &[(rl_t_ll * truth, &design)]);
        let model = EdgeModel::new(&design, &elements());
        let lenses = [
            EdgeLens {
                camera: &rig.left,
                lens_t_ll: Pose::identity(),
                image: &left,
                points: &[],
            },
            EdgeLens {
                camera: &rig.right,
                lens_t_ll: rl_t_ll,
                image: &right,
                points: &[],
            },
        ];
        let tilt = nalgebra::Rotation3::from_scaled_axis(
            truth.rotation * Vector3::new(2f64.to_radians(), 0.0, 0.0),
        );
        let start = Pose::new(
            tilt * truth.rotation,
            truth.translation + Vector3::new(0.0002, 0.0, 0.0),
        );
        let settings = PolishSettings {
            iterations: 12,
            ..PolishSettings::default()
        };
        let p = polish(&lenses, &model, &start, &settings, &|_, _| false).expect("polished");
        let e = ctwin_geometry::pose::angle_error(&p.ll_t_wm.rotation, &truth.rotation).norm();
        let d = (p.ll_t_wm.translation - truth.translation).norm();
        eprintln!(
            "polish: {:.3}° {:.4} mm, edges {:?}, std {:.3}° {:.4} mm",
            e.to_degrees(),
            d * 1e3,
            p.edges,
            p.std[1].to_degrees(),
            p.std[0] * 1e3,
        );
        assert!(p.polarity.iter().all(|&a| a > 0.97), "{:?}", p.polarity);
        // Readings that are not this marker's: rolled by one and by two corner spacings (the
        // cycled row repeats every two: only the distinctive row tells), and another design.
        let other = catalog.marker(7).unwrap();
        let other_model = EdgeModel::new(&other, &elements());
        for (what, pose, model) in [
            (
                "rolled by β",
                truth
                    * Pose::from_rotation(nalgebra::Rotation3::from_axis_angle(
                        &Vector3::z_axis(),
                        BETA,
                    )),
                &model,
            ),
            (
                "rolled by 2β",
                truth
                    * Pose::from_rotation(nalgebra::Rotation3::from_axis_angle(
                        &Vector3::z_axis(),
                        2.0 * BETA,
                    )),
                &model,
            ),
            ("marker 7", truth, &other_model),
        ] {
            let q = polish(&lenses, model, &pose, &settings, &|_, _| false);
            eprintln!("{what}: {:?}", q.map(|q| (q.polarity, q.edges)));
            if let Some(q) = q {
                assert!(
                    q.polarity.iter().all(|&a| a < CONFIRMING_POLARITY),
                    "{what}: {:?}",
                    q.polarity
                );
            }
        }
        // The corner ring alone reads 1–2.5° at this range; the edges bring a 2° error to
        // below a tenth of a degree and 0.2 mm to below 0.05 mm.
        assert!(e < 0.1f64.to_radians(), "{}°", e.to_degrees());
        assert!(d < 0.05e-3, "{} mm", d * 1e3);
    }
}
