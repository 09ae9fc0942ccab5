"""The Python side's wire format against the Rust side's: the golden CDR bytes that rosbags
wrote for hil's tests, the type hashes in every key, and the copied definitions."""

import re

import pytest

from conftest import REPO
from ctwin import wire

GOLDEN = {
    "JOINT_STATE": wire.JOINT_STATE,
    "POSE_STAMPED": wire.POSE_STAMPED,
    "IMAGE": wire.IMAGE,
    "CAMERA_INFO": wire.CAMERA_INFO,
    "OPERATING_STATE": wire.OPERATING_STATE,
    "REGION_REQUEST": wire.REGION_REQUEST,
    "COMPRESSED_IMAGE": "sensor_msgs/msg/CompressedImage",
    "STRING_STAMPED": wire.STRING_STAMPED,
    "POSE_WITH_COVARIANCE_STAMPED": wire.POSE_WITH_COVARIANCE_STAMPED,
}


def golden_bytes():
    text = (REPO / "hil" / "src" / "msgs" / "golden.rs").read_text()
    out = {}
    for name, body in re.findall(r"pub const (\w+): &\[u8\] = &\[(.*?)\];", text, re.S):
        out[name] = bytes(int(b, 16) for b in re.findall(r"0x([0-9a-f]{2})", body))
    return out


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_every_golden_message_decodes_and_encodes_to_the_same_bytes(name):
    payload = golden_bytes()[name]
    msg = wire.decode(payload, GOLDEN[name])
    assert wire.encode(msg) == payload


def test_the_type_hashes_are_those_of_the_rust_side():
    text = (REPO / "hil" / "src" / "msgs" / "mod.rs").read_text()
    pairs = re.findall(r'const TYPE: &\'static str = "([^"]+)";\s*const HASH: &\'static str =\s*"([^"]+)"', text)
    assert len(pairs) >= 10
    for ros_type, hash_ in pairs:
        assert wire.type_hash(ros_type) == hash_, ros_type


def test_keys_tokens_and_gids_are_rmw_zenohs():
    # hil/README.md's table and keys.rs's tests (rmw_zenoh's design document).
    assert wire.key_expr("/PSM1/measured_js", wire.JOINT_STATE) == (
        "0/PSM1/measured_js/sensor_msgs::msg::dds_::JointState_/"
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
    )
    assert (
        wire.liveliness_token(0, "aac3178e146ba6f1fc6e6a4085e77f21", 0, 0, "NN", "/", "listener")
        == "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    )
    token = (
        "@ros2_lv/0/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        "std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,"
    )
    assert wire.gid_of(token) == bytes(
        [0xEB, 0x85, 0xFA, 0x88, 0x3B, 0x78, 0x46, 0xDC, 0x44, 0x8A, 0x45, 0x01, 0x89, 0x0A, 0xD0, 0x62]
    )
    a = wire.attachment(1, 1_700_000_000_000_000_000, bytes([7] * 16))
    assert len(a) == 33 and a[:8] == bytes([1, 0, 0, 0, 0, 0, 0, 0]) and a[16] == 0x10


def test_the_packaged_copies_are_the_repositorys():
    import ctwin

    pkg = REPO / "python" / "src" / "ctwin"
    for msg in (REPO / "hil" / "msg").glob("*.msg"):
        assert (pkg / "msg" / msg.name).read_text() == msg.read_text(), msg.name
    scenario = "cube-120g-closed.toml"
    assert (pkg / "scenarios" / scenario).read_text() == (REPO / "scenarios" / "scenarios" / scenario).read_text()
    assert ctwin.__file__


def test_the_joint_names_are_the_rust_sides():
    import ctwin

    text = (REPO / "hil" / "src" / "convert.rs").read_text()
    block = re.search(r"pub const JOINT_NAMES: \[&str; 6\] = \[(.*?)\];", text, re.S).group(1)
    assert tuple(re.findall(r'"(\w+)"', block)) == ctwin.JOINT_NAMES
