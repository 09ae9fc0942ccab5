//! Plant files: what `ctwin identify` estimated, in a form scenario files read back
//! (`[manipulator] plant = "plant.toml"`, `[camera] registration = "plant.toml"`).
//!
//! ```toml
//! [plant]                              # every key optional: the default plant's value
//! bending_stiffness_n_m2 = [0.015, 0.010]   # EI of segment 1 and 2
//! torsional_stiffness_n_m2 = [0.012, 0.008] # GJ (0.8 EI when left out)
//! theta_gain = [0.94, 0.96]            # achieved over commanded bending angle
//! delta_offset_deg = [1.5, -2.0]       # bending-plane offsets
//! backlash_phi_deg = 0.3               # stem rotation
//! backlash_feed_mm = 0.1               # feed
//! backlash_bending_deg = [1.0, 1.0]    # each bending-vector component, segment 1 and 2
//! stem_bending_n_m_rad = 25.0          # stem compliance at the trocar; both stem keys
//! stem_torsion_n_m_rad = 40.0          #   absent and rigid_stem = true: a rigid stem
//! stem_length_mm = 5.0                 # over which it is spread
//! stem_pivot_behind_mm = 0.0           # where it starts, behind the trocar
//! rigid_stem = false
//! [registration]                       # ll_T_tc: the trocar in the left lens
//! position_mm = [...]
//! rpy_deg = [...]                      # R = Rz Ry Rx
//! ```
//!
//! Other tables (`[fit]`, written by `ctwin identify` for the reader) are allowed and ignored.

use crate::units::{pose_from_mm_rpy_deg, pose_to_mm_rpy_deg};
use ctwin_geometry::Pose;
use ctwin_geometry::toml_location::{Fields, FileError, read_file};
use ctwin_sim::manipulator::{ArmParameters, BacklashWidths, StemCompliance};
use serde::Deserialize;
use std::path::Path;
use toml::Spanned;

/// GJ over EI of the default plant, kept when a plant file gives only EI.
pub const TORSION_OVER_BENDING: f64 = 0.8;

/// The plant parameters identification estimates (SI).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantValues {
    /// EI of segment 1 and 2 (N m²).
    pub bending_stiffness: [f64; 2],
    /// GJ of segment 1 and 2 (N m²).
    pub torsional_stiffness: [f64; 2],
    /// Achieved over commanded bending angle, per segment.
    pub theta_gain: [f64; 2],
    /// Bending-plane offsets (rad).
    pub delta_offset: [f64; 2],
    /// Backlash widths.
    pub backlash: BacklashWidths,
    /// Stem compliance; `None` is a rigid stem.
    pub stem_compliance: Option<StemCompliance>,
}

impl PlantValues {
    /// The values of `params`.
    pub fn of(params: &ArmParameters) -> Self {
        let m = &params.mismatch;
        Self {
            bending_stiffness: params.bending_stiffness,
            torsional_stiffness: params.torsional_stiffness,
            theta_gain: m.theta_gain,
            delta_offset: m.delta_offset,
            backlash: m.backlash,
            stem_compliance: m.stem_compliance,
        }
    }

    /// `params` with these values (the rest — geometry, masses, mounting — kept).
    pub fn apply(&self, params: &ArmParameters) -> ArmParameters {
        let mut p = params.clone();
        p.bending_stiffness = self.bending_stiffness;
        p.torsional_stiffness = self.torsional_stiffness;
        p.mismatch.theta_gain = self.theta_gain;
        p.mismatch.delta_offset = self.delta_offset;
        p.mismatch.backlash = self.backlash;
        p.mismatch.stem_compliance = self.stem_compliance;
        p
    }
}

/// What a plant file holds.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantFile {
    /// `[plant]`, over the default plant.
    pub plant: Option<PlantValues>,
    /// `[registration]`: `ll_T_tc`.
    pub ll_t_tc: Option<Pose>,
}

