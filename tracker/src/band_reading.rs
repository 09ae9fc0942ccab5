//! Reading a row on the cycled band's cell edges, where its own span cannot: a pose polished on
//! the edges every marker of the row's cycled unit shares, and the distinctive units of the
//! whole arc the lens sees read under it ([`distinctive::identify`](super::distinctive::identify)
//! for a row whose span left the identity open, [`identify_from_starts`] for a row too short for
//! IPPE).

use super::edge_align::{EdgeLens, EdgeModel, PolishSettings, polish};
use super::facing::facing_cosine;
use super::stereo_refine::Observation;
use super::template_match::{MarkerTemplates, ncc, sample_surface};
use super::unit_reading::{
    CornerRow, IDENTITY_MARGIN, Identified, UnitSamples, best_reading, read_distinctive_units,
    row_span,
};
use crate::error::IdentifyError;
use ctwin_assets::geometry::{BETA, CORNERS, DISTINCTIVE_Z, ELEMENT, RADIUS, corner_positions};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::CameraModel;
use ctwin_geometry::grey::GreyImage;
use nalgebra::{Point3, Rotation3, Vector3};

/// The cycled band's edges of a row's cycled unit, and how many more rows a search may read
/// on them ([`TrackerConfig::max_band_readings`](super::TrackerConfig::max_band_readings)).
pub struct BandReadings<'a> {
    /// The cycled band ([`EdgeModel::cycled_band`]).
    pub model: &'a EdgeModel,
    /// Readings left.
    pub left: &'a mut usize,
}

impl<'a> BandReadings<'a> {
    /// The band, counting one reading, or `None` when none is left.
    pub fn take(&mut self) -> Option<&'a EdgeModel> {
        (*self.left > 0).then(|| {
            *self.left -= 1;
            self.model
        })
    }
}

/// A row too short for IPPE read from pose hypotheses `starts` (`lens_T_wmA`, x through the
/// row's relative corner 0; see [`corner_frame`](super::corner_frame)): each polished on the
/// cycled band near the row (`model` between one and a half corners beyond each end), then
/// on the whole band, and the whole arc read under those that hold, the identity rule as for
/// a full row.
#[allow(clippy::too_many_arguments)]
pub fn identify_from_starts(
    image: &GreyImage,
    camera: &CameraModel,
    row: &CornerRow,
    templates: &[MarkerTemplates],
    candidates: &[usize],
    others: &[usize],
    model: &EdgeModel,
    starts: &[Pose],
) -> Result<Identified, IdentifyError> {
    let Some(&first) = candidates.first() else {
        return Err(IdentifyError::NoDistinctiveUnit);
    };
    let unit = templates[first].cycled_unit;
    let (jmin, jmax) = row_span(row);
    let near = model.between_angles(
        (row.parity as f64 + jmin as f64 - 1.5) * BETA,
        (row.parity as f64 + jmax as f64 + 1.5) * BETA,
    );
    let mut poses: Vec<Pose> = Vec::new();
    let mut readings = Vec::new();
    for start in starts {
        let Some(fine) = polish_on_cycled_band(image, camera, row, &near, start)
            .and_then(|coarse| polish_on_cycled_band(image, camera, row, model, &coarse))
        else {
            continue;
        };
        if !cycled_unit_stands(image, camera, &fine, row, templates, unit) {
            continue;
        }
        // Starts that polish onto the same pose read alike: once is enough.
        let same = |p: &Pose| {
            (p.translation - fine.translation).norm() < 0.1 * ELEMENT
                && ctwin_geometry::pose::angle_error(&p.rotation, &fine.rotation).norm() < 0.02
        };
        if poses.iter().any(same) {
            continue;
        }
        let samples = arc_samples(image, camera, &fine, row);
        let markers = candidates.iter().chain(others).copied();
        read_distinctive_units(
            &samples,
            poses.len(),
            row.parity,
            templates,
            markers,
            &mut readings,
        );
        poses.push(fine);
    }
    best_reading(readings, &poses, row, others)
}

