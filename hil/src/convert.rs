//! The controller's types as messages and back. This is the boundary: what comes off the wire
//! is checked here (finite numbers, six named joints, sizes that agree) before the controller
//! sees it, and every refusal says which field.

use crate::cdr::CdrError;
use crate::encoding::{
    Compression, Encoding, EncodingError, RawImage, compressed_to_grey, grey_to_compressed,
    grey_to_raw, raw_to_grey,
};
use crate::msgs::{
    CameraInfo, CompressedImage, Header, Image, JointState, PoseStamped, RegionOfInterest, Time,
};
use ctwin_controller::driver::Timestamp;
use ctwin_controller::kinematics::{Configuration, ConfigurationRate};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::LensCalibration;
use ctwin_geometry::grey::{GreyImage, Rect};
use nalgebra::{Quaternion, UnitQuaternion, Vector3, Vector6};

/// The joints of `measured_js`, `servo_jp` and `servo_jv`, in the order of the configuration
/// `ψ = [φ, d, θ1, δ1, θ2, δ2]` (rad, m).
pub const JOINT_NAMES: [&str; 6] = [
    "stem_rotation",
    "stem_feed",
    "segment1_bend",
    "segment1_direction",
    "segment2_bend",
    "segment2_direction",
];

/// The jaw's one joint (rad, 0 closed).
pub const JAW_JOINT: &str = "jaw";

fn invalid(field: &'static str, why: impl Into<String>) -> CdrError {
    CdrError::Invalid {
        field,
        why: why.into(),
    }
}

/// A time stamp from a message header.
pub fn timestamp(header: &Header) -> Result<Timestamp, CdrError> {
    header
        .stamp
        .to_nanos()
        .map(Timestamp)
        .ok_or_else(|| invalid("header.stamp", format!("{:?} is not a time", header.stamp)))
}

/// A header at `stamp` in `frame`.
pub fn header(stamp: Timestamp, frame: &str) -> Header {
    Header {
        stamp: Time::from_nanos(stamp.0),
        frame_id: frame.into(),
    }
}

/// `measured_js` / `servo_jp` / `servo_jv`: positions and, if given, velocities of `ψ`, under
/// ctwin's joint names.
pub fn joint_state(
    stamp: Timestamp,
    position: Option<&Vector6<f64>>,
    velocity: Option<&Vector6<f64>>,
) -> JointState {
    joint_state_as(&JOINT_NAMES, stamp, position, velocity)
}

/// The same under a robot's own joint names (`names[k]` is `ψ[k]`).
pub fn joint_state_as<S: AsRef<str>>(
    names: &[S; 6],
    stamp: Timestamp,
    position: Option<&Vector6<f64>>,
    velocity: Option<&Vector6<f64>>,
) -> JointState {
    JointState {
        header: header(stamp, "tc"),
        name: names.iter().map(|n| n.as_ref().to_string()).collect(),
        position: position.map_or_else(Vec::new, |p| p.iter().copied().collect()),
        velocity: velocity.map_or_else(Vec::new, |v| v.iter().copied().collect()),
        effort: Vec::new(),
    }
}

/// Where joint `name` is in `m`'s lists: by its name, or at `default` in a message without
/// names.
fn joint_index(m: &JointState, name: &str, default: usize) -> Result<usize, CdrError> {
    if m.name.is_empty() {
        return Ok(default);
    }
    m.name
        .iter()
        .position(|n| n == name)
        .ok_or_else(|| invalid("name", format!("no joint \"{name}\" in {:?}", m.name)))
}

/// Six finite values of the configuration's joints, in `names` order whatever order the
/// message names them in (a message without names must list them in that order).
fn six<S: AsRef<str>>(
    m: &JointState,
    names: &[S; 6],
    values: &[f64],
    field: &'static str,
) -> Result<Vector6<f64>, CdrError> {
    if values.len() != 6 {
        return Err(invalid(
            field,
            format!("{} values, 6 joints expected", values.len()),
        ));
    }
    let mut out = Vector6::zeros();
    for (k, name) in names.iter().enumerate() {
        let name = name.as_ref();
        let i = joint_index(m, name, k)?;
        out[k] = *values
            .get(i)
            .ok_or_else(|| invalid(field, format!("joint \"{name}\" has no value")))?;
    }
    if let Some(i) = out.iter().position(|v| !v.is_finite()) {
        return Err(invalid(
            field,
            format!("{} is not finite", names[i].as_ref()),
        ));
    }
    Ok(out)
}

