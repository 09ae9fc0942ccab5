//! Closed-loop scenario files (TOML; mm, degrees, grams and seconds at this edge):
//!
//! ```toml
//! name = "cube-120g-closed"
//! seed = 1                       # sensor noise
//! frame_rate_hz = 60             # control and camera rate
//! [manipulator]
//! load_g = 120.0                 # tip load
//! mismatch = true                # the simulator's documented plant mismatch
//! [control]
//! mode = "closed"                # "closed" (vision feedback) or "open"
//! [path]
//! kind = "cube"                  # "cube" (the paper's box) or "hold"
//! size_mm = [20.0, 40.0, 40.0]   # cube: x (between the two orientation faces), y, z
//! centre_mm = [25.0, 0.0, 95.0]  # cube: centre in {tc}
//! speed_mm_s = 10.0              # cube: tip speed along the edges
//! tilt_deg = 45.0                # cube: R_t = rot_x(tilt) on the far x face, I on the near
//! position_mm = [0.0, 0.0, 110.0]  # hold: target position in {tc}
//! rpy_deg = [0.0, 0.0, 0.0]        # hold: target orientation
//! duration_s = 3.0                 # hold: how long
//! [occlusion]                    # optional: a hex key over the marker
//! start_s = 2.0
//! end_s = 2.5
//! ```
//!
//! Bad files are reported as `file:line: field: what was expected`.

use crate::units::pose_from_mm_rpy_deg;
use ctwin_controller::Pose;
use ctwin_controller::toml_location::{FileError, read_file};
use nalgebra::{Rotation3, Vector3};
use serde::Deserialize;
use std::path::Path;
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: Spanned<String>,
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    frame_rate_hz: Option<Spanned<f64>>,
    manipulator: ManipulatorSpec,
    control: ControlSpec,
    path: PathSpec,
    #[serde(default)]
    occlusion: Option<OcclusionSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ManipulatorSpec {
    load_g: Spanned<f64>,
    #[serde(default = "yes")]
    mismatch: bool,
}