/// Whether the cycled unit `unit` reads over the whole arc under `lens_t_wma` (the cycled
/// units re-projected at every corner that faces the lens by [`ARC_FACING_COSINE`]) better than
/// every other cycled unit deployed (in `templates`) by [`IDENTITY_MARGIN`] summed correlation.
///
/// Why: the identity rule compares only markers of the row's cycled unit, which the
/// first-corner match chose at one corner and a full row's agreement confirms. A pose
/// polished on the band from a short or doubtful row has no such check, and markers of two
/// cycled units that differ by an element share their distinctive groups: in the 5000-frame
/// sweep five such readings named the marker of the same group two cycled units away.
pub(super) fn cycled_unit_stands(
    image: &GreyImage,
    camera: &CameraModel,
    lens_t_wma: &Pose,
    row: &CornerRow,
    templates: &[MarkerTemplates],
    unit: [u8; 4],
) -> bool {
    let (jmin, _) = row_span(row);
    let samples: Vec<(usize, [f32; 64])> = (jmin - 11..=jmin + 12)
        .filter_map(|j| {
            let a = j as f64 * BETA;
            let corner = Point3::new(RADIUS * a.cos(), RADIUS * a.sin(), 0.0);
            if facing_cosine(lens_t_wma, corner) < ARC_FACING_COSINE {
                return None;
            }
            let parity = (row.parity as i32 + j).rem_euclid(2) as usize;
            sample_surface(image, camera, lens_t_wma, a, 0.0).map(|s| (parity, s))
        })
        .collect();
    let mut scored: Vec<[u8; 4]> = Vec::new();
    let (mut own, mut best_other) = (None, f64::NEG_INFINITY);
    for t in templates {
        if scored.contains(&t.cycled_unit) {
            continue;
        }
        scored.push(t.cycled_unit);
        let score: f64 = samples.iter().map(|(p, s)| ncc(s, t.cycled[*p])).sum();
        if t.cycled_unit == unit {
            own = Some(score);
        } else {
            best_other = best_other.max(score);
        }
    }
    own.is_some_and(|o| o - best_other >= IDENTITY_MARGIN)
}

/// Least share of the cycled band's edges that must read with the print's polarity under the
/// pose polished on them for the whole arc to be read under it.
pub const ARC_POLARITY: f64 = 0.8;
/// Least facing cosine of a distinctive unit read over the whole arc: nearer grazing, its
/// 8×8 samples cover a sliver of the unit.
pub const ARC_FACING_COSINE: f64 = 0.3;

/// `lens_T_wmA` polished in this lens on the edges of the cycled band (`model`, the same for
/// every marker of the row's cycled unit and repeating every two corners, so the row's parity
/// places it) and the row's corners: a pose pinned over the whole band the lens sees, where
/// IPPE on the row alone is pinned over the row's span. `None` when the polish fails or the
/// band does not read as printed under it ([`ARC_POLARITY`]).
pub(super) fn polish_on_cycled_band(
    image: &GreyImage,
    camera: &CameraModel,
    row: &CornerRow,
    model: &EdgeModel,
    lens_t_wma: &Pose,
) -> Option<Pose> {
    // {wmA} is {wm} turned by the parity's corners about z (any roll of that parity places
    // the cycled band alike).
    let turn = |corners: f64| {
        Pose::from_rotation(Rotation3::from_axis_angle(
            &Vector3::z_axis(),
            corners * BETA,
        ))
    };
    let wm_corners = corner_positions();
    let observations: Vec<Observation> = row
        .indices
        .iter()
        .zip(&row.pixels)
        .map(|(&j, px)| Observation {
            wm_p: wm_corners[(row.parity as i32 + j).rem_euclid(CORNERS as i32) as usize],
            pixel: nalgebra::Point2::new(px.x, px.y),
        })
        .collect();
    let lens = EdgeLens {
        camera,
        lens_t_ll: Pose::identity(),
        image,
        points: &observations,
    };
    // The polish fits two lenses; the second is this one again with all its edges hidden and
    // no corners, so it adds nothing.
    let lenses = [
        lens,
        EdgeLens {
            camera,
            lens_t_ll: Pose::identity(),
            image,
            points: &[],
        },
    ];
    let start = *lens_t_wma * turn(-(row.parity as f64));
    let polished = polish(
        &lenses,
        model,
        &start,
        &PolishSettings::default(),
        &|l, _| l == 1,
    )?;
    (polished.voting_polarity[0] >= ARC_POLARITY)
        .then(|| polished.ll_t_wm * turn(row.parity as f64))
}

