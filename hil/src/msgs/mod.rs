//! The ROS 2 messages hil speaks, field for field as their `.msg` definitions (ROS 2 Jazzy:
//! `builtin_interfaces`, `std_msgs`, `sensor_msgs`, `geometry_msgs`; `crtk_msgs` from
//! collaborative-robotics/crtk_msgs (`OperatingState`, `StringStamped`); `ctwin_msgs/RegionRequest` is ctwin's own, defined in
//! `hil/msg/RegionRequest.msg`). Each knows its ROS type name and its RIHS01 type hash (REP
//! 2011), which rmw_zenoh puts in every key expression.
//!
//! Decoding checks structure (lengths, strings, bools, trailing bytes); what the values mean
//! (finite, the right number of joints) is checked where they are turned into the
//! controller's types ([`crate::convert`]).

#[cfg(test)]
mod golden;
#[cfg(test)]
mod tests;

use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// A ROS 2 message on the wire.
pub trait RosMessage: Sized {
    /// The ROS type name, `package/msg/Name`.
    const TYPE: &'static str;
    /// Its RIHS01 type hash, as rmw_zenoh writes it (`RIHS01_` and 64 lowercase hex digits).
    const HASH: &'static str;

    /// Write the fields.
    fn write(&self, w: &mut CdrWriter);
    /// Read the fields.
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError>;

    /// The CDR payload (encapsulation header included).
    fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.write(&mut w);
        w.finish()
    }

    /// From a CDR payload; anything left over beyond alignment padding is an error.
    fn decode(payload: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(payload)?;
        let m = Self::read(&mut r)?;
        r.finish()?;
        Ok(m)
    }
}

/// The DDS type name rmw_zenoh puts in keys: `sensor_msgs/msg/JointState` →
/// `sensor_msgs::msg::dds_::JointState_`.
pub fn dds_type_name(ros_type: &str) -> String {
    let mut parts: Vec<&str> = ros_type.split('/').collect();
    let name = parts.pop().unwrap_or_default();
    format!("{}::dds_::{name}_", parts.join("::"))
}

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, below 1e9.
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds on the robot's clock (saturating at `i32::MAX` s, year 2038).
    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// In nanoseconds; `None` for a negative time or nanoseconds of a whole second or more.
    pub fn to_nanos(&self) -> Option<u64> {
        (self.sec >= 0 && self.nanosec < 1_000_000_000)
            .then(|| self.sec as u64 * 1_000_000_000 + self.nanosec as u64)
    }

    fn write(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            sec: r.i32("stamp.sec")?,
            nanosec: r.u32("stamp.nanosec")?,
        })
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Header {
    /// When.
    pub stamp: Time,
    /// In which frame (the paper's names: `tc`, `ll`, `rl`).
    pub frame_id: String,
}

impl Header {
    /// A header at `ns` in `frame`.
    pub fn at(ns: u64, frame: &str) -> Self {
        Self {
            stamp: Time::from_nanos(ns),
            frame_id: frame.to_string(),
        }
    }

    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::read(r)?,
            frame_id: r.string("header.frame_id")?,
        })
    }
}

/// `sensor_msgs/msg/JointState`: `measured_js`, `servo_jp`, `servo_jv` and the jaw's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (rad, m).
    pub position: Vec<f64>,
    /// Velocities (rad/s, m/s).
    pub velocity: Vec<f64>,
    /// Efforts (N m, N).
    pub effort: Vec<f64>,
}

impl RosMessage for JointState {
    const TYPE: &'static str = "sensor_msgs/msg/JointState";
    const HASH: &'static str =
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.strings(&self.name);
        w.f64_seq(&self.position);
        w.f64_seq(&self.velocity);
        w.f64_seq(&self.effort);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            name: r.strings("name")?,
            position: r.f64_seq("position")?,
            velocity: r.f64_seq("velocity")?,
            effort: r.f64_seq("effort")?,
        })
    }
}

/// `geometry_msgs/msg/PoseStamped`: `measured_cp` and the twin's ground truth.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseStamped {
    /// Stamp and the frame the pose is in.
    pub header: Header,
    /// `geometry_msgs/Point position` (m).
    pub position: [f64; 3],
    /// `geometry_msgs/Quaternion orientation`, `[x, y, z, w]`.
    pub orientation: [f64; 4],
}

