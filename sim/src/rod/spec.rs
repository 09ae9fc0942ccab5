//! The single-rod spec file of `ctwin rod`, in SI units:
//!
//! ```toml
//! model = "kirchhoff"            # or "cosserat"
//! length = 0.05                  # m
//! radius = 0.0005                # m
//! youngs_modulus = 60e9          # Pa
//! poisson_ratio = 0.3
//! density = 6450.0               # kg/m^3, optional (default 0: no weight)
//! gravity = [0.0, 0.0, -9.81]    # m/s^2, optional
//! tip_force = [0.0, 0.0, 0.0]    # N, world frame, optional
//! tip_moment = [0.0, 0.0, 0.0]   # N m, world frame, optional
//! tip_mass = 0.0                 # kg, optional, loads along gravity
//! [[curvature]]                  # optional, piecewise-constant u* in the body frame
//! until = 0.05                   # m, arc length where this piece ends
//! u = [0.0, 31.4159, 0.0]        # 1/m
//! ```
//! The base is clamped at the origin with identity orientation (tangent +z).

use super::{Chain, ConstitutiveModel, CurvaturePiece, Element, Rod, Stiffness, Wrench};
use ctwin_geometry::Pose;
use ctwin_geometry::toml_location::{Fields, FileError, read_file};
use nalgebra::Vector3;
use serde::Deserialize;
use std::path::Path;
use toml::Spanned;