/// The units all round the marker, each once, that face the lens by [`ARC_FACING_COSINE`].
pub(super) fn arc_samples(
    image: &GreyImage,
    camera: &CameraModel,
    lens_t_wma: &Pose,
    row: &CornerRow,
) -> UnitSamples {
    let (jmin, _) = row_span(row);
    (jmin - 11..=jmin + 12)
        .map(|j| {
            let a = j as f64 * BETA;
            let centre = Point3::new(RADIUS * a.cos(), RADIUS * a.sin(), DISTINCTIVE_Z);
            let faces = facing_cosine(lens_t_wma, centre) >= ARC_FACING_COSINE;
            (
                j,
                faces
                    .then(|| sample_surface(image, camera, lens_t_wma, a, DISTINCTIVE_Z))
                    .flatten(),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::distinctive::tests::markers_3_and_4;
    use crate::synthetic::draw_markers;
    use crate::tests::placement;
    use nalgebra::Vector2;

    #[test]
    fn a_row_of_three_corners_reads_from_a_coarse_corner_frame_polished_on_the_cycled_band() {
        use crate::corner_frame::corner_frame_poses;
        use crate::template_match::MatchedCorner;
        let (rig, designs, templates, model) = markers_3_and_4();
        let truth = placement(0.08, 55f64.to_radians(), -8.0 * BETA, [0.002, 0.001]);
        let img = draw_markers(&rig.left, &[(truth, &designs[0])]);
        let project = |p: Point3<f64>| {
            let q = rig.left.project(&truth.transform_point(&p)).unwrap();
            Vector2::new(q.x, q.y)
        };
        // Corners 7 to 9 only (a key over the rest, say): too few for IPPE.
        let pixels: Vec<_> = (7..10).map(|i| project(corner_positions()[i])).collect();
        let row = CornerRow {
            indices: (0..3).collect(),
            pixels: pixels.clone(),
            parity: 1,
        };
        // The frame as the matcher gives it, coarsely: the axis' element 10 % short and
        // turned by 4°.
        let c = corner_positions()[7];
        let up = project(c + Vector3::z() * ctwin_assets::geometry::ELEMENT) - pixels[0];
        let up = nalgebra::Rotation2::new(4f64.to_radians()) * up * 0.9;
        let right = pixels[1] - pixels[0];
        let corner = MatchedCorner {
            pixel: pixels[0],
            right,
            up,
            score: 1.0,
        };
        let starts = corner_frame_poses(&rig.left, &corner, right);
        assert!(!starts.is_empty());
        let id = identify_from_starts(
            &img,
            &rig.left,
            &row,
            &templates,
            &[0, 1],
            &[],
            &model,
            &starts,
        )
        .unwrap();
        assert_eq!(id.marker, 0);
        assert!(!id.ambiguous, "margin {}", id.margin);
        assert_eq!(id.corners[0].0, 7);
        let d = (id.lens_t_wm.translation - truth.translation).norm();
        let r = ctwin_geometry::pose::angle_error(&id.lens_t_wm.rotation, &truth.rotation).norm();
        assert!(
            d < 0.5e-3 && r < 2f64.to_radians(),
            "{} mm {}°",
            d * 1e3,
            r.to_degrees()
        );
        // Only the other marker looked for, this one deployed: recognised as this one's.
        assert_eq!(
            identify_from_starts(
                &img,
                &rig.left,
                &row,
                &templates,
                &[1],
                &[0],
                &model,
                &starts
            )
            .unwrap_err(),
            IdentifyError::OtherMarker(0)
        );
    }
}
