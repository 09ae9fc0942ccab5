use super::golden;
use super::*;
use proptest::prelude::*;

/// The values `scripts/hil/ros_golden.py` serialized with rosbags.
fn header(sec: i32, nanosec: u32, frame: &str) -> Header {
    Header {
        stamp: Time { sec, nanosec },
        frame_id: frame.into(),
    }
}

fn roi(x: u32, y: u32, h: u32, w: u32) -> RegionOfInterest {
    RegionOfInterest {
        x_offset: x,
        y_offset: y,
        height: h,
        width: w,
        do_rectify: false,
    }
}

fn joint_state() -> JointState {
    JointState {
        header: header(12, 500_000_000, "tc"),
        name: vec!["phi".into(), "d".into()],
        position: vec![0.25, -0.0125],
        velocity: vec![1.5],
        effort: vec![],
    }
}

fn pose_stamped() -> PoseStamped {
    PoseStamped {
        header: header(1, 2, "tc"),
        position: [0.001, -0.002, 0.06],
        orientation: [0.0, 0.0, 0.6, 0.8],
    }
}

fn pose_with_covariance() -> PoseWithCovarianceStamped {
    PoseWithCovarianceStamped {
        header: header(13, 14, "ll"),
        position: [0.01, 0.02, 0.09],
        orientation: [0.6, 0.0, 0.0, 0.8],
        covariance: std::array::from_fn(|i| i as f64 * 1e-6),
    }
}

fn image() -> Image {
    Image {
        header: header(0, 16_666_667, "ll"),
        height: 2,
        width: 3,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: 3,
        data: vec![1, 2, 3, 4, 5, 6],
    }
}

fn camera_info() -> CameraInfo {
    CameraInfo {
        header: header(3, 4, "ll"),
        height: 480,
        width: 640,
        distortion_model: "plumb_bob".into(),
        d: vec![-0.1, 0.01, 0.0, 0.0, 0.0],
        k: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            500.0, 0.0, 320.0, -2.5, 0.0, 500.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        binning_x: 0,
        binning_y: 0,
        roi: roi(10, 20, 30, 40),
    }
}

fn operating_state() -> OperatingState {
    OperatingState {
        header: header(5, 6, ""),
        state: "PAUSED".into(),
        is_homed: true,
        is_busy: false,
    }
}

fn region_request() -> RegionRequest {
    RegionRequest {
        header: header(7, 8, ""),
        first: true,
        left: vec![
            roi(1, 2, 3, 4),
            RegionOfInterest {
                do_rectify: true,
                ..roi(9, 10, 11, 12)
            },
        ],
        right: vec![],
    }
}

fn compressed_image() -> CompressedImage {
    CompressedImage {
        header: header(9, 10, "ll"),
        format: "jpeg".into(),
        data: vec![255, 216, 255, 217],
    }
}

fn string_stamped() -> StringStamped {
    StringStamped {
        header: header(11, 12, ""),
        string: "enable".into(),
    }
}

fn matches_golden<M: RosMessage + PartialEq + std::fmt::Debug>(m: &M, golden: &[u8]) {
    assert_eq!(m.encode(), golden, "{} encoding", M::TYPE);
    assert_eq!(&M::decode(golden).unwrap(), m, "{} decoding", M::TYPE);
}

#[test]
fn every_message_matches_the_reference_bytes() {
    matches_golden(&joint_state(), golden::JOINT_STATE);
    matches_golden(&pose_stamped(), golden::POSE_STAMPED);
    matches_golden(&image(), golden::IMAGE);
    matches_golden(&camera_info(), golden::CAMERA_INFO);
    matches_golden(&operating_state(), golden::OPERATING_STATE);
    matches_golden(&region_request(), golden::REGION_REQUEST);
    matches_golden(&compressed_image(), golden::COMPRESSED_IMAGE);
    matches_golden(&string_stamped(), golden::STRING_STAMPED);
    matches_golden(
        &pose_with_covariance(),
        golden::POSE_WITH_COVARIANCE_STAMPED,
    );
}

