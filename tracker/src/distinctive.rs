//! From an ordered corner row to a marker pose in one lens: IPPE for the intermediate frame
//! (x through the first corner found), then the distinctive units re-projected through both
//! IPPE solutions and template-matched, giving the roll (which corner lies under 'A'), the
//! marker identity and the right IPPE solution.

use super::band_reading::{BandReadings, arc_samples, cycled_unit_stands, polish_on_cycled_band};
use super::template_match::MarkerTemplates;
pub use super::unit_reading::{
    CYCLED_AGREEMENT, CornerRow, DISTINCTIVE_MATCH, IDENTITY_MARGIN, Identified,
    UNITS_TO_STAND_ALONE, facing_at,
};
use super::unit_reading::{
    best_reading, faces_camera, read_distinctive_units, row_agreement, row_poses, span_samples,
};
pub use crate::error::IdentifyError;
use ctwin_geometry::camera::CameraModel;
use ctwin_geometry::grey::GreyImage;

/// Read a row: `candidates` are the deployed markers (indices into `templates`) whose cycled
/// unit matched and that are looked for; `others` are deployed markers with the same cycled
/// unit that are not (already found, say). A row that reads best as one of `others` is
/// reported as [`IdentifyError::OtherMarker`], never as a candidate.
pub fn identify(
    image: &GreyImage,
    camera: &CameraModel,
    row: &CornerRow,
    templates: &[MarkerTemplates],
    candidates: &[usize],
    others: &[usize],
    band: Option<&mut BandReadings<'_>>,
) -> Result<Identified, IdentifyError> {
    let poses = row_poses(camera, row)?;
    let cycled = candidates
        .first()
        .map(|&m| templates[m].cycled)
        .ok_or(IdentifyError::NoDistinctiveUnit)?;
    let markers = || candidates.iter().chain(others).copied();
    let unit = templates[candidates[0]].cycled_unit;
    let mut readings = Vec::new();
    let mut standing = Vec::new();
    for (p, lens_t_wma) in poses.iter().enumerate() {
        if !faces_camera(lens_t_wma, &row.indices) {
            continue;
        }
        // The row must read as the cycled row under this pose: a distinctive unit can look
        // like a cycled corner, and a row started there re-projects the cycled units wrongly.
        if row_agreement(image, camera, lens_t_wma, row, &cycled) < CYCLED_AGREEMENT {
            continue;
        }
        standing.push(p);
        let samples = span_samples(image, camera, lens_t_wma, row);
        read_distinctive_units(&samples, p, row.parity, templates, markers(), &mut readings);
    }
    let over_row = best_reading(readings, &poses, row, others);
    // A row sure of a marker on a single unit is read over the whole arc too, which must
    // name the same marker.
    let settled = match &over_row {
        Ok(id) => !id.ambiguous && id.units_seen >= UNITS_TO_STAND_ALONE,
        Err(e) => matches!(e, IdentifyError::OtherMarker(_)),
    };
    let Some(model) = band.filter(|_| !settled).and_then(|b| b.take()) else {
        return over_row;
    };
    // The row's span left the identity open: the whole arc the lens sees, under poses that
    // the cycled band pins over all of it.
    let mut arc_poses = poses;
    let mut readings = Vec::new();
    for &p in &standing {
        let Some(polished) = polish_on_cycled_band(image, camera, row, model, &poses[p])
            .filter(|pose| cycled_unit_stands(image, camera, pose, row, templates, unit))
        else {
            continue;
        };
        arc_poses[p] = polished;
        let samples = arc_samples(image, camera, &polished, row);
        read_distinctive_units(&samples, p, row.parity, templates, markers(), &mut readings);
    }
    if readings.is_empty() {
        return over_row;
    }
    match (best_reading(readings, &arc_poses, row, others), &over_row) {
        // The arc's reading stands in for the row's where it names a rival, or leads by more.
        (Err(IdentifyError::OtherMarker(m)), _) => Err(IdentifyError::OtherMarker(m)),
        // A sure row on one unit that the arc reads as another marker: neither stands.
        (Ok(arc), Ok(row)) if !row.ambiguous && arc.marker != row.marker => Ok(Identified {
            ambiguous: true,
            margin: 0.0,
            ..row.clone()
        }),
        (Ok(arc), Ok(row)) if arc.margin > row.margin => Ok(arc),
        (Ok(arc), Err(_)) => Ok(arc),
        _ => over_row,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::edge_align::EdgeModel;
    use crate::synthetic::draw_markers;
    use crate::tests::placement;
    use ctwin_assets::catalog::Catalog;
    use ctwin_assets::element::elements;
    use ctwin_assets::geometry::{BETA, DISTINCTIVE_Z, RADIUS, corner_positions};
    use ctwin_geometry::camera::StereoRig;
    use nalgebra::{Point3, Vector2};

    /// The rig, markers 3 and 4 (which share their cycled unit), their templates and their
    /// cycled band.
    pub(crate) fn markers_3_and_4() -> (
        StereoRig,
        [ctwin_assets::catalog::MarkerDesign; 2],
        Vec<MarkerTemplates>,
        EdgeModel,
    ) {
        let catalog = Catalog::committed().unwrap();
        let e = elements();
        let designs = [catalog.marker(3).unwrap(), catalog.marker(4).unwrap()];
        let templates = designs
            .iter()
            .map(|d| MarkerTemplates::new(d, &e))
            .collect();
        let band = EdgeModel::new(&designs[0], &e).cycled_band();
        (StereoRig::default_endoscope(), designs, templates, band)
    }

    #[test]
    fn a_row_reads_as_its_marker_with_the_right_roll() {
        // Markers 3 and 4 share their cycled unit; 3 is drawn, rolled so that corner 5 faces.
        let (rig, designs, templates, _) = markers_3_and_4();
        let truth = placement(0.06, 85f64.to_radians(), -5.0 * BETA, [0.001, 0.0]);
        let img = draw_markers(&rig.left, &[(truth, &designs[0])]);
        // The row from corner 3 to 7, relative indices 0..5 from corner 3 (odd).
        let pixels: Vec<_> = (3..8)
            .map(|i| {
                let p = rig
                    .left
                    .project(&truth.transform_point(&corner_positions()[i]))
                    .unwrap();
                Vector2::new(p.x, p.y)
            })
            .collect();
        let row = CornerRow {
            indices: (0..5).collect(),
            pixels,
            parity: 1,
        };
        let id = identify(&img, &rig.left, &row, &templates, &[0, 1], &[], None).unwrap();
        assert_eq!(id.marker, 0);
        assert!(!id.ambiguous);
        assert_eq!(id.corners[0].0, 3);
        let d = (id.lens_t_wm.translation - truth.translation).norm();
        let r = ctwin_geometry::pose::angle_error(&id.lens_t_wm.rotation, &truth.rotation).norm();
        assert!(d < 0.5e-3 && r < 2f64.to_radians(), "{d} {r}");
        // Looking only for 4 while 3 is deployed: the row is 3's, not a misread 4.
        assert_eq!(
            identify(&img, &rig.left, &row, &templates, &[1], &[0], None).unwrap_err(),
            IdentifyError::OtherMarker(0)
        );
        // Looking only for 4, 3 not deployed: no distinctive unit of 4 is there.
        assert!(identify(&img, &rig.left, &row, &templates, &[1], &[], None).is_err());
    }

    #[test]
    fn a_row_whose_own_unit_is_hidden_reads_from_the_rest_of_the_arc() {
        let (rig, designs, templates, model) = markers_3_and_4();
        // Corner 8 faces the lens; the row is corners 6 to 9, whose span (one corner beyond
        // each end) holds one distinctive unit, C above corner 8.
        let truth = placement(0.06, 85f64.to_radians(), -8.0 * BETA, [0.001, 0.0]);
        let img = draw_markers(&rig.left, &[(truth, &designs[0])]);
        // Unit C painted over mid-grey, as a smear on the lens would hide it.
        let (w, rect) = (img.rect().width(), *img.rect());
        let img = img
            .edited(|data| {
                for a in 0..=60 {
                    for z in 0..=60 {
                        let angle = (7.0 + a as f64 / 30.0) * BETA;
                        let z = DISTINCTIVE_Z
                            + (z as f64 / 30.0 - 1.0) * 1.1 * ctwin_assets::geometry::ELEMENT;
                        let p = Point3::new(RADIUS * angle.cos(), RADIUS * angle.sin(), z);
                        let q = rig.left.project(&truth.transform_point(&p)).unwrap();
                        for dy in -1..=1 {
                            for dx in -1..=1 {
                                let (x, y) = (q.x as i32 + dx - rect.x0, q.y as i32 + dy - rect.y0);
                                data[y as usize * w + x as usize] = 0.5;
                            }
                        }
                    }
                }
            })
            .unwrap();
        let pixels: Vec<_> = (6..10)
            .map(|i| {
                let p = rig
                    .left
                    .project(&truth.transform_point(&corner_positions()[i]))
                    .unwrap();
                Vector2::new(p.x, p.y)
            })
            .collect();
        let row = CornerRow {
            indices: (0..4).collect(),
            pixels,
            parity: 0,
        };
        // The row's span alone cannot tell.
        let over_row = identify(&img, &rig.left, &row, &templates, &[0, 1], &[], None);
        assert!(
            over_row.as_ref().map_or(true, |id| id.ambiguous),
            "{over_row:?}"
        );
        // The arc, under the pose the cycled band pins, shows units B and D.
        let id = identify(
            &img,
            &rig.left,
            &row,
            &templates,
            &[0, 1],
            &[],
            Some(&mut BandReadings {
                model: &model,
                left: &mut 1,
            }),
        )
        .unwrap();
        assert_eq!(id.marker, 0);
        assert!(!id.ambiguous, "margin {}", id.margin);
        assert_eq!(id.corners[0].0, 6);
        assert!(id.units_seen >= 2, "{}", id.units_seen);
        let d = (id.lens_t_wm.translation - truth.translation).norm();
        let r = ctwin_geometry::pose::angle_error(&id.lens_t_wm.rotation, &truth.rotation).norm();
        assert!(d < 0.5e-3 && r < 2f64.to_radians(), "{d} {r}");
        // The other marker of the cycled unit, alone deployed, is not read into it.
        let band = Some(&mut BandReadings {
            model: &model,
            left: &mut 1,
        });
        assert!(identify(&img, &rig.left, &row, &templates, &[1], &[], band).is_err());
        // With no reading left on the band, the row's span alone decides.
        let spent = Some(&mut BandReadings {
            model: &model,
            left: &mut 0,
        });
        let id = identify(&img, &rig.left, &row, &templates, &[0, 1], &[], spent);
        assert!(id.as_ref().map_or(true, |id| id.ambiguous), "{id:?}");
    }
}
