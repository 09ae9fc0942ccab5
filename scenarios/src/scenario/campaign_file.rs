//! A scenario's `[randomize]` and `[campaign]` tables: what `ctwin campaign` draws afresh for
//! every run, and what counts as a run's success.
//!
//! ```toml
//! [randomize]
//! load_g = [80.0, 160.0]          # each arm's tip load, uniform in this range
//! mismatch_scale = [0.5, 1.5]     # the plant mismatch (gain errors, offsets, backlash) times
//!                                 #   a factor uniform in this range
//! registration_mm = 0.5           # the mounting's registration error: each axis N(0, σ) …
//! registration_deg = 0.3          #   … and a rotation N(0, σ) about each axis (replaces the
//!                                 #   scenario's own)
//! calibration_px = 2.0            # the tracker's calibration off the rendering rig: each
//!                                 #   lens's fx, fy, cx, cy N(0, σ)
//! light_scale = [0.6, 1.4]        # the light's power times a factor in this range
//! noise_scale = [0.5, 2.0]        # read and shot noise times a factor in this range
//! blur_px = [0.0, 1.5]            # defocus blur radius, uniform
//! marker_ids = [0, 3, 7, 12]      # each arm's marker drawn from these (distinct per arm), or
//!                                 #   "catalog": from every marker of the catalog
//! occlusion_start_s = [3.0, 20.0] # the [occlusion] window moved to start in this range
//! seed = true                     # a new sensor-noise seed per run (true)
//! # A suture's grape and needle (only with a [suture]):
//! suture_phantom_mm = 3.0         # the grape moved by up to this along each axis, uniform
//! suture_phantom_radius_mm = [9.0, 12.0]  # its radius
//! suture_needle_radius_mm = [5.0, 7.0]    # the needle's arc radius
//! suture_needle_wire_mm = [0.3, 0.5]      # its wire
//! suture_grasp_deg = 5.0          # each grasp moved along the arc by up to this, uniform
//! [campaign]
//! max_position_mm = 2.0           # a run succeeds when every arm's mean ε_P …
//! max_rotation_deg = 3.0          #   … and mean ε_R are within these (2 mm, 3°), and, for
//!                                 #   the suture, when the needle is through …
//! max_tear_mm = 0.1               #   … and the grape is torn or bruised by at most this
//! ```
//!
//! Every range is `[low, high]` with `low ≤ high`; scales and widths are ≥ 0.

use super::tables::{CampaignTable, MarkerIds, RandomizeTable};
use ctwin_geometry::toml_location::{Fields, FileError};
use serde::Serialize;
use toml::Spanned;

/// What a campaign draws per run (SI; `None`: kept as the scenario gives it).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Randomize {
    /// Tip load range (kg).
    pub load_kg: Option<[f64; 2]>,
    /// Mismatch scale range.
    pub mismatch_scale: Option<[f64; 2]>,
    /// Registration error σ per axis (m).
    pub registration_m: Option<f64>,
    /// Registration error σ per axis (rad).
    pub registration_rad: Option<f64>,
    /// Calibration error σ of fx, fy, cx, cy (px).
    pub calibration_px: Option<f64>,
    /// Light power scale range.
    pub light_scale: Option<[f64; 2]>,
    /// Noise scale range.
    pub noise_scale: Option<[f64; 2]>,
    /// Defocus blur range (px).
    pub blur_px: Option<[f64; 2]>,
    /// Marker ids to draw from.
    pub marker_ids: Option<Vec<u32>>,
    /// Occlusion start range (s).
    pub occlusion_start: Option<[f64; 2]>,
    /// A new sensor seed per run.
    pub seed: bool,
    /// The suture's grape and needle.
    pub suture: Option<SutureRandomize>,
}

