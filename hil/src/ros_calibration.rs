//! Calibrations as ROS keeps them: the YAML files of `camera_calibration` (one per lens,
//! `plumb_bob`) and the `CameraInfo` messages a camera driver publishes. A stereo pair's right
//! lens carries the baseline in its projection, `P[3] = Tx = −fx·B`; the rig follows by
//! [`StereoRig::from_rectified`].

use crate::msgs::CameraInfo;
use ctwin_geometry::camera::{LensCalibration, RectifiedCalibration, StereoRig};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a ROS calibration could not be read.
#[derive(Debug, Error)]
pub enum CalibrationError {
    /// The file could not be read.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        error: std::io::Error,
    },
    /// The YAML did not parse, or a key is missing or has the wrong type.
    #[error("{path}:{line}: {message}")]
    Yaml {
        /// The file.
        path: PathBuf,
        /// Its line (0 when unknown).
        line: usize,
        /// What the parser said.
        message: String,
    },
    /// A value that parsed but is wrong (matrix sizes, the distortion model).
    #[error("{path}: {field}: {message}")]
    Field {
        /// The file (or `camera_info` topic).
        path: PathBuf,
        /// The key.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The pair is not a stereo rig (a swapped pair, no baseline, not rotations).
    #[error("{0}")]
    Rig(String),
}

#[derive(Deserialize)]
struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

#[derive(Deserialize)]
struct CameraYaml {
    image_width: u32,
    image_height: u32,
    #[serde(default)]
    #[allow(dead_code)] // Read so that a file with it parses; ctwin names lenses by side.
    camera_name: Option<String>,
    camera_matrix: Matrix,
    distortion_model: String,
    distortion_coefficients: Matrix,
    rectification_matrix: Matrix,
    projection_matrix: Matrix,
}

fn sized<const N: usize>(
    m: &Matrix,
    rows: usize,
    cols: usize,
    path: &Path,
    field: &'static str,
) -> Result<[f64; N], CalibrationError> {
    let fail = |message: String| CalibrationError::Field {
        path: path.to_path_buf(),
        field,
        message,
    };
    if (m.rows, m.cols) != (rows, cols) || m.data.len() != N {
        return Err(fail(format!(
            "{}×{} with {} values, {rows}×{cols} expected",
            m.rows,
            m.cols,
            m.data.len()
        )));
    }
    if let Some(v) = m.data.iter().find(|v| !v.is_finite()) {
        return Err(fail(format!("{v} is not finite")));
    }
    Ok(m.data.clone().try_into().expect("length checked"))
}

/// One lens of a `camera_calibration` YAML file; `path` names it in errors.
pub fn parse_camera_yaml(text: &str, path: &Path) -> Result<LensCalibration, CalibrationError> {
    let y: CameraYaml = serde_yaml::from_str(text).map_err(|e| CalibrationError::Yaml {
        path: path.to_path_buf(),
        line: e.location().map_or(0, |l| l.line()),
        message: e.to_string(),
    })?;
    if y.distortion_model != "plumb_bob" {
        return Err(CalibrationError::Field {
            path: path.to_path_buf(),
            field: "distortion_model",
            message: format!(
                "\"{}\": ctwin's lens model is plumb_bob (k1, k2, p1, p2, k3); recalibrate with it",
                y.distortion_model
            ),
        });
    }
    let d = &y.distortion_coefficients;
    if d.rows * d.cols != d.data.len() || !(d.data.is_empty() || d.data.len() == 5) {
        return Err(CalibrationError::Field {
            path: path.to_path_buf(),
            field: "distortion_coefficients",
            message: format!("{} values, plumb_bob has 5", d.data.len()),
        });
    }
    Ok(LensCalibration {
        width: y.image_width,
        height: y.image_height,
        distortion_model: y.distortion_model,
        D: d.data.clone(),
        K: sized(&y.camera_matrix, 3, 3, path, "camera_matrix")?,
        R: sized(&y.rectification_matrix, 3, 3, path, "rectification_matrix")?,
        P: sized(&y.projection_matrix, 3, 4, path, "projection_matrix")?,
    })
}

/// The rig of a left and a right `camera_calibration` file.
pub fn load_ros_pair(left: &Path, right: &Path) -> Result<StereoRig, CalibrationError> {
    let read = |path: &Path| {
        let text = std::fs::read_to_string(path).map_err(|error| CalibrationError::Io {
            path: path.to_path_buf(),
            error,
        })?;
        parse_camera_yaml(&text, path)
    };
    rig_of(RectifiedCalibration {
        left: read(left)?,
        right: read(right)?,
    })
}

fn rig_of(calibration: RectifiedCalibration) -> Result<StereoRig, CalibrationError> {
    StereoRig::from_rectified(&calibration).map_err(|e| CalibrationError::Rig(e.to_string()))
}