/// A spec file that could not be read, with the place that is wrong.
pub type SpecError = FileError;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RodFile {
    model: Spanned<ConstitutiveModel>,
    length: Spanned<f64>,
    radius: Spanned<f64>,
    youngs_modulus: Spanned<f64>,
    poisson_ratio: Spanned<f64>,
    #[serde(default)]
    density: Option<Spanned<f64>>,
    #[serde(default)]
    gravity: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    tip_force: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    tip_moment: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    tip_mass: Option<Spanned<f64>>,
    #[serde(default)]
    curvature: Vec<CurvatureFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CurvatureFile {
    until: Spanned<f64>,
    u: Spanned<[f64; 3]>,
}

/// Read a rod spec file into a one-rod [`Chain`].
pub fn load_rod_spec(path: &Path) -> Result<Chain, SpecError> {
    parse_rod_spec(&read_file(path)?, path)
}

/// Parse a rod spec; `path` only names the file in errors.
pub fn parse_rod_spec(source: &str, path: &Path) -> Result<Chain, SpecError> {
    let file: RodFile = toml::from_str(source).map_err(|e| FileError::toml(path, source, &e))?;
    let fields = Fields::new(path, source);
    let fail = |span: std::ops::Range<usize>, field: &str, message: &str| {
        fields.error(span, field, message)
    };
    let positive = |v: &Spanned<f64>, field: &str| fields.positive(v, field);
    let finite3 = |v: &Option<Spanned<[f64; 3]>>, field: &str| match v {
        None => Ok(Vector3::zeros()),
        Some(s) => fields.finite3(s, field).map(Vector3::from),
    };
    let non_negative = |v: &Option<Spanned<f64>>, field: &str| match v {
        None => Ok(0.0),
        Some(s) => fields.non_negative(s, field),
    };
    let length = positive(&file.length, "length")?;
    let radius = positive(&file.radius, "radius")?;
    let youngs = positive(&file.youngs_modulus, "youngs_modulus")?;
    let nu = *file.poisson_ratio.get_ref();
    let stiffness = Stiffness::solid_circle(radius, youngs, nu)
        .map_err(|e| fail(file.poisson_ratio.span(), "poisson_ratio", &e.to_string()))?;
    let density = non_negative(&file.density, "density")?;
    let gravity = finite3(&file.gravity, "gravity")?;
    let tip_force = finite3(&file.tip_force, "tip_force")?;
    let tip_moment = finite3(&file.tip_moment, "tip_moment")?;
    let tip_mass = non_negative(&file.tip_mass, "tip_mass")?;
    let mut rod = Rod::straight(length, *file.model.get_ref(), stiffness);
    rod.mass_per_length = density * std::f64::consts::PI * radius * radius;
    let mut previous = 0.0;
    for (i, piece) in file.curvature.iter().enumerate() {
        let until = *piece.until.get_ref();
        if !(until.is_finite() && until > previous && until <= length) {
            return Err(fail(
                piece.until.span(),
                &format!("curvature[{i}].until"),
                &format!("expected an arc length in ({previous}, {length}] m, got {until}"),
            ));
        }
        let u = fields.finite_array(
            &piece.u,
            &format!("curvature[{i}].u"),
            "three finite numbers (1/m)",
        )?;
        rod.curvature.push(CurvaturePiece {
            until,
            u: Vector3::from(u),
        });
        previous = until;
    }
    Ok(Chain {
        base: Pose::identity(),
        elements: vec![Element::Rod(rod)],
        gravity,
        tip_load: Wrench {
            force: tip_force + gravity * tip_mass,
            moment: tip_moment,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"model = "kirchhoff"
length = 0.05
radius = 0.0005
youngs_modulus = 60e9
poisson_ratio = 0.3
density = 6450.0
gravity = [0.0, 0.0, -9.81]
tip_force = [0.1, 0.0, 0.0]
tip_mass = 0.01
[[curvature]]
until = 0.05
u = [0.0, 31.4159, 0.0]
"#;

    #[test]
    fn an_absurd_finite_curvature_is_refused_not_a_panic() {
        // A mutated spec as a new user might write it: finite, but no rod bends so.
        for u in [
            "[1e300, 1e300, 1e300]",
            "[1e308, 1e308, 1e308]",
            "[1e9, 0.0, 0.0]",
        ] {
            let text = EXAMPLE.replace("[0.0, 31.4159, 0.0]", u);
            let chain = parse_rod_spec(&text, Path::new("rod.toml")).unwrap();
            let err = crate::rod::solve(&chain, &Default::default(), None).unwrap_err();
            assert!(err.to_string().contains("integration steps"), "{u}: {err}");
        }
    }

    #[test]
    fn reads_the_documented_form() {
        let chain = parse_rod_spec(EXAMPLE, Path::new("rod.toml")).unwrap();
        let Element::Rod(rod) = &chain.elements[0] else {
            panic!()
        };
        assert_eq!(rod.curvature.len(), 1);
        assert!((chain.tip_load.force - Vector3::new(0.1, 0.0, -0.0981)).norm() < 1e-15);
        assert!((rod.mass_per_length - 6450.0 * std::f64::consts::PI * 0.25e-6).abs() < 1e-15);
    }

    #[test]
    fn bad_fields_name_line_and_field() {
        let cases = [
            ("length = 0.05", "length = -0.05", "length", 2),
            ("radius = 0.0005", "radius = nan", "radius", 3),
            ("model = \"kirchhoff\"", "model = \"euler\"", "model", 1),
            (
                "poisson_ratio = 0.3",
                "poisson_ratio = 0.7",
                "poisson_ratio",
                5,
            ),
            ("tip_mass = 0.01", "tip_mass = -1", "tip_mass", 9),
            ("until = 0.05", "until = 0.06", "curvature[0].until", 11),
            (
                "tip_force = [0.1, 0.0, 0.0]",
                "tip_force = [0.1, 0.0]",
                "tip_force",
                8,
            ),
            ("density = 6450.0", "densty = 6450.0", "densty", 6),
        ];
        for (from, to, field, line) in cases {
            let text = EXAMPLE.replacen(from, to, 1);
            let e = parse_rod_spec(&text, Path::new("rod.toml")).unwrap_err();
            assert_eq!((e.field.as_str(), e.line), (field, line), "{e}");
            assert!(e.to_string().starts_with("rod.toml:"));
        }
        let e = parse_rod_spec("length = 0.05\n", Path::new("rod.toml")).unwrap_err();
        assert!(e.message.contains("missing field"), "{e}");
    }
}
