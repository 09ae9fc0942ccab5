//! The TOML form of a stereo rig, reused by scenario files and `ctwin track --rig`.
//!
//! Lengths in mm and angles in degrees at this edge, converted once on load. Example (the
//! default rig, as written by [`rig_to_toml`]):
//!
//! ```toml
//! format = 1
//!
//! [left]
//! width = 1920
//! height = 1080
//! distortion_model = "plumb_bob"
//! K = [1152.4, 0.0, 963.8, 0.0, 1151.1, 542.3, 0.0, 0.0, 1.0]   # row-major, px
//! D = [-0.21, 0.065, 0.0004, -0.0003, 0.0]                       # k1 k2 p1 p2 k3
//!
//! [right]
//! # ... as [left]
//!
//! [ll_T_rl]                    # pose of the right lens in the left lens frame
//! translation_mm = [5.0, 0.02, -0.03]
//! rpy_deg = [0.05, -0.08, 0.03] # R = Rz(yaw) Ry(pitch) Rx(roll)
//! ```
//!
//! `R` and `P` are not inputs: they follow from `K`, `D` and `ll_T_rl` by
//! [`StereoRig::rectified`].

use super::{CameraModel, Distortion, Intrinsics, StereoRig};
use crate::error::RigFileError;
use crate::pose::Pose;
use crate::toml_location::{Fields, read_file};
use nalgebra::Vector3;
use serde::Deserialize;
use std::path::Path;
use toml::Spanned;

/// The only format version so far.
const FORMAT: u32 = 1;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RigSpec {
    format: Spanned<u32>,
    left: LensSpec,
    right: LensSpec,
    #[serde(rename = "ll_T_rl")]
    ll_t_rl: ExtrinsicsSpec,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)] // OpenCV/Foxglove field names.