#[test]
fn the_operating_state_reads_as_its_definition_by_hand() {
    let mut expected = vec![0x00, 0x01, 0x00, 0x00]; // CDR_LE
    expected.extend_from_slice(&5i32.to_le_bytes()); // header.stamp.sec
    expected.extend_from_slice(&6u32.to_le_bytes()); // header.stamp.nanosec
    expected.extend_from_slice(&[1, 0, 0, 0, 0]); // frame_id "": length 1, NUL
    expected.extend_from_slice(&[0, 0, 0]); // pad to 4
    expected.extend_from_slice(&[7, 0, 0, 0]); // state: length 7
    expected.extend_from_slice(b"PAUSED\0");
    expected.extend_from_slice(&[1, 0]); // is_homed, is_busy
    assert_eq!(expected, golden::OPERATING_STATE);
}

#[test]
fn type_names_and_hashes_are_those_of_rmw_zenoh() {
    assert_eq!(
        dds_type_name(JointState::TYPE),
        "sensor_msgs::msg::dds_::JointState_"
    );
    assert_eq!(
        dds_type_name(OperatingState::TYPE),
        "crtk_msgs::msg::dds_::OperatingState_"
    );
    for hash in [
        JointState::HASH,
        PoseStamped::HASH,
        Image::HASH,
        CameraInfo::HASH,
        RegionOfInterest::HASH,
        OperatingState::HASH,
        RegionRequest::HASH,
        CompressedImage::HASH,
        StringStamped::HASH,
    ] {
        assert_eq!(hash.len(), 71, "{hash}");
        assert!(hash.starts_with("RIHS01_"));
        assert!(
            hash[7..]
                .bytes()
                .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
        );
    }
}

/// Every truncation of every reference message is an error (the structure is checked, not
/// guessed), never a panic.
#[test]
fn every_truncation_is_an_error() {
    fn all<M: RosMessage>(golden: &[u8]) {
        for n in 0..golden.len() {
            // A cut inside the final alignment padding still holds the whole message.
            let whole = golden[n..].iter().all(|&b| b == 0) && M::decode(&golden[..n]).is_ok();
            assert!(
                M::decode(&golden[..n]).is_err() || whole,
                "{} cut at {n} decoded",
                M::TYPE
            );
        }
    }
    all::<JointState>(golden::JOINT_STATE);
    all::<PoseStamped>(golden::POSE_STAMPED);
    all::<Image>(golden::IMAGE);
    all::<CameraInfo>(golden::CAMERA_INFO);
    all::<OperatingState>(golden::OPERATING_STATE);
    all::<RegionRequest>(golden::REGION_REQUEST);
    all::<CompressedImage>(golden::COMPRESSED_IMAGE);
    all::<StringStamped>(golden::STRING_STAMPED);
    all::<PoseWithCovarianceStamped>(golden::POSE_WITH_COVARIANCE_STAMPED);
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = JointState::decode(&bytes);
        let _ = PoseStamped::decode(&bytes);
        let _ = Image::decode(&bytes);
        let _ = CameraInfo::decode(&bytes);
        let _ = OperatingState::decode(&bytes);
        let _ = RegionRequest::decode(&bytes);
    }

    #[test]
    fn corrupted_reference_messages_never_panic(at in 0usize..400, value in any::<u8>()) {
        for golden in [golden::JOINT_STATE, golden::CAMERA_INFO, golden::IMAGE] {
            let mut bytes = golden.to_vec();
            let i = at % bytes.len();
            bytes[i] = value;
            let _ = JointState::decode(&bytes);
            let _ = CameraInfo::decode(&bytes);
            let _ = Image::decode(&bytes);
        }
    }

    #[test]
    fn joint_states_round_trip(
        names in proptest::collection::vec("[a-z_]{0,12}", 0..7),
        position in proptest::collection::vec(-10.0f64..10.0, 0..7),
        sec in 0i32..i32::MAX, nanosec in 0u32..1_000_000_000,
    ) {
        let m = JointState {
            header: header(sec, nanosec, "tc"),
            name: names,
            velocity: position.iter().map(|p| -p).collect(),
            position,
            effort: vec![],
        };
        prop_assert_eq!(JointState::decode(&m.encode()).unwrap(), m);
    }
}