#[derive(Deserialize)]
struct FileTables {
    #[serde(default)]
    plant: Option<PlantTable>,
    #[serde(default)]
    registration: Option<RegistrationTable>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlantTable {
    bending_stiffness_n_m2: Option<Spanned<[f64; 2]>>,
    torsional_stiffness_n_m2: Option<Spanned<[f64; 2]>>,
    theta_gain: Option<Spanned<[f64; 2]>>,
    delta_offset_deg: Option<Spanned<[f64; 2]>>,
    backlash_phi_deg: Option<Spanned<f64>>,
    backlash_feed_mm: Option<Spanned<f64>>,
    backlash_bending_deg: Option<Spanned<[f64; 2]>>,
    stem_bending_n_m_rad: Option<Spanned<f64>>,
    stem_torsion_n_m_rad: Option<Spanned<f64>>,
    stem_length_mm: Option<Spanned<f64>>,
    stem_pivot_behind_mm: Option<Spanned<f64>>,
    #[serde(default)]
    rigid_stem: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RegistrationTable {
    position_mm: Spanned<[f64; 3]>,
    rpy_deg: Spanned<[f64; 3]>,
}

/// Load a plant file.
pub fn load_plant_file(path: &Path) -> Result<PlantFile, FileError> {
    let source = read_file(path)?;
    parse_plant_file(&source, path)
}

/// Parse a plant file's text (`path` names it in errors).
pub fn parse_plant_file(source: &str, path: &Path) -> Result<PlantFile, FileError> {
    let file: FileTables = toml::from_str(source).map_err(|e| FileError::toml(path, source, &e))?;
    let fields = Fields::new(path, source);
    let plant = match &file.plant {
        None => None,
        Some(t) => Some(plant_values(t, &fields)?),
    };
    let ll_t_tc = match &file.registration {
        None => None,
        Some(r) => Some(pose_from_mm_rpy_deg(
            fields.finite3(&r.position_mm, "registration.position_mm")?,
            fields.finite3(&r.rpy_deg, "registration.rpy_deg")?,
        )),
    };
    Ok(PlantFile { plant, ll_t_tc })
}

fn plant_values(t: &PlantTable, fields: &Fields) -> Result<PlantValues, FileError> {
    let mut v = PlantValues::of(&ArmParameters::default());
    let positive2 =
        |o: &Option<Spanned<[f64; 2]>>, field: &str| -> Result<Option<[f64; 2]>, FileError> {
            match o {
                None => Ok(None),
                Some(s) if s.get_ref().iter().all(|x| x.is_finite() && *x > 0.0) => {
                    Ok(Some(*s.get_ref()))
                }
                Some(s) => Err(fields.error(
                    s.span(),
                    field,
                    format!("expected two positive numbers, got {:?}", s.get_ref()),
                )),
            }
        };
    let non_negative2 =
        |o: &Option<Spanned<[f64; 2]>>, field: &str| -> Result<Option<[f64; 2]>, FileError> {
            match o {
                None => Ok(None),
                Some(s) if s.get_ref().iter().all(|x| x.is_finite() && *x >= 0.0) => {
                    Ok(Some(*s.get_ref()))
                }
                Some(s) => Err(fields.error(
                    s.span(),
                    field,
                    format!("expected two numbers ≥ 0, got {:?}", s.get_ref()),
                )),
            }
        };
    if let Some(ei) = positive2(&t.bending_stiffness_n_m2, "plant.bending_stiffness_n_m2")? {
        v.bending_stiffness = ei;
        v.torsional_stiffness = ei.map(|e| e * TORSION_OVER_BENDING);
    }
    if let Some(gj) = positive2(
        &t.torsional_stiffness_n_m2,
        "plant.torsional_stiffness_n_m2",
    )? {
        v.torsional_stiffness = gj;
    }
    if let Some(g) = &t.theta_gain {
        let g2 = *g.get_ref();
        if !g2.iter().all(|x| x.is_finite() && (0.5..=1.5).contains(x)) {
            return Err(fields.error(
                g.span(),
                "plant.theta_gain",
                format!("expected two gains from 0.5 to 1.5, got {g2:?}"),
            ));
        }
        v.theta_gain = g2;
    }
    if let Some(d) = &t.delta_offset_deg {
        let d2 = fields.finite_array(d, "plant.delta_offset_deg", "two finite angles (°)")?;
        if d2.iter().any(|x| x.abs() > 45.0) {
            return Err(fields.error(
                d.span(),
                "plant.delta_offset_deg",
                format!("expected offsets within ±45°, got {d2:?}"),
            ));
        }
        v.delta_offset = d2.map(f64::to_radians);
    }
    if let Some(b) = &t.backlash_phi_deg {
        v.backlash.phi = fields
            .within(b, "plant.backlash_phi_deg", 0.0, 20.0, "°")?
            .to_radians();
    }
    if let Some(b) = &t.backlash_feed_mm {
        v.backlash.feed = fields.within(b, "plant.backlash_feed_mm", 0.0, 10.0, " mm")? * 1e-3;
    }
    if let Some(b) = non_negative2(&t.backlash_bending_deg, "plant.backlash_bending_deg")? {
        v.backlash.bending = b.map(f64::to_radians);
    }
    let given = t.stem_bending_n_m_rad.is_some() || t.stem_torsion_n_m_rad.is_some();
    if t.rigid_stem {
        if given {
            let span = t
                .stem_bending_n_m_rad
                .as_ref()
                .or(t.stem_torsion_n_m_rad.as_ref())
                .map_or(0..0, |s| s.span());
            return Err(fields.error(
                span,
                "plant.rigid_stem",
                "a rigid stem has no stem stiffness: give one or the other",
            ));
        }
        v.stem_compliance = None;
    } else {
        let mut c = v.stem_compliance.unwrap_or(StemCompliance {
            bending: 25.0,
            torsion: 40.0,
            length: 5e-3,
            pivot_behind: 0.0,
        });
        if let Some(s) = &t.stem_bending_n_m_rad {
            c.bending = fields.positive(s, "plant.stem_bending_n_m_rad")?;
        }
        if let Some(s) = &t.stem_torsion_n_m_rad {
            c.torsion = fields.positive(s, "plant.stem_torsion_n_m_rad")?;
        }
        if let Some(s) = &t.stem_length_mm {
            c.length = fields.positive(s, "plant.stem_length_mm")? * 1e-3;
        }
        if let Some(s) = &t.stem_pivot_behind_mm {
            c.pivot_behind =
                fields.within(s, "plant.stem_pivot_behind_mm", 0.0, 1000.0, " mm")? * 1e-3;
        }
        v.stem_compliance = Some(c);
    }
    Ok(v)
}

/// The text of a plant file for `plant` and `ll_t_tc`, with `comment` lines (each prefixed
/// `# `) on top and `extra` (further TOML tables, e.g. `[fit]`) at the end. Numbers are
/// written in full (Rust's shortest round-trip form), so reading it back gives the same values
/// up to the mm/degree conversion.
pub fn plant_file_text(
    plant: &PlantValues,
    ll_t_tc: Option<&Pose>,
    comment: &[String],
    extra: &str,
) -> String {
    let mut s = String::new();
    for line in comment {
        s.push_str(&format!("# {line}\n"));
    }
    let pair = |a: [f64; 2]| format!("[{:?}, {:?}]", a[0], a[1]);
    s.push_str("[plant]\n");
    s.push_str(&format!(
        "bending_stiffness_n_m2 = {}\n",
        pair(plant.bending_stiffness)
    ));
    s.push_str(&format!(
        "torsional_stiffness_n_m2 = {}\n",
        pair(plant.torsional_stiffness)
    ));
    s.push_str(&format!("theta_gain = {}\n", pair(plant.theta_gain)));
    s.push_str(&format!(
        "delta_offset_deg = {}\n",
        pair(plant.delta_offset.map(f64::to_degrees))
    ));
    s.push_str(&format!(
        "backlash_phi_deg = {:?}\n",
        plant.backlash.phi.to_degrees()
    ));
    s.push_str(&format!(
        "backlash_feed_mm = {:?}\n",
        plant.backlash.feed * 1e3
    ));
    s.push_str(&format!(
        "backlash_bending_deg = {}\n",
        pair(plant.backlash.bending.map(f64::to_degrees))
    ));
    match plant.stem_compliance {
        Some(c) => {
            s.push_str(&format!("stem_bending_n_m_rad = {:?}\n", c.bending));
            s.push_str(&format!("stem_torsion_n_m_rad = {:?}\n", c.torsion));
            s.push_str(&format!("stem_length_mm = {:?}\n", c.length * 1e3));
            s.push_str(&format!(
                "stem_pivot_behind_mm = {:?}\n",
                c.pivot_behind * 1e3
            ));
        }
        None => s.push_str("rigid_stem = true\n"),
    }
    if let Some(p) = ll_t_tc {
        let (mm, deg) = pose_to_mm_rpy_deg(p);
        s.push_str("\n[registration]  # ll_T_tc\n");
        s.push_str(&format!(
            "position_mm = [{:?}, {:?}, {:?}]\n",
            mm[0], mm[1], mm[2]
        ));
        s.push_str(&format!(
            "rpy_deg = [{:?}, {:?}, {:?}]\n",
            deg[0], deg[1], deg[2]
        ));
    }
    if !extra.is_empty() {
        s.push('\n');
        s.push_str(extra);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_plant_file_reads_back() {
        let mut plant = PlantValues::of(&ArmParameters::default());
        plant.bending_stiffness = [0.0213, 0.0087];
        plant.torsional_stiffness = [0.017, 0.007];
        plant.delta_offset = [0.031, -0.012];
        plant.backlash.bending = [0.02, 0.0];
        let ll_t_tc = Pose::from_rpy(0.1, -0.2, 0.3, nalgebra::Vector3::new(0.01, -0.02, 0.06));
        let text = plant_file_text(&plant, Some(&ll_t_tc), &["test".into()], "[fit]\nx = 1\n");
        let back = parse_plant_file(&text, Path::new("p.toml")).unwrap();
        let p = back.plant.unwrap();
        assert_eq!(p.bending_stiffness, plant.bending_stiffness);
        assert_eq!(p.torsional_stiffness, plant.torsional_stiffness);
        for t in 0..2 {
            assert!((p.delta_offset[t] - plant.delta_offset[t]).abs() < 1e-15);
            assert!((p.backlash.bending[t] - plant.backlash.bending[t]).abs() < 1e-15);
        }
        let r = back.ll_t_tc.unwrap();
        assert!((r.translation - ll_t_tc.translation).norm() < 1e-15);
        assert!(r.rotation.angle_to(&ll_t_tc.rotation) < 1e-12);
    }

    #[test]
    fn bad_values_name_their_line_and_field() {
        let text = "[plant]\ntheta_gain = [0.9, 0.95]\nbending_stiffness_n_m2 = [0.01, -1.0]\n";
        let e = parse_plant_file(text, Path::new("p.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("p.toml:3") && e.contains("bending_stiffness_n_m2"),
            "{e}"
        );
        let text = "[plant]\nstem_bending = 3.0\n";
        let e = parse_plant_file(text, Path::new("p.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("stem_bending"), "{e}");
        let text = "[plant]\nrigid_stem = true\nstem_bending_n_m_rad = 3.0\n";
        let e = parse_plant_file(text, Path::new("p.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("rigid_stem"), "{e}");
        let text = "[registration]\nposition_mm = [0.0, 0.0, nan]\nrpy_deg = [0.0, 0.0, 0.0]\n";
        let e = parse_plant_file(text, Path::new("p.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("p.toml:2") && e.contains("position_mm"), "{e}");
    }

    #[test]
    fn only_ei_keeps_the_default_torsion_ratio() {
        let text = "[plant]\nbending_stiffness_n_m2 = [0.02, 0.01]\n";
        let p = parse_plant_file(text, Path::new("p.toml"))
            .unwrap()
            .plant
            .unwrap();
        assert_eq!(p.torsional_stiffness, [0.02 * 0.8, 0.01 * 0.8]);
        let d = PlantValues::of(&ArmParameters::default());
        assert_eq!(p.theta_gain, d.theta_gain);
    }
}
