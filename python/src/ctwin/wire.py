"""What crosses the wire, as ctwin's Rust side (``ctwin-hil``) and ROS 2's ``rmw_zenoh_cpp`` put it.

- Data keys: ``<domain>/<topic without its leading />/<DDS type name>/<RIHS01 hash>``.
- Every sample carries a 33-byte attachment: sequence number (i64 LE, from 1), source time
  (i64 LE, ns since the UNIX epoch), ``0x10`` and the publisher's GID (XXH3-128 of its
  liveliness token, low then high 64 bits, little-endian).
- Payloads are plain little-endian CDR, written and read by the ``rosbags`` package's ROS 2
  Jazzy type store; ctwin's own types (``ctwin_msgs/msg/RegionRequest``, and CRTK's
  ``OperatingState`` and ``StringStamped``) come from the ``.msg`` files shipped beside this
  module, copies of ``hil/msg/``.
"""

from __future__ import annotations

import itertools
import struct
import time
from importlib import resources

import xxhash
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

#: The QoS chunk of a token: reliable, volatile, keep-last 10.
QOS_RELIABLE_KEEP_LAST_10 = "::,10:,:,:,,"

_OWN_TYPES = {
    "crtk_msgs/msg/OperatingState": "OperatingState.msg",
    "crtk_msgs/msg/StringStamped": "StringStamped.msg",
    "ctwin_msgs/msg/RegionRequest": "RegionRequest.msg",
}


def _typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    for name, file in _OWN_TYPES.items():
        text = resources.files("ctwin").joinpath("msg", file).read_text()
        store.register(get_types_from_msg(text, name))
    return store


STORE = _typestore()
T = STORE.types

JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_WITH_COVARIANCE_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
OPERATING_STATE = "crtk_msgs/msg/OperatingState"
STRING_STAMPED = "crtk_msgs/msg/StringStamped"
REGION_REQUEST = "ctwin_msgs/msg/RegionRequest"


def encode(msg) -> bytes:
    """The CDR payload of ``msg`` (encapsulation header included)."""
    return bytes(STORE.serialize_cdr(msg, msg.__msgtype__))


def decode(payload: bytes, ros_type: str):
    """A message of ``ros_type`` from its CDR payload."""
    return STORE.deserialize_cdr(payload, ros_type)


def type_hash(ros_type: str) -> str:
    """The RIHS01 hash rmw_zenoh puts in every key (REP 2011)."""
    return STORE.hash_rihs01(ros_type)


def dds_type_name(ros_type: str) -> str:
    """``sensor_msgs/msg/JointState`` → ``sensor_msgs::msg::dds_::JointState_``."""
    *package, name = ros_type.split("/")
    return "::".join(package) + f"::dds_::{name}_"


def key_expr(topic: str, ros_type: str, domain: int = 0) -> str:
    """The key expression samples of ``topic`` are put on."""
    name = topic.strip("/")
    return f"{domain}/{name}/{dds_type_name(ros_type)}/{type_hash(ros_type)}"


def mangle(name: str) -> str:
    """``/`` → ``%``, as rmw_zenoh writes names inside tokens."""
    return name.replace("/", "%")


def liveliness_token(domain, zid, nid, eid, kind, namespace, node, topic=None, ros_type=None):
    """A node's (``kind`` ``NN``) or one of its publishers' (``MP``) or subscriptions' (``MS``)
    liveliness token."""
    token = f"@ros2_lv/{domain}/{zid}/{nid}/{eid}/{kind}/%/{mangle(namespace)}/{mangle(node)}"
    if topic is not None:
        token += (
            f"/{mangle(topic)}/{mangle(dds_type_name(ros_type))}/{mangle(type_hash(ros_type))}"
            f"/{QOS_RELIABLE_KEEP_LAST_10}"
        )
    return token


def gid_of(token: str) -> bytes:
    """The GID rmw_zenoh derives from an entity's token."""
    h = xxhash.xxh3_128(token.encode()).intdigest()
    return struct.pack("<QQ", h & (2**64 - 1), h >> 64)


def attachment(sequence: int, source_time_ns: int, gid: bytes) -> bytes:
    """The 33-byte attachment of one sample."""
    return struct.pack("<qq", sequence, source_time_ns) + bytes([16]) + gid


def header(stamp_ns: int, frame_id: str = ""):
    """A ``std_msgs/Header`` at ``stamp_ns``."""
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
        frame_id=frame_id,
    )


def stamp_ns(h) -> int:
    """The stamp of a header, in ns."""
    return int(h.stamp.sec) * 10**9 + int(h.stamp.nanosec)


class Publisher:
    """A publisher with rmw_zenoh's attachment and liveliness token."""

    _ids = itertools.count(100)

    def __init__(self, session, domain, node_ns, node_name, topic, ros_type, nid=0):
        self.ros_type = ros_type
        self.topic = topic
        self._pub = session.declare_publisher(key_expr(topic, ros_type, domain))
        token = liveliness_token(
            domain, str(session.zid()), nid, next(self._ids), "MP", node_ns, node_name, topic, ros_type
        )
        self._token = session.liveliness().declare_token(token)
        self._gid = gid_of(token)
        self._sequence = 0

    def put(self, msg) -> None:
        self._sequence += 1
        self._pub.put(encode(msg), attachment=attachment(self._sequence, time.time_ns(), self._gid))

    def undeclare(self) -> None:
        for entity in (self._token, self._pub):
            try:
                entity.undeclare()
            except Exception:  # already gone with its session
                pass