/// What a suture campaign draws of the grape and the needle (SI; `None`: as the file gives).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SutureRandomize {
    /// The grape moved by up to this along each axis (m).
    pub phantom_offset: Option<f64>,
    /// The grape's radius range (m).
    pub phantom_radius: Option<[f64; 2]>,
    /// The needle's radius range (m).
    pub needle_radius: Option<[f64; 2]>,
    /// The wire's diameter range (m).
    pub needle_wire: Option<[f64; 2]>,
    /// Each grasp moved along the arc by up to this (rad).
    pub grasp_offset: Option<f64>,
}

/// When a campaign's run counts as a success.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SuccessCriterion {
    /// Largest mean ε_P of any arm (m).
    pub max_position: f64,
    /// Largest mean ε_R of any arm (rad).
    pub max_rotation: f64,
    /// Largest damage of the grape in a suture: tear and bruise (m).
    pub max_tear: f64,
}

impl Default for SuccessCriterion {
    /// 2 mm and 3°: about the paper's closed-loop Table I rows plus three standard deviations;
    /// a suture's grape damaged by at most 0.1 mm (the needle driven along its own arc tears
    /// nothing: any tear is the task's fault).
    fn default() -> Self {
        Self {
            max_position: 2.0e-3,
            max_rotation: 3.0f64.to_radians(),
            max_tear: 0.1e-3,
        }
    }
}

/// A `[low, high]` range with `low ≤ high`, each at least `min`.
fn range(
    fields: &Fields<'_>,
    v: &Option<Spanned<[f64; 2]>>,
    field: &str,
    min: f64,
) -> Result<Option<[f64; 2]>, FileError> {
    let Some(v) = v else { return Ok(None) };
    let [lo, hi] = fields.finite_array(v, field, "two finite numbers [low, high]")?;
    if lo < min || hi < lo {
        return Err(fields.error(
            v.span(),
            field,
            format!("expected [low, high] with {min} ≤ low ≤ high, got [{lo}, {hi}]"),
        ));
    }
    Ok(Some([lo, hi]))
}