fn yes() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ControlSpec {
    mode: Spanned<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PathSpec {
    kind: Spanned<String>,
    #[serde(default)]
    size_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    centre_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    speed_mm_s: Option<Spanned<f64>>,
    #[serde(default)]
    tilt_deg: Option<Spanned<f64>>,
    #[serde(default)]
    position_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    rpy_deg: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    duration_s: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct OcclusionSpec {
    start_s: Spanned<f64>,
    end_s: Spanned<f64>,
}

/// Seconds a cube run holds its first corner before the path starts; the following error is
/// taken after it (the paper's runs start from a settled tip).
pub const SETTLE_S: f64 = 2.0;

/// The target path.
#[derive(Clone, Debug, PartialEq)]
pub enum PathKind {
    /// The paper's cube: the edges of a box, orientation `rot_x(tilt)` on the far x face and
    /// `I` on the near one (slerped along the edges between them).
    Cube {
        /// Extent along x, y, z of `{tc}` (m).
        size: [f64; 3],
        /// Centre in `{tc}` (m).
        centre: [f64; 3],
        /// Tip speed along the edges (m/s).
        speed: f64,
        /// Orientation on the far face (rad).
        tilt: f64,
    },
    /// One pose held.
    Hold {
        /// `tc_T_tip` target.
        target: Pose,
        /// Duration (s).
        duration: f64,
    },
}

/// A parsed scenario (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Seed.
    pub seed: u64,
    /// Control and camera period (s).
    pub dt: f64,
    /// Tip load (kg).
    pub load_kg: f64,
    /// Plant mismatch.
    pub mismatch: bool,
    /// Closed loop?
    pub closed_loop: bool,
    /// Path.
    pub path: PathKind,
    /// Occlusion window (s).
    pub occlusion: Option<(f64, f64)>,
}

/// Load a scenario file.
pub fn load_scenario(path: &Path) -> Result<Scenario, FileError> {
    let source = read_file(path)?;
    parse_scenario(&source, path)
}

/// Parse a scenario's text (`path` names it in errors).
pub fn parse_scenario(source: &str, path: &Path) -> Result<Scenario, FileError> {
    let file: ScenarioFile =
        toml::from_str(source).map_err(|e| FileError::toml(path, source, &e))?;
    let fail = |span: std::ops::Range<usize>, field: &str, message: String| {
        FileError::at(path, source, span, field, message)
    };
    let positive = |v: &Spanned<f64>, field: &str| -> Result<f64, FileError> {
        let x = *v.get_ref();
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(fail(
                v.span(),
                field,
                format!("expected a positive number, got {x}"),
            ))
        }
    };
    let finite3 = |v: &Spanned<[f64; 3]>, field: &str| -> Result<[f64; 3], FileError> {
        let a = *v.get_ref();
        if a.iter().all(|x| x.is_finite()) {
            Ok(a)
        } else {
            Err(fail(
                v.span(),
                field,
                format!("expected three finite numbers, got {a:?}"),
            ))
        }
    };
    let rate = match &file.frame_rate_hz {
        Some(r) => positive(r, "frame_rate_hz")?,
        None => 60.0,
    };
    let load_g = *file.manipulator.load_g.get_ref();
    if !(load_g.is_finite() && (0.0..=500.0).contains(&load_g)) {
        return Err(fail(
            file.manipulator.load_g.span(),
            "manipulator.load_g",
            format!("expected 0 to 500 g, got {load_g}"),
        ));
    }
    let closed_loop = match file.control.mode.get_ref().as_str() {
        "closed" => true,
        "open" => false,
        other => {
            return Err(fail(
                file.control.mode.span(),
                "control.mode",
                format!("expected \"closed\" or \"open\", got \"{other}\""),
            ));
        }
    };
    let p = &file.path;
    let need = |o: &Option<Spanned<f64>>, field: &str| -> Result<f64, FileError> {
        match o {
            Some(v) => positive(v, field),
            None => Err(fail(p.kind.span(), field, "missing".into())),
        }
    };
    let need3 = |o: &Option<Spanned<[f64; 3]>>, field: &str| -> Result<[f64; 3], FileError> {
        match o {
            Some(v) => finite3(v, field),
            None => Err(fail(p.kind.span(), field, "missing".into())),
        }
    };
    let path_kind = match p.kind.get_ref().as_str() {
        "cube" => {
            let size = need3(&p.size_mm, "path.size_mm")?;
            if size.iter().any(|s| *s <= 0.0) {
                return Err(fail(
                    p.size_mm.as_ref().expect("read").span(),
                    "path.size_mm",
                    "expected three positive lengths".into(),
                ));
            }
            let tilt = match &p.tilt_deg {
                Some(t) if t.get_ref().is_finite() => t.get_ref().to_radians(),
                Some(t) => {
                    return Err(fail(
                        t.span(),
                        "path.tilt_deg",
                        "expected a finite angle".into(),
                    ));
                }
                None => std::f64::consts::FRAC_PI_4,
            };
            PathKind::Cube {
                size: size.map(|v| v * 1e-3),
                centre: need3(&p.centre_mm, "path.centre_mm")?.map(|v| v * 1e-3),
                speed: need(&p.speed_mm_s, "path.speed_mm_s")? * 1e-3,
                tilt,
            }
        }
        "hold" => PathKind::Hold {
            target: pose_from_mm_rpy_deg(
                need3(&p.position_mm, "path.position_mm")?,
                match &p.rpy_deg {
                    Some(v) => finite3(v, "path.rpy_deg")?,
                    None => [0.0; 3],
                },
            ),
            duration: need(&p.duration_s, "path.duration_s")?,
        },
        other => {
            return Err(fail(
                p.kind.span(),
                "path.kind",
                format!("expected \"cube\" or \"hold\", got \"{other}\""),
            ));
        }
    };
    let occlusion = match &file.occlusion {
        None => None,
        Some(o) => {
            let (a, b) = (*o.start_s.get_ref(), *o.end_s.get_ref());
            if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b) {
                return Err(fail(
                    o.end_s.span(),
                    "occlusion.end_s",
                    format!("expected 0 ≤ start_s < end_s, got {a} and {b}"),
                ));
            }
            Some((a, b))
        }
    };
    Ok(Scenario {
        name: file.name.get_ref().clone(),
        seed: file.seed,
        dt: 1.0 / rate,
        load_kg: load_g * 1e-3,
        mismatch: file.manipulator.mismatch,
        closed_loop,
        path: path_kind,
        occlusion,
    })
}

impl Scenario {
    /// Frames at the start that are settling, not following (a cube's initial hold).
    pub fn settle_frames(&self) -> usize {
        match self.path {
            PathKind::Cube { .. } => (SETTLE_S / self.dt).round() as usize,
            PathKind::Hold { .. } => 0,
        }
    }

    /// The target of every frame. `fast` shrinks a cube to a quarter of its size (same speed):
    /// the CI-sized run, labelled as such by the caller.
    pub fn targets(&self, fast: bool) -> Vec<Pose> {
        match &self.path {
            PathKind::Hold { target, duration } => {
                let n = (duration / self.dt).round().max(1.0) as usize;
                let n = if fast { n.div_ceil(2) } else { n };
                vec![*target; n]
            }
            PathKind::Cube {
                size,
                centre,
                speed,
                tilt,
            } => {
                let scale = if fast { 0.25 } else { 1.0 };
                cube_path(size.map(|s| s * scale), *centre, *speed, *tilt, self.dt)
            }
        }
    }
}