/// A configuration from a `JointState`'s positions, under ctwin's joint names.
pub fn configuration(m: &JointState) -> Result<Configuration, CdrError> {
    configuration_as(&JOINT_NAMES, m)
}

/// A configuration from a `JointState`'s positions, under a robot's joint names.
pub fn configuration_as<S: AsRef<str>>(
    names: &[S; 6],
    m: &JointState,
) -> Result<Configuration, CdrError> {
    Ok(Configuration::from_vector(six(
        m,
        names,
        &m.position,
        "position",
    )?))
}

/// A configuration rate from a `JointState`'s velocities, under ctwin's joint names.
pub fn configuration_rate(m: &JointState) -> Result<ConfigurationRate, CdrError> {
    configuration_rate_as(&JOINT_NAMES, m)
}

/// A configuration rate from a `JointState`'s velocities, under a robot's joint names.
pub fn configuration_rate_as<S: AsRef<str>>(
    names: &[S; 6],
    m: &JointState,
) -> Result<ConfigurationRate, CdrError> {
    Ok(ConfigurationRate(six(m, names, &m.velocity, "velocity")?))
}

/// The velocities, when the message has them, under a robot's joint names.
pub fn optional_rate_as<S: AsRef<str>>(
    names: &[S; 6],
    m: &JointState,
) -> Result<Option<ConfigurationRate>, CdrError> {
    if m.velocity.is_empty() {
        return Ok(None);
    }
    configuration_rate_as(names, m).map(Some)
}

/// The velocities, when the message has them, under ctwin's joint names.
pub fn optional_rate(m: &JointState) -> Result<Option<ConfigurationRate>, CdrError> {
    optional_rate_as(&JOINT_NAMES, m)
}

/// `jaw/measured_js` / `jaw/servo_jp`.
pub fn jaw_state(stamp: Timestamp, opening: f64, velocity: Option<f64>) -> JointState {
    jaw_state_with_effort(stamp, opening, velocity, None)
}

/// A jaw's state with the torque its actuator closes with (N m), as a gripper reports it.
/// ROS leaves `velocity` empty or full: an effort without a rate sends a NaN rate.
pub fn jaw_state_with_effort(
    stamp: Timestamp,
    opening: f64,
    velocity: Option<f64>,
    effort: Option<f64>,
) -> JointState {
    let velocity = match (velocity, effort) {
        (Some(v), _) => vec![v],
        (None, Some(_)) => vec![f64::NAN],
        (None, None) => Vec::new(),
    };
    JointState {
        header: header(stamp, "tip"),
        name: vec![JAW_JOINT.into()],
        position: vec![opening],
        velocity,
        effort: effort.into_iter().collect(),
    }
}

/// The jaw's effort (N m), when the message has a finite one.
pub fn jaw_effort(m: &JointState) -> Result<Option<f64>, CdrError> {
    let i = joint_index(m, JAW_JOINT, 0)?;
    Ok(m.effort.get(i).copied().filter(|e| e.is_finite()))
}

/// The jaw's opening (and its rate, if given).
pub fn jaw_opening(m: &JointState) -> Result<(f64, Option<f64>), CdrError> {
    let i = joint_index(m, JAW_JOINT, 0)?;
    let p = *m
        .position
        .get(i)
        .ok_or_else(|| invalid("position", "no jaw position"))?;
    if !p.is_finite() {
        return Err(invalid("position", "jaw position is not finite"));
    }
    let v = m.velocity.get(i).copied().filter(|v| v.is_finite());
    Ok((p, v))
}

/// `measured_cp` and the twin's truth: `frame_T_child` as a `PoseStamped` in `frame`.
pub fn pose_stamped(stamp: Timestamp, frame: &str, pose: &Pose) -> PoseStamped {
    let t = pose.translation;
    PoseStamped {
        header: header(stamp, frame),
        position: [t.x, t.y, t.z],
        orientation: pose.quaternion_xyzw(),
    }
}

