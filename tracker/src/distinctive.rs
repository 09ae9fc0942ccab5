//! From an ordered corner row to a marker pose in one lens: IPPE for the intermediate frame
//! (x through the first corner found), then the distinctive units re-projected through both
//! IPPE solutions and template-matched, giving the roll (which corner lies under 'A'), the
//! marker identity and the right IPPE solution.

use super::band_reading::{BandReadings, arc_samples, cycled_unit_stands, polish_on_cycled_band};
use super::ippe::ippe;
use super::stereo_refine::{LensObservations, Observation, refine_pose};
use super::template_match::{MarkerTemplates, ncc, sample_surface};
use ctwin_assets::geometry::{BETA, CORNERS, DISTINCTIVE, DISTINCTIVE_Z, RADIUS};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::CameraModel;
use ctwin_geometry::grey::GreyImage;
use nalgebra::{Point3, Rotation3, Vector2, Vector3};

/// Correlation a distinctive unit must reach to count as seen.
pub const DISTINCTIVE_MATCH: f64 = 0.5;
/// Mean correlation the re-projected cycled units of a row must reach.
pub const CYCLED_AGREEMENT: f64 = 0.5;
/// How much better (summed correlation) the chosen reading must be than the next one.
pub const IDENTITY_MARGIN: f64 = 0.4;

/// A corner row in one lens: corner `j` (relative index, angle `j β` from the first corner)
/// seen at a pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct CornerRow {
    /// Relative corner indices, increasing angle.
    pub indices: Vec<i32>,
    /// Their sub-pixel positions.
    pub pixels: Vec<Vector2<f64>>,
    /// Parity of relative index 0 (0 even, 1 odd in `{wm}`).
    pub parity: usize,
}

/// One lens's reading of a marker.
#[derive(Clone, Debug, PartialEq)]
pub struct Identified {
    /// Which deployed marker (index into the list given).
    pub marker: usize,
    /// `lens_T_wm`.
    pub lens_t_wm: Pose,
    /// `{wm}` index of every corner of the row, with its pixel.
    pub corners: Vec<(usize, Vector2<f64>)>,
    /// Summed correlation of the distinctive units read.
    pub score: f64,
    /// Distinctive units that matched.
    pub units_seen: usize,
    /// Whether the next-best reading came within [`IDENTITY_MARGIN`].
    pub ambiguous: bool,
    /// How far (summed correlation) the next-best reading, of any marker, roll or pose, fell
    /// behind this one; infinite when there was none. Two lenses whose best readings name the
    /// same marker add their margins (see `stereo_fusion`).
    pub margin: f64,
}

pub use crate::error::IdentifyError;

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
    let settled = match &over_row {
        Ok(id) => !id.ambiguous,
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
        (Ok(arc), Ok(row)) if arc.margin > row.margin => Ok(arc),
        (Ok(arc), Err(_)) => Ok(arc),
        _ => over_row,
    }
}

/// The lowest and highest relative corner index of a row.
pub(super) fn row_span(row: &CornerRow) -> (i32, i32) {
    (
        *row.indices.iter().min().expect("non-empty"),
        *row.indices.iter().max().expect("non-empty"),
    )
}

/// A distinctive unit's samples (or `None` where it does not face the lens) by relative
/// corner index.
pub(super) type UnitSamples = Vec<(i32, Option<[f32; 64]>)>;

/// The units over the row's span and one corner beyond each end, those that face the lens.
fn span_samples(
    image: &GreyImage,
    camera: &CameraModel,
    lens_t_wma: &Pose,
    row: &CornerRow,
) -> UnitSamples {
    let (jmin, jmax) = row_span(row);
    (jmin - 1..=jmax + 1)
        .map(|j| {
            let a = j as f64 * BETA;
            let facing = facing_at(lens_t_wma, a);
            (
                j,
                facing
                    .then(|| sample_surface(image, camera, lens_t_wma, a, DISTINCTIVE_Z))
                    .flatten(),
            )
        })
        .collect()
}

/// One reading of the distinctive row: its summed correlation, under which IPPE pose, as
/// which marker, at which roll (corners), and how many units matched.
#[derive(Clone, Copy)]
pub(super) struct Reading {
    score: f64,
    pose: usize,
    marker: usize,
    roll: usize,
    seen: usize,
}

