//! The distinctive units of one corner row read in one lens: the row's two IPPE poses, the
//! samples of its span, each marker's correlation under each pose, and the best reading with
//! its margin. `distinctive::identify` runs these over a row (and, when the row's span leaves
//! the identity open, the cycled band's readings over the whole arc).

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

/// Distinctive units a lens's reading must have matched to stand without the other lens (or,
/// within a lens, without the whole arc's reading of the same marker).
///
/// Why: one unit is one 8×8 sample of the identity. With the whole catalog deployed a single
/// unit, sampled under the pose of a short or doubtful row, can correlate with another
/// marker's unit better than with any rival by the margin: in a 2400-frame sweep (seed 11)
/// frame 264 read marker 3180 as 3168 in the left lens from one unit while the right lens
/// read 3180 from two, and frame 1062 read 995 as 883 from one unit of a two-corner row that
/// the right lens did not see. A reading on two units or more, or the other lens's reading of
/// the same marker, is a second sample.
pub const UNITS_TO_STAND_ALONE: usize = 2;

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

use crate::error::IdentifyError;

/// The lowest and highest relative corner index of a row.
pub(crate) fn row_span(row: &CornerRow) -> (i32, i32) {
    (
        *row.indices.iter().min().expect("non-empty"),
        *row.indices.iter().max().expect("non-empty"),
    )
}

/// A distinctive unit's samples (or `None` where it does not face the lens) by relative
/// corner index.
pub(super) type UnitSamples = Vec<(i32, Option<[f32; 64]>)>;

/// The units over the row's span and one corner beyond each end, those that face the lens.
pub(crate) fn span_samples(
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
pub(crate) fn row_poses(camera: &CameraModel, row: &CornerRow) -> Result<[Pose; 2], IdentifyError> {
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
pub(crate) fn read_distinctive_units(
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
pub(crate) fn best_reading(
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
pub(crate) fn row_agreement(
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
pub(crate) fn faces_camera(lens_t_frame: &Pose, indices: &[i32]) -> bool {
    let facing = indices
        .iter()
        .filter(|&&j| facing_at(lens_t_frame, j as f64 * BETA))
        .count();
    2 * facing > indices.len()
}