/// A pose from a `PoseStamped` (its quaternion normalised; one of zero length refused).
pub fn pose(m: &PoseStamped) -> Result<Pose, CdrError> {
    if !m
        .position
        .iter()
        .chain(&m.orientation)
        .all(|v| v.is_finite())
    {
        return Err(invalid("pose", "not finite"));
    }
    let [x, y, z, w] = m.orientation;
    let q = Quaternion::new(w, x, y, z);
    if q.norm() < 1e-9 {
        return Err(invalid("pose.orientation", "zero quaternion"));
    }
    let r = UnitQuaternion::from_quaternion(q).to_rotation_matrix();
    Ok(Pose::new(r, Vector3::from(m.position)))
}

/// One lens's image: grey values (0–1) as `mono8`, rounded to the nearest step; a lossless
/// round trip for images that came from 8-bit sensors or renderers. The region lies in the
/// [`CameraInfo::roi`] that goes with it.
pub fn image(stamp: Timestamp, frame: &str, grey: &GreyImage) -> Image {
    encoded_image(stamp, frame, grey, Encoding::Mono8).expect("mono8 encodes any width")
}

/// One lens's image in `encoding` (as a camera of that encoding would send the same grey).
pub fn encoded_image(
    stamp: Timestamp,
    frame: &str,
    grey: &GreyImage,
    encoding: Encoding,
) -> Result<Image, EncodingError> {
    let r = grey.rect();
    let width = r.width() as u32;
    Ok(Image {
        header: header(stamp, frame),
        height: r.height() as u32,
        width,
        encoding: encoding.as_str().into(),
        is_bigendian: 0,
        step: width * encoding.bytes_per_pixel() as u32,
        data: grey_to_raw(encoding, width, grey.data())?,
    })
}

/// One lens's image compressed (JPEG or PNG), for a `…/compressed` topic.
pub fn compressed_image(
    stamp: Timestamp,
    frame: &str,
    grey: &GreyImage,
    compression: Compression,
) -> Result<CompressedImage, EncodingError> {
    Ok(CompressedImage {
        header: header(stamp, frame),
        format: compression.format().into(),
        data: grey_to_compressed(compression, grey.rect().width() as u32, grey.data())?,
    })
}

/// The calibration message of one lens, with the region its image of `stamp` covers.
pub fn camera_info(
    stamp: Timestamp,
    frame: &str,
    lens: &LensCalibration,
    region: &Rect,
) -> CameraInfo {
    let whole = region.x0 == 0
        && region.y0 == 0
        && region.width() == lens.width as usize
        && region.height() == lens.height as usize;
    CameraInfo {
        header: header(stamp, frame),
        height: lens.height,
        width: lens.width,
        distortion_model: lens.distortion_model.clone(),
        d: lens.D.clone(),
        k: lens.K,
        r: lens.R,
        p: lens.P,
        binning_x: 0,
        binning_y: 0,
        roi: if whole {
            RegionOfInterest::default()
        } else {
            RegionOfInterest {
                x_offset: region.x0.max(0) as u32,
                y_offset: region.y0.max(0) as u32,
                height: region.height() as u32,
                width: region.width() as u32,
                do_rectify: false,
            }
        },
    }
}

/// The grey image of one lens from its `Image` and `CameraInfo` (same stamp): any encoding of
/// [`crate::encoding`], converted by the renderer's luma rule, the region inside the frame,
/// `step · height` bytes. An encoding ctwin does not read is refused in field `encoding`.
pub fn grey_image(image: &Image, info: &CameraInfo) -> Result<GreyImage, CdrError> {
    let encoding =
        Encoding::parse(&image.encoding).map_err(|e| invalid("encoding", e.to_string()))?;
    same_stamp(&image.header, info)?;
    let samples = raw_to_grey(&RawImage {
        encoding,
        width: image.width,
        height: image.height,
        step: image.step,
        big_endian: image.is_bigendian != 0,
        data: &image.data,
    })
    .map_err(|e| invalid("data", e.to_string()))?;
    place(image.width, image.height, samples, info)
}