/// The tip targets along the twelve edges of a box (an Eulerian-ish tour: each edge once,
/// with the three repeated connections a box needs), at `speed`, sampled every `dt`; the
/// orientation is `rot_x(tilt)` on the face `x = +size_x/2` and `I` on `x = −size_x/2`, linear
/// in x between them. A hold of [`SETTLE_S`] at the start lets the loop settle before the
/// path (and the error statistics) begin.
pub fn cube_path(size: [f64; 3], centre: [f64; 3], speed: f64, tilt: f64, dt: f64) -> Vec<Pose> {
    let c = Vector3::from(centre);
    let h = Vector3::from(size) * 0.5;
    let corner = |sx: f64, sy: f64, sz: f64| c + Vector3::new(sx * h.x, sy * h.y, sz * h.z);
    // Near face square, over to the far face, far face square, back edges.
    let tour = [
        corner(-1.0, -1.0, -1.0),
        corner(-1.0, 1.0, -1.0),
        corner(-1.0, 1.0, 1.0),
        corner(-1.0, -1.0, 1.0),
        corner(-1.0, -1.0, -1.0),
        corner(1.0, -1.0, -1.0),
        corner(1.0, 1.0, -1.0),
        corner(1.0, 1.0, 1.0),
        corner(1.0, -1.0, 1.0),
        corner(1.0, -1.0, -1.0),
        corner(1.0, 1.0, -1.0),
        corner(-1.0, 1.0, -1.0),
        corner(-1.0, 1.0, 1.0),
        corner(1.0, 1.0, 1.0),
        corner(1.0, -1.0, 1.0),
        corner(-1.0, -1.0, 1.0),
    ];
    let pose_at = |p: Vector3<f64>| {
        let s = if h.x > 0.0 {
            (p.x - c.x + h.x) / (2.0 * h.x)
        } else {
            0.0
        };
        Pose::new(Rotation3::from_axis_angle(&Vector3::x_axis(), tilt * s), p)
    };
    let mut out = vec![pose_at(tour[0]); (SETTLE_S / dt).round() as usize];
    let step = speed * dt;
    for w in tour.windows(2) {
        let d = w[1] - w[0];
        let n = (d.norm() / step).ceil().max(1.0) as usize;
        for k in 1..=n {
            out.push(pose_at(w[0] + d * (k as f64 / n as f64)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
name = "t"
[manipulator]
load_g = 120.0
[control]
mode = "closed"
[path]
kind = "cube"
size_mm = [20.0, 40.0, 40.0]
centre_mm = [25.0, 0.0, 95.0]
speed_mm_s = 10.0
"#;

    #[test]
    fn a_cube_scenario_parses_and_walks_the_edges_at_its_speed() {
        let s = parse_scenario(GOOD, Path::new("good.toml")).unwrap();
        assert_eq!(s.dt, 1.0 / 60.0);
        assert!(s.closed_loop && s.mismatch);
        let t = s.targets(false);
        // The settling hold, then the tour's length at 10 mm/s.
        let length: f64 = t
            .windows(2)
            .map(|w| (w[1].translation - w[0].translation).norm())
            .sum();
        assert!((length - 0.52).abs() < 1e-3, "{length}");
        let max_step = t
            .windows(2)
            .map(|w| (w[1].translation - w[0].translation).norm())
            .fold(0.0, f64::max);
        assert!(max_step <= 0.01 / 60.0 + 1e-12);
        // Orientation: identity on the near face, 45° on the far one.
        let near = t
            .iter()
            .find(|p| (p.translation.x - 0.015).abs() < 1e-9)
            .unwrap();
        let far = t
            .iter()
            .find(|p| (p.translation.x - 0.035).abs() < 1e-9)
            .unwrap();
        assert!(near.rotation.angle() < 1e-9);
        assert!((far.rotation.angle() - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
        assert!(s.targets(true).len() < t.len() / 2);
    }

    #[test]
    fn bad_fields_name_file_line_and_field() {
        for (from, to, field, line) in [
            ("mode = \"closed\"", "mode = \"half\"", "control.mode", 6),
            ("load_g = 120.0", "load_g = -3.0", "manipulator.load_g", 4),
            (
                "speed_mm_s = 10.0",
                "speed_mm_s = 0.0",
                "path.speed_mm_s",
                11,
            ),
            ("kind = \"cube\"", "kind = \"circle\"", "path.kind", 8),
        ] {
            let text = GOOD.replacen(from, to, 1);
            let e = parse_scenario(&text, Path::new("bad.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("bad.toml:") && e.contains(field), "{e}");
            assert!(e.contains(&format!(":{line}:")), "{e}");
        }
        let e = parse_scenario(
            &GOOD.replace("[control]", "[control]\ngain = 3"),
            Path::new("x.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("x.toml:"), "{e}");
    }
}