impl RosMessage for PoseStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseStamped";
    const HASH: &'static str =
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.f64_array(&self.position);
        w.f64_array(&self.orientation);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            position: r.f64_array("pose.position")?,
            orientation: r.f64_array("pose.orientation")?,
        })
    }
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`: the robot-side tracker's marker pose with
/// its uncertainty, as an optical tracking system reports one.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseWithCovarianceStamped {
    /// Stamp and the frame the pose is in.
    pub header: Header,
    /// `pose.pose.position` (m).
    pub position: [f64; 3],
    /// `pose.pose.orientation`, `[x, y, z, w]`.
    pub orientation: [f64; 4],
    /// `pose.covariance`: row-major 6×6 over (x, y, z, rotation about x, y, z), m² and rad².
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovarianceStamped {
    fn default() -> Self {
        Self {
            header: Header::default(),
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            covariance: [0.0; 36],
        }
    }
}

impl RosMessage for PoseWithCovarianceStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseWithCovarianceStamped";
    const HASH: &'static str =
        "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.f64_array(&self.position);
        w.f64_array(&self.orientation);
        w.f64_array(&self.covariance);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            position: r.f64_array("pose.pose.position")?,
            orientation: r.f64_array("pose.pose.orientation")?,
            covariance: r.f64_array("pose.covariance")?,
        })
    }
}

/// `sensor_msgs/msg/Image`: one lens's frame (or its region, see [`CameraInfo::roi`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Image {
    /// Mid-exposure stamp, the lens's frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`mono8`).
    pub encoding: String,
    /// 1 for big-endian multi-byte pixels.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// `step · height` bytes.
    pub data: Vec<u8>,
}

impl RosMessage for Image {
    const TYPE: &'static str = "sensor_msgs/msg/Image";
    const HASH: &'static str =
        "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.bytes(&self.data);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            height: r.u32("height")?,
            width: r.u32("width")?,
            encoding: r.string("encoding")?,
            is_bigendian: r.u8("is_bigendian")?,
            step: r.u32("step")?,
            data: r.bytes("data")?,
        })
    }
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RegionOfInterest {
    /// Left column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Rows (0: the whole frame).
    pub height: u32,
    /// Columns (0: the whole frame).
    pub width: u32,
    /// Whether the region is of the rectified image.
    pub do_rectify: bool,
}

impl RegionOfInterest {
    fn write(&self, w: &mut CdrWriter) {
        w.u32(self.x_offset);
        w.u32(self.y_offset);
        w.u32(self.height);
        w.u32(self.width);
        w.bool(self.do_rectify);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            x_offset: r.u32("roi.x_offset")?,
            y_offset: r.u32("roi.y_offset")?,
            height: r.u32("roi.height")?,
            width: r.u32("roi.width")?,
            do_rectify: r.bool("roi.do_rectify")?,
        })
    }
}

impl RosMessage for RegionOfInterest {
    const TYPE: &'static str = "sensor_msgs/msg/RegionOfInterest";
    const HASH: &'static str =
        "RIHS01_ad16bcba5f9131dcdba6fbded19f726f5440e3c513b4fb586dd3027eeed8abb1";

    fn write(&self, w: &mut CdrWriter) {
        RegionOfInterest::write(self, w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        RegionOfInterest::read(r)
    }
}

/// `sensor_msgs/msg/CameraInfo`: one lens's calibration, and with `roi` where in the frame the
/// image of the same stamp lies (ROS's convention for a region read-out).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CameraInfo {
    /// Stamp of the image it belongs to, the lens's frame.
    pub header: Header,
    /// Full-frame rows.
    pub height: u32,
    /// Full-frame columns.
    pub width: u32,
    /// `plumb_bob` (k1, k2, p1, p2, k3).
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsics, row-major 3×3.
    pub k: [f64; 9],
    /// Rectification rotation, row-major 3×3.
    pub r: [f64; 9],
    /// Projection, row-major 3×4.
    pub p: [f64; 12],
    /// Horizontal binning (0 or 1: none).
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// The region the image covers (all zero: the whole frame).
    pub roi: RegionOfInterest,
}

impl RosMessage for CameraInfo {
    const TYPE: &'static str = "sensor_msgs/msg/CameraInfo";
    const HASH: &'static str =
        "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.f64_seq(&self.d);
        w.f64_array(&self.k);
        w.f64_array(&self.r);
        w.f64_array(&self.p);
        w.u32(self.binning_x);
        w.u32(self.binning_y);
        RegionOfInterest::write(&self.roi, w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            height: r.u32("height")?,
            width: r.u32("width")?,
            distortion_model: r.string("distortion_model")?,
            d: r.f64_seq("d")?,
            k: r.f64_array("k")?,
            r: r.f64_array("r")?,
            p: r.f64_array("p")?,
            binning_x: r.u32("binning_x")?,
            binning_y: r.u32("binning_y")?,
            roi: RegionOfInterest::read(r)?,
        })
    }
}

/// `crtk_msgs/msg/OperatingState`: `DISABLED`, `ENABLED`, `PAUSED` or `FAULT`, homed, busy.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct OperatingState {
    /// Stamp.
    pub header: Header,
    /// The CRTK state.
    pub state: String,
    /// Homed.
    pub is_homed: bool,
    /// Moving towards a set-point.
    pub is_busy: bool,
}

impl RosMessage for OperatingState {
    const TYPE: &'static str = "crtk_msgs/msg/OperatingState";
    const HASH: &'static str =
        "RIHS01_5cc57eea589b217fe5194bf2735b91d4a7f2dd5ac1245ae657f7ea7590c2c80e";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.state);
        w.bool(self.is_homed);
        w.bool(self.is_busy);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            state: r.string("state")?,
            is_homed: r.bool("is_homed")?,
            is_busy: r.bool("is_busy")?,
        })
    }
}

/// `ctwin_msgs/msg/RegionRequest`: the pixels of the next stereo frame the tracker will read.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RegionRequest {
    /// `stamp`: the last frame the client received (0 before the first).
    pub header: Header,
    /// No frame received yet.
    pub first: bool,
    /// Left lens's rectangles (none: the whole frame).
    pub left: Vec<RegionOfInterest>,
    /// Right lens's rectangles.
    pub right: Vec<RegionOfInterest>,
}

impl RosMessage for RegionRequest {
    const TYPE: &'static str = "ctwin_msgs/msg/RegionRequest";
    const HASH: &'static str =
        "RIHS01_bc2a1e911f27f945d0734612ee24fc01251e165dc6cb1ef6d2ec55e044c4b090";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.bool(self.first);
        for lens in [&self.left, &self.right] {
            w.u32(lens.len() as u32);
            for r in lens {
                RegionOfInterest::write(r, w);
            }
        }
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let first = r.bool("first")?;
        let mut lens = || -> Result<Vec<RegionOfInterest>, CdrError> {
            // Each element is 17 bytes at least.
            let n = r.count("regions", 17)?;
            (0..n).map(|_| RegionOfInterest::read(r)).collect()
        };
        let left = lens()?;
        let right = lens()?;
        Ok(Self {
            header,
            first,
            left,
            right,
        })
    }
}

/// `sensor_msgs/msg/CompressedImage`: one lens's frame as JPEG or PNG bytes (`image_transport`'s
/// `compressed` plugin; `format` is `jpeg`, `png`, or `<encoding>; jpeg compressed <encoding>`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CompressedImage {
    /// Stamp, the lens's frame.
    pub header: Header,
    /// The compression format.
    pub format: String,
    /// The compressed bytes.
    pub data: Vec<u8>,
}

impl RosMessage for CompressedImage {
    const TYPE: &'static str = "sensor_msgs/msg/CompressedImage";
    const HASH: &'static str =
        "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.format);
        w.bytes(&self.data);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            format: r.string("format")?,
            data: r.bytes("data")?,
        })
    }
}

/// `crtk_msgs/msg/StringStamped`: a CRTK `state_command` (`enable`, `disable`, `home`,
/// `unhome`, `pause`, `resume`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StringStamped {
    /// Stamp.
    pub header: Header,
    /// The command.
    pub string: String,
}

impl RosMessage for StringStamped {
    const TYPE: &'static str = "crtk_msgs/msg/StringStamped";
    const HASH: &'static str =
        "RIHS01_83efb802e6596e03f69ac322e3231037329946f2bd13ed48874d97f5b8f5db1d";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.string);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            string: r.string("string")?,
        })
    }
}