/// The grey image of one lens from its `CompressedImage` (JPEG or PNG) and `CameraInfo`.
pub fn grey_compressed(image: &CompressedImage, info: &CameraInfo) -> Result<GreyImage, CdrError> {
    same_stamp(&image.header, info)?;
    let (w, h, samples) = compressed_to_grey(&image.format, &image.data)
        .map_err(|e| invalid("data", e.to_string()))?;
    place(w, h, samples, info)
}

fn same_stamp(image: &Header, info: &CameraInfo) -> Result<(), CdrError> {
    if image.stamp != info.header.stamp {
        return Err(invalid(
            "header.stamp",
            "image and camera_info stamps differ",
        ));
    }
    Ok(())
}

/// `w × h` grey samples placed where `info`'s region says in its frame.
fn place(w: u32, h: u32, data: Vec<f32>, info: &CameraInfo) -> Result<GreyImage, CdrError> {
    let (w, h) = (w as usize, h as usize);
    if w == 0 || h == 0 {
        return Ok(GreyImage::blank(info.width, info.height));
    }
    let roi = info.roi;
    let rect = if roi.width == 0 || roi.height == 0 {
        Rect {
            x0: 0,
            y0: 0,
            x1: info.width as i32,
            y1: info.height as i32,
        }
    } else {
        // A region must lie inside the frame (this also keeps its corners inside i32).
        if roi.x_offset as u64 + roi.width as u64 > info.width as u64
            || roi.y_offset as u64 + roi.height as u64 > info.height as u64
        {
            return Err(invalid(
                "roi",
                format!(
                    "{}×{} region at ({}, {}) outside the {}×{} frame",
                    roi.width, roi.height, roi.x_offset, roi.y_offset, info.width, info.height
                ),
            ));
        }
        Rect {
            x0: roi.x_offset as i32,
            y0: roi.y_offset as i32,
            x1: (roi.x_offset as u64 + roi.width as u64).min(i32::MAX as u64) as i32,
            y1: (roi.y_offset as u64 + roi.height as u64).min(i32::MAX as u64) as i32,
        }
    };
    if rect.width() != w || rect.height() != h {
        return Err(invalid(
            "roi",
            format!(
                "{}×{} region for a {w}×{h} image",
                rect.width(),
                rect.height()
            ),
        ));
    }
    GreyImage::new(info.width, info.height, rect, data).map_err(|e| invalid("roi", e.to_string()))
}

/// A region request's rectangle (width or height 0: the whole frame).
pub fn region_of(rect: &Rect) -> RegionOfInterest {
    if rect.is_empty() {
        return RegionOfInterest::default();
    }
    RegionOfInterest {
        x_offset: rect.x0.max(0) as u32,
        y_offset: rect.y0.max(0) as u32,
        height: rect.height() as u32,
        width: rect.width() as u32,
        do_rectify: false,
    }
}