/// One lens's calibration from its `CameraInfo` (`topic` names it in errors).
pub fn lens_of_camera_info(
    info: &CameraInfo,
    topic: &str,
) -> Result<LensCalibration, CalibrationError> {
    if info.distortion_model != "plumb_bob" {
        return Err(CalibrationError::Field {
            path: topic.into(),
            field: "distortion_model",
            message: format!("\"{}\": ctwin reads plumb_bob", info.distortion_model),
        });
    }
    if !(info.d.is_empty() || info.d.len() == 5) {
        return Err(CalibrationError::Field {
            path: topic.into(),
            field: "d",
            message: format!("{} values, plumb_bob has 5", info.d.len()),
        });
    }
    Ok(LensCalibration {
        width: info.width,
        height: info.height,
        distortion_model: info.distortion_model.clone(),
        D: info.d.clone(),
        K: info.k,
        R: info.r,
        P: info.p,
    })
}

/// The rig of a stereo pair's `CameraInfo` messages.
pub fn rig_of_camera_infos(
    left: &CameraInfo,
    right: &CameraInfo,
    topics: [&str; 2],
) -> Result<StereoRig, CalibrationError> {
    rig_of(RectifiedCalibration {
        left: lens_of_camera_info(left, topics[0])?,
        right: lens_of_camera_info(right, topics[1])?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert;
    use ctwin_controller::driver::Timestamp;
    use ctwin_geometry::grey::Rect;

    /// A `camera_calibration` file as a lab's calibration writes it, filled in with `lens`'s
    /// numbers (the layout of image_pipeline's `camera_calibration_parsers`).
    fn yaml(name: &str, lens: &LensCalibration) -> String {
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:?}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!(
            "image_width: {}\nimage_height: {}\ncamera_name: {name}\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{}]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\nprojection_matrix:\n  rows: 3\n  cols: 4\n  data: [{}]\n",
            lens.width,
            lens.height,
            list(&lens.K),
            list(&lens.D),
            list(&lens.R),
            list(&lens.P)
        )
    }

    fn close(a: &StereoRig, b: &StereoRig) -> f64 {
        let lens = |x: &ctwin_geometry::camera::CameraModel,
                    y: &ctwin_geometry::camera::CameraModel| {
            let (i, j) = (&x.intrinsics, &y.intrinsics);
            let d = x
                .distortion
                .to_array()
                .iter()
                .zip(&y.distortion.to_array())
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            [
                i.fx - j.fx,
                i.fy - j.fy,
                i.cx - j.cx,
                i.cy - j.cy,
                i.skew - j.skew,
            ]
            .iter()
            .map(|v| v.abs())
            .fold(d, f64::max)
        };
        let t = (a.ll_t_rl.translation - b.ll_t_rl.translation).norm();
        let r = (a.ll_t_rl.rotation.matrix() - b.ll_t_rl.rotation.matrix())
            .abs()
            .max();
        lens(&a.left, &b.left)
            .max(lens(&a.right, &b.right))
            .max(t)
            .max(r)
    }

    #[test]
    fn a_yaml_pair_of_the_default_rig_imports_to_it() {
        let rig = StereoRig::default_endoscope();
        let c = rig.rectified();
        let dir = std::env::temp_dir().join(format!("ctwin-ros-cal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (l, r) = (dir.join("left.yaml"), dir.join("right.yaml"));
        std::fs::write(&l, yaml("left", &c.left)).unwrap();
        std::fs::write(&r, yaml("right", &c.right)).unwrap();
        let back = load_ros_pair(&l, &r).unwrap();
        assert!(close(&rig, &back) < 1e-9, "{}", close(&rig, &back));
        assert_eq!((back.left.width, back.left.height), (1920, 1080));
        // Swapped files are not a stereo pair.
        assert!(load_ros_pair(&r, &l).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn camera_info_gives_the_same_rig() {
        let rig = StereoRig::default_endoscope();
        let c = rig.rectified();
        let whole = Rect {
            x0: 0,
            y0: 0,
            x1: 1920,
            y1: 1080,
        };
        let left = convert::camera_info(Timestamp(1), "ll", &c.left, &whole);
        let right = convert::camera_info(Timestamp(1), "rl", &c.right, &whole);
        let back = rig_of_camera_infos(&left, &right, ["l", "r"]).unwrap();
        assert!(close(&rig, &back) < 1e-9);
    }

    #[test]
    fn another_lens_model_or_a_bad_matrix_is_refused_by_name() {
        let c = StereoRig::default_endoscope().rectified();
        let text = yaml("left", &c.left).replace("plumb_bob", "equidistant");
        let e = parse_camera_yaml(&text, Path::new("l.yaml")).unwrap_err();
        assert!(e.to_string().contains("equidistant"), "{e}");
        let text = yaml("left", &c.left).replacen("rows: 3\n  cols: 4", "rows: 3\n  cols: 3", 1);
        let e = parse_camera_yaml(&text, Path::new("l.yaml")).unwrap_err();
        assert!(e.to_string().contains("projection_matrix"), "{e}");
        let e = parse_camera_yaml("image_width: [", Path::new("l.yaml")).unwrap_err();
        assert!(matches!(e, CalibrationError::Yaml { .. }), "{e}");
    }
}