/// Check and convert `[randomize]`; `marker_exists` says whether the catalog has an id and
/// `arms` is how many distinct ids a draw needs.
pub(super) fn randomize(
    fields: &Fields<'_>,
    t: &RandomizeTable,
    marker_exists: &dyn Fn(u32) -> bool,
    catalog_size: u32,
    arms: usize,
    has_occlusion: bool,
    has_suture: bool,
) -> Result<Randomize, FileError> {
    let width = |v: &Option<Spanned<f64>>, field: &str| -> Result<Option<f64>, FileError> {
        v.as_ref()
            .map(|v| fields.non_negative(v, field))
            .transpose()
    };
    let marker_ids = match &t.marker_ids {
        None => None,
        Some(ids) => match ids.get_ref() {
            MarkerIds::Named(name) if name == "catalog" => Some(
                (0..catalog_size)
                    .filter(|id| marker_exists(*id))
                    .collect::<Vec<u32>>(),
            ),
            MarkerIds::Named(name) => {
                return Err(fields.error(
                    ids.span(),
                    "randomize.marker_ids",
                    format!("expected a list of ids or \"catalog\", got \"{name}\""),
                ));
            }
            MarkerIds::List(list) => {
                if list.len() < arms {
                    return Err(fields.error(
                        ids.span(),
                        "randomize.marker_ids",
                        format!("{arms} arms need at least {arms} ids, got {}", list.len()),
                    ));
                }
                for (k, id) in list.iter().enumerate() {
                    if !marker_exists(*id) {
                        return Err(fields.error(
                            ids.span(),
                            "randomize.marker_ids",
                            format!("the catalog has no marker {id}"),
                        ));
                    }
                    if list[..k].contains(id) {
                        return Err(fields.error(
                            ids.span(),
                            "randomize.marker_ids",
                            format!("marker {id} is listed twice"),
                        ));
                    }
                }
                Some(list.clone())
            }
        },
    };
    let mm_range =
        |v: &Option<Spanned<[f64; 2]>>, field: &str| -> Result<Option<[f64; 2]>, FileError> {
            Ok(range(fields, v, field, 0.0)?.map(|r| r.map(|x| x * 1e-3)))
        };
    let suture = SutureRandomize {
        phantom_offset: width(&t.suture_phantom_mm, "randomize.suture_phantom_mm")?
            .map(|v| v * 1e-3),
        phantom_radius: mm_range(
            &t.suture_phantom_radius_mm,
            "randomize.suture_phantom_radius_mm",
        )?,
        needle_radius: mm_range(
            &t.suture_needle_radius_mm,
            "randomize.suture_needle_radius_mm",
        )?,
        needle_wire: mm_range(&t.suture_needle_wire_mm, "randomize.suture_needle_wire_mm")?,
        grasp_offset: width(&t.suture_grasp_deg, "randomize.suture_grasp_deg")?
            .map(f64::to_radians),
    };
    let suture = (suture != SutureRandomize::default()).then_some(suture);
    if let (Some(_), false) = (suture, has_suture) {
        let span = [
            t.suture_phantom_mm.as_ref().map(|v| v.span()),
            t.suture_grasp_deg.as_ref().map(|v| v.span()),
            t.suture_phantom_radius_mm.as_ref().map(|v| v.span()),
            t.suture_needle_radius_mm.as_ref().map(|v| v.span()),
            t.suture_needle_wire_mm.as_ref().map(|v| v.span()),
        ]
        .into_iter()
        .flatten()
        .next()
        .unwrap_or_default();
        return Err(fields.error(
            span,
            "randomize.suture_*",
            "the scenario has no [suture] to draw for",
        ));
    }
    let occlusion_start = range(
        fields,
        &t.occlusion_start_s,
        "randomize.occlusion_start_s",
        0.0,
    )?;
    if let (Some(_), false, Some(v)) = (occlusion_start, has_occlusion, &t.occlusion_start_s) {
        return Err(fields.error(
            v.span(),
            "randomize.occlusion_start_s",
            "the scenario has no [occlusion] window to move",
        ));
    }
    Ok(Randomize {
        load_kg: range(fields, &t.load_g, "randomize.load_g", 0.0)?.map(|r| r.map(|g| g * 1e-3)),
        mismatch_scale: range(fields, &t.mismatch_scale, "randomize.mismatch_scale", 0.0)?,
        registration_m: width(&t.registration_mm, "randomize.registration_mm")?.map(|v| v * 1e-3),
        registration_rad: width(&t.registration_deg, "randomize.registration_deg")?
            .map(f64::to_radians),
        calibration_px: width(&t.calibration_px, "randomize.calibration_px")?,
        light_scale: range(fields, &t.light_scale, "randomize.light_scale", 0.0)?,
        noise_scale: range(fields, &t.noise_scale, "randomize.noise_scale", 0.0)?,
        blur_px: range(fields, &t.blur_px, "randomize.blur_px", 0.0)?,
        marker_ids,
        occlusion_start,
        seed: t.seed.unwrap_or(true),
        suture,
    })
}

/// Check and convert `[campaign]`.
pub(super) fn success(
    fields: &Fields<'_>,
    t: &CampaignTable,
) -> Result<SuccessCriterion, FileError> {
    let d = SuccessCriterion::default();
    Ok(SuccessCriterion {
        max_position: t
            .max_position_mm
            .as_ref()
            .map(|v| fields.positive(v, "campaign.max_position_mm"))
            .transpose()?
            .map_or(d.max_position, |v| v * 1e-3),
        max_rotation: t
            .max_rotation_deg
            .as_ref()
            .map(|v| fields.positive(v, "campaign.max_rotation_deg"))
            .transpose()?
            .map_or(d.max_rotation, f64::to_radians),
        max_tear: t
            .max_tear_mm
            .as_ref()
            .map(|v| fields.positive(v, "campaign.max_tear_mm"))
            .transpose()?
            .map_or(d.max_tear, |v| v * 1e-3),
    })
}