/// The rectangle of a requested region; `None` for the whole frame.
pub fn rect_of(roi: &RegionOfInterest) -> Option<Rect> {
    if roi.width == 0 || roi.height == 0 {
        return None;
    }
    let end = |o: u32, n: u32| (o as u64 + n as u64).min(i32::MAX as u64) as i32;
    Some(Rect {
        x0: roi.x_offset.min(i32::MAX as u32) as i32,
        y0: roi.y_offset.min(i32::MAX as u32) as i32,
        x1: end(roi.x_offset, roi.width),
        y1: end(roi.y_offset, roi.height),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::RosMessage;

    #[test]
    fn configurations_round_trip_and_names_may_come_in_any_order() {
        let q = Configuration::new(0.1, 0.05, 0.3, -0.4, 0.5, 2.0);
        let m = joint_state(Timestamp(5), Some(q.as_vector()), None);
        let back = JointState::decode(&m.encode()).unwrap();
        assert_eq!(configuration(&back).unwrap(), q);
        assert_eq!(optional_rate(&back).unwrap(), None);
        let mut shuffled = back.clone();
        shuffled.name.reverse();
        shuffled.position.reverse();
        assert_eq!(configuration(&shuffled).unwrap(), q);
    }

    #[test]
    fn bad_joint_states_are_refused_by_field() {
        let q = Configuration::default_start();
        let mut m = joint_state(Timestamp(0), Some(q.as_vector()), None);
        m.position[2] = f64::NAN;
        assert!(
            configuration(&m)
                .unwrap_err()
                .to_string()
                .contains("segment1_bend")
        );
        m.position.pop();
        assert!(configuration(&m).is_err());
        let mut m = joint_state(Timestamp(0), Some(q.as_vector()), None);
        m.name[0] = "elbow".into();
        assert!(
            configuration(&m)
                .unwrap_err()
                .to_string()
                .contains("stem_rotation")
        );
    }

    #[test]
    fn poses_round_trip() {
        let p = Pose::from_rpy(0.3, -0.2, 1.0, Vector3::new(0.01, -0.02, 0.05));
        let back =
            pose(&PoseStamped::decode(&pose_stamped(Timestamp(1), "tc", &p).encode()).unwrap())
                .unwrap();
        assert!((back.translation - p.translation).norm() < 1e-15);
        assert!((back.rotation.matrix() - p.rotation.matrix()).norm() < 1e-12);
        let mut zero = pose_stamped(Timestamp(1), "tc", &p);
        zero.orientation = [0.0; 4];
        assert!(pose(&zero).is_err());
    }

    #[test]
    fn regions_of_8_bit_images_round_trip_exactly() {
        let rect = Rect {
            x0: 10,
            y0: 20,
            x1: 13,
            y1: 22,
        };
        let data: Vec<f32> = (0..6).map(|k| (40 * k) as f32 / 255.0).collect();
        let grey = GreyImage::new(64, 48, rect, data).unwrap();
        let lens = ctwin_geometry::camera::StereoRig::default_endoscope()
            .scaled(64.0 / 1920.0)
            .unwrap()
            .rectified()
            .left;
        let img = Image::decode(&image(Timestamp(9), "ll", &grey).encode()).unwrap();
        let mut info = camera_info(Timestamp(9), "ll", &lens, &rect);
        info.width = 64;
        info.height = 48;
        let info = CameraInfo::decode(&info.encode()).unwrap();
        assert_eq!(grey_image(&img, &info).unwrap(), grey);
        // A region that does not fit the image, or that leaves the frame, is refused.
        let mut wrong = info.clone();
        wrong.roi.width = 4;
        assert!(grey_image(&img, &wrong).is_err());
        let mut outside = info.clone();
        outside.roi.x_offset = 63;
        assert!(grey_image(&img, &outside).is_err());
        // An offset past i32 (the fuzzer's find: it overflowed the region's width).
        let mut far = info.clone();
        far.roi.x_offset = u32::MAX - 1;
        assert!(grey_image(&img, &far).is_err());
        let mut short = img.clone();
        short.data.pop();
        assert!(grey_image(&short, &info).is_err());
    }

    #[test]
    fn a_jaws_effort_crosses_the_wire_and_a_missing_or_bad_one_is_none() {
        let stamp = Timestamp(1_000);
        let m =
            JointState::decode(&jaw_state_with_effort(stamp, 0.03, Some(-0.1), Some(0.1)).encode())
                .unwrap();
        assert_eq!(jaw_opening(&m).unwrap(), (0.03, Some(-0.1)));
        assert_eq!(jaw_effort(&m).unwrap(), Some(0.1));
        // An effort without a rate: the rate goes as NaN (ROS's JointState has no holes) and
        // reads back as unknown.
        let m = jaw_state_with_effort(stamp, 0.03, None, Some(0.1));
        assert_eq!(jaw_opening(&m).unwrap(), (0.03, None));
        assert_eq!(jaw_effort(&m).unwrap(), Some(0.1));
        assert_eq!(jaw_effort(&jaw_state(stamp, 0.03, None)).unwrap(), None);
        let mut bad = jaw_state_with_effort(stamp, 0.03, None, Some(0.1));
        bad.effort[0] = f64::INFINITY;
        assert_eq!(jaw_effort(&bad).unwrap(), None);
    }
}