struct LensSpec {
    width: Spanned<u32>,
    height: Spanned<u32>,
    distortion_model: Spanned<String>,
    K: Spanned<[f64; 9]>,
    D: Spanned<[f64; 5]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ExtrinsicsSpec {
    translation_mm: Spanned<[f64; 3]>,
    rpy_deg: Spanned<[f64; 3]>,
}

/// Read and validate a rig file.
pub fn load_rig(path: &Path) -> Result<StereoRig, RigFileError> {
    parse_rig(&read_file(path)?, path)
}

/// Parse and validate the rig in `source`; `path` only names the file in errors.
pub fn parse_rig(source: &str, path: &Path) -> Result<StereoRig, RigFileError> {
    let spec: RigSpec = toml::from_str(source).map_err(|e| RigFileError::toml(path, source, &e))?;
    let fields = Fields::new(path, source);
    let fail = |span: std::ops::Range<usize>, field: &str, message: String| {
        fields.error(span, field, message)
    };
    if *spec.format.get_ref() != FORMAT {
        return Err(fail(
            spec.format.span(),
            "format",
            format!("expected format = {FORMAT}, got {}", spec.format.get_ref()),
        ));
    }
    let left = lens(&spec.left, "left", &fields)?;
    let right = lens(&spec.right, "right", &fields)?;
    let ext = &spec.ll_t_rl;
    let t = fields.finite_array(
        &ext.translation_mm,
        "ll_T_rl.translation_mm",
        "three finite numbers (mm)",
    )?;
    let rpy = fields.finite_array(&ext.rpy_deg, "ll_T_rl.rpy_deg", "three finite angles (deg)")?;
    let ll_t_rl = Pose::from_rpy(
        rpy[0].to_radians(),
        rpy[1].to_radians(),
        rpy[2].to_radians(),
        Vector3::new(t[0], t[1], t[2]) * 1e-3,
    );
    StereoRig::new(left, right, ll_t_rl).map_err(|e| {
        fail(
            ext.translation_mm.span(),
            "ll_T_rl.translation_mm",
            e.to_string(),
        )
    })
}

fn lens(spec: &LensSpec, name: &str, fields: &Fields<'_>) -> Result<CameraModel, RigFileError> {
    let fail = |span: std::ops::Range<usize>, field: &str, message: String| {
        fields.error(span, field, message)
    };
    let model = spec.distortion_model.get_ref();
    if model != "plumb_bob" {
        return Err(fail(
            spec.distortion_model.span(),
            &format!("{name}.distortion_model"),
            format!("expected \"plumb_bob\", got \"{model}\""),
        ));
    }
    for (value, field) in [(&spec.width, "width"), (&spec.height, "height")] {
        if *value.get_ref() == 0 {
            return Err(fail(
                value.span(),
                &format!("{name}.{field}"),
                "expected a positive number of pixels".into(),
            ));
        }
    }
    let intrinsics = Intrinsics::from_k_row_major(*spec.K.get_ref())
        .map_err(|e| fail(spec.K.span(), &format!("{name}.K"), e.to_string()))?;
    let d = &fields.finite_array(
        &spec.D,
        &format!("{name}.D"),
        "five finite coefficients [k1, k2, p1, p2, k3]",
    )?;
    CameraModel::new(
        *spec.width.get_ref(),
        *spec.height.get_ref(),
        intrinsics,
        Distortion::from_array(*d),
    )
    .map_err(|e| fail(spec.K.span(), &format!("{name}.K"), e.to_string()))
}

/// The documented TOML form of a rig; [`parse_rig`] reads it back.
pub fn rig_to_toml(rig: &StereoRig) -> String {
    let lens = |name: &str, cam: &CameraModel| {
        format!(
            "[{name}]\nwidth = {}\nheight = {}\ndistortion_model = \"plumb_bob\"\nK = {:?}   # row-major, px\nD = {:?}   # k1 k2 p1 p2 k3\n",
            cam.width,
            cam.height,
            cam.intrinsics.k_row_major(),
            cam.distortion.to_array()
        )
    };
    let t = rig.ll_t_rl.translation * 1e3;
    let (r, p, y) = rig.ll_t_rl.rpy();
    format!(
        "# ctwin stereo rig. Lengths in mm, angles in degrees.\nformat = {FORMAT}\n\n{}\n{}\n# Pose of the right lens in the left lens frame; R = Rz(yaw) Ry(pitch) Rx(roll).\n[ll_T_rl]\ntranslation_mm = {:?}\nrpy_deg = {:?}\n",
        lens("left", &rig.left),
        lens("right", &rig.right),
        [t.x, t.y, t.z],
        [r.to_degrees(), p.to_degrees(), y.to_degrees()]
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_text() -> String {
        rig_to_toml(&StereoRig::default_endoscope())
    }

    #[test]
    fn default_rig_round_trips_through_toml() {
        let rig = StereoRig::default_endoscope();
        let back = parse_rig(&default_text(), Path::new("rig.toml")).unwrap();
        assert_eq!(back.left.intrinsics, rig.left.intrinsics);
        assert_eq!(back.right.distortion, rig.right.distortion);
        assert!((back.ll_t_rl.translation - rig.ll_t_rl.translation).norm() < 1e-15);
        assert!(
            (back.ll_t_rl.rotation.matrix() - rig.ll_t_rl.rotation.matrix())
                .abs()
                .max()
                < 1e-14
        );
    }

    #[test]
    fn shipped_example_parses() {
        let text = include_str!("../../rigs/default.toml");
        assert!(parse_rig(text, Path::new("geometry/rigs/default.toml")).is_ok());
    }

    fn error_of(text: &str) -> RigFileError {
        parse_rig(text, Path::new("bad.toml")).expect_err("must be refused")
    }

    fn line_number_of(text: &str, needle: &str) -> usize {
        text.lines().position(|l| l.contains(needle)).unwrap() + 1
    }

    #[test]
    fn bad_values_name_file_line_and_field() {
        let good = default_text();
        // A wrong K (last row not [0 0 1]).
        let bad = good.replacen(", 0.0, 0.0, 1.0]", ", 0.0, 0.0, 2.0]", 1);
        let e = error_of(&bad);
        assert_eq!(e.field, "left.K");
        assert_eq!(e.line, line_number_of(&bad, "2.0]"));
        assert!(e.to_string().starts_with("bad.toml:"), "{e}");
        // A NaN distortion coefficient (TOML allows `nan`).
        let bad = good.replacen("D = [-0.21", "D = [nan", 1);
        let e = error_of(&bad);
        assert_eq!(
            (e.field.as_str(), e.line),
            ("left.D", line_number_of(&bad, "[nan"))
        );
        // Wrong number of coefficients: reported by the parser with its line.
        let bad = good.replacen(
            "D = [-0.205, 0.06, -0.0002, 0.0005, 0.0]",
            "D = [-0.205, 0.06]",
            1,
        );
        assert_ne!(bad, good);
        let e = error_of(&bad);
        assert_eq!(e.field, "right.D");
        assert_eq!(e.line, line_number_of(&bad, "[-0.205, 0.06]"));
        // A misspelt field.
        let bad = good.replacen("rpy_deg", "rpy_degs", 1);
        let e = error_of(&bad);
        assert_eq!(e.line, line_number_of(&bad, "rpy_degs"));
        assert!(e.message.contains("rpy_degs"), "{e}");
        // Zero baseline.
        let bad = good.replacen(
            &good
                .lines()
                .find(|l| l.starts_with("translation_mm"))
                .unwrap()
                .to_string(),
            "translation_mm = [0.0, 0.0, 0.0]",
            1,
        );
        let e = error_of(&bad);
        assert_eq!(e.field, "ll_T_rl.translation_mm");
        // Unknown distortion model.
        let bad = good.replacen("\"plumb_bob\"", "\"equidistant\"", 1);
        assert_eq!(error_of(&bad).field, "left.distortion_model");
        // Unreadable file.
        let e = load_rig(Path::new("/nonexistent/rig.toml")).unwrap_err();
        assert_eq!(e.field, "file");
    }
}