/// §III.B: `{wm0}` of the row by IPPE (both solutions), each polished by the monocular
/// reprojection fit of the corners. IPPE is exact only for a homography well away from
/// degenerate; a corner circle seen nearly edge-on (marker axis across the view) is close to
/// degenerate, and the row alone fixes the circle's plane even edge-on (it contains the lens
/// centre and the row's image).
fn row_poses(camera: &CameraModel, row: &CornerRow) -> Result<[Pose; 2], IdentifyError> {
    let plane: Vec<Vector2<f64>> = row
        .indices
        .iter()
        .map(|&j| {
            let a = j as f64 * BETA;
            Vector2::new(RADIUS * a.cos(), RADIUS * a.sin())
        })
        .collect();
    let normalised = row
        .pixels
        .iter()
        .map(|p| {
            camera
                .unproject(&nalgebra::Point2::new(p.x, p.y))
                .map(|r| Vector2::new(r.x, r.y))
                .map_err(|_| IdentifyError::Undistort)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let poses = ippe(&plane, &normalised)?;
    let observations: Vec<Observation> = plane
        .iter()
        .zip(&row.pixels)
        .map(|(p, px)| Observation {
            wm_p: Point3::new(p.x, p.y, 0.0),
            pixel: nalgebra::Point2::new(px.x, px.y),
        })
        .collect();
    Ok(poses.map(|p| {
        let lens = [LensObservations {
            camera,
            lens_t_ll: Pose::identity(),
            points: &observations,
        }];
        refine_pose(&lens, &p).map_or(p, |f| f.ll_t_wm)
    }))
}

/// Every reading of the distinctive units sampled (`samples`, under IPPE pose `pose` of a row
/// of parity `parity`) into `readings`: each of `markers` at each roll of that parity, scored
/// on the units whose corner index is a multiple of four.
pub(super) fn read_distinctive_units(
    samples: &UnitSamples,
    pose: usize,
    parity: usize,
    templates: &[MarkerTemplates],
    markers: impl Iterator<Item = usize>,
    readings: &mut Vec<Reading>,
) {
    for m in markers {
        for roll in (parity..CORNERS).step_by(2) {
            let (mut sum, mut seen) = (0.0, 0);
            for (j, s) in samples {
                let i = (roll as i32 + j).rem_euclid(CORNERS as i32) as usize;
                if !i.is_multiple_of(4) {
                    continue;
                }
                if let Some(s) = s {
                    let score = ncc(s, templates[m].distinctive[i / 4 % DISTINCTIVE]);
                    sum += score;
                    if score >= DISTINCTIVE_MATCH {
                        seen += 1;
                    }
                }
            }
            readings.push(Reading {
                score: sum,
                pose,
                marker: m,
                roll,
                seen,
            });
        }
    }
}

/// The best reading as the marker's identity, roll and `lens_T_wm`; ambiguous when the next
/// comes within [`IDENTITY_MARGIN`], refused when it is one of `others` or no unit matched.
pub(super) fn best_reading(
    mut readings: Vec<Reading>,
    poses: &[Pose],
    row: &CornerRow,
    others: &[usize],
) -> Result<Identified, IdentifyError> {
    readings.sort_by(|a, b| b.score.total_cmp(&a.score));
    let &Reading {
        score,
        pose: p,
        marker: m,
        roll,
        seen,
    } = readings.first().ok_or(IdentifyError::NoDistinctiveUnit)?;
    if seen == 0 {
        return Err(IdentifyError::NoDistinctiveUnit);
    }
    let margin = readings.get(1).map_or(f64::INFINITY, |r| score - r.score);
    let ambiguous = margin < IDENTITY_MARGIN;
    if others.contains(&m) {
        return Err(IdentifyError::OtherMarker(m));
    }
    // {wmA} is {wm} turned by roll·β about z: lens_T_wm = lens_T_wmA · wmA_T_wm.
    let wma_r_wm = Rotation3::from_axis_angle(&Vector3::z_axis(), -(roll as f64) * BETA);
    let lens_t_wm = poses[p] * Pose::from_rotation(wma_r_wm);
    let corners = row
        .indices
        .iter()
        .zip(&row.pixels)
        .map(|(&j, px)| ((roll as i32 + j).rem_euclid(CORNERS as i32) as usize, *px))
        .collect();
    Ok(Identified {
        marker: m,
        lens_t_wm,
        corners,
        score,
        units_seen: seen,
        ambiguous,
        margin,
    })
}

/// Mean correlation of the cycled units re-projected at the row's corners with the templates
/// their parity expects.
fn row_agreement(
    image: &GreyImage,
    camera: &CameraModel,
    lens_t_wma: &Pose,
    row: &CornerRow,
    cycled: &[ctwin_assets::unit::Template; 2],
) -> f64 {
    let (mut sum, mut n) = (0.0, 0);
    for &j in &row.indices {
        let parity = (row.parity as i32 + j).rem_euclid(2) as usize;
        if let Some(s) = sample_surface(image, camera, lens_t_wma, j as f64 * BETA, 0.0) {
            sum += ncc(&s, cycled[parity]);
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// Whether the surface at angle `a` (about z of the pose's frame) faces the lens.
pub fn facing_at(lens_t_frame: &Pose, a: f64) -> bool {
    let p = lens_t_frame.transform_point(&Point3::new(RADIUS * a.cos(), RADIUS * a.sin(), 0.0));
    let n = lens_t_frame.transform_vector(&Vector3::new(a.cos(), a.sin(), 0.0));
    n.dot(&p.coords) < 0.0
}

/// Whether most corners of a row face the lens under a pose (the mirror IPPE solution puts
/// them on the far side).
fn faces_camera(lens_t_frame: &Pose, indices: &[i32]) -> bool {
    let facing = indices
        .iter()
        .filter(|&&j| facing_at(lens_t_frame, j as f64 * BETA))
        .count();
    2 * facing > indices.len()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::edge_align::EdgeModel;
    use crate::synthetic::draw_markers;
    use crate::tests::placement;
    use ctwin_assets::catalog::Catalog;
    use ctwin_assets::element::elements;
    use ctwin_assets::geometry::corner_positions;
    use ctwin_geometry::camera::StereoRig;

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
