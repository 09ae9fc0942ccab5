"""A client of a ctwin robot over Zenoh: a served twin, or a lab's rig through its router.

The robot steps in lock-step with its client (``docs/robot.md``): each period it publishes
every arm's state at its stamp, sends a frame when asked for one, and waits for a
``servo_jv`` of every arm stamped with that period's stamp before it lets the period pass.
:class:`Client` speaks that protocol: :meth:`Client.step` sends the commands and returns the
next period's state. Everything is SI: rad, m, s; poses are ``[x, y, z, qx, qy, qz, qw]``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import threading
import time
from typing import Optional, Sequence

import numpy as np
import zenoh

from . import wire

#: ctwin's names of ψ = [φ, d, θ1, δ1, θ2, δ2].
JOINT_NAMES = (
    "stem_rotation",
    "stem_feed",
    "segment1_bend",
    "segment1_direction",
    "segment2_bend",
    "segment2_direction",
)

ROBOT_NODE = "ctwin_robot"
CLIENT_NODE = "ctwin_python"


# zenoh's runtime threads do not survive a fork: a process forked after this one opened a
# session cannot open one of its own (it hangs). Such a child is told so instead.
_SESSION_OPENED = False
_FORKED_AFTER_SESSION = False


def _after_fork_in_child():
    global _FORKED_AFTER_SESSION
    _FORKED_AFTER_SESSION = _FORKED_AFTER_SESSION or _SESSION_OPENED


os.register_at_fork(after_in_child=_after_fork_in_child)


class CtwinError(RuntimeError):
    """Something the robot or the client refused."""


class RobotLost(CtwinError):
    """The robot went away: its process ended, it was disabled, or its data stopped."""


class ServerExited(RobotLost):
    """The ``ctwin serve`` process this client started has ended."""


@dataclasses.dataclass
class State:
    """Every arm's state at one stamp."""

    #: The period's stamp (ns on the robot's clock).
    stamp_ns: int
    #: ψ of each arm, shape ``(arms, 6)`` (rad, m).
    joints: np.ndarray
    #: Each arm's wrist marker ``ll_T_wm`` as the robot-side tracker read this period's frame
    #: (``None`` when lost, or without ``--tracker``).
    marker_poses: list
    #: Each arm's marker covariance (6×6, m² and rad²; ``None`` with its pose).
    marker_covariances: list
    #: Each arm's true ``tc_T_tip`` (twin only; ``None`` from a rig).
    truth: list
    #: Each arm's nominal ``tc_T_tip`` (``measured_cp``), when the robot sends one.
    measured_cp: list

    @property
    def time_s(self) -> float:
        return self.stamp_ns * 1e-9


@dataclasses.dataclass
class Lens:
    """One lens's image of a frame and its calibration."""

    #: The image (``(h, w)`` grey, or ``(h, w, 3)`` colour), a region of the frame at ``offset``.
    image: np.ndarray
    #: ``(x, y)`` of the image's first pixel in the whole frame.
    offset: tuple
    #: ``sensor_msgs/CameraInfo``: ``k``, ``d``, ``r``, ``p``, ``width``, ``height``.
    info: object
    stamp_ns: int


@dataclasses.dataclass
class Frame:
    """A stereo frame: left and right :class:`Lens`."""

    left: Lens
    right: Lens


def image_array(msg) -> np.ndarray:
    """A ``sensor_msgs/Image`` as a numpy array (mono8/16 ``(h, w)``, rgb8/bgr8 as RGB ``(h, w, 3)``)."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(h, step)
    enc = msg.encoding
    if enc == "mono8":
        return data[:, :w].copy()
    if enc == "mono16":
        return data[:, : 2 * w].copy().view("<u2" if not msg.is_bigendian else ">u2").reshape(h, w)
    if enc in ("rgb8", "bgr8"):
        a = data[:, : 3 * w].reshape(h, w, 3)
        return (a if enc == "rgb8" else a[:, :, ::-1]).copy()
    if enc in ("rgba8", "bgra8"):
        a = data[:, : 4 * w].reshape(h, w, 4)[:, :, :3]
        return (a if enc == "rgba8" else a[:, :, ::-1]).copy()
    raise CtwinError(f"image encoding {enc!r} is not read by the Python client")


def _pose7(pose) -> np.ndarray:
    p, q = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w])


class Client:
    """A lock-step client of the robot at ``endpoint`` (``tcp/HOST:PORT``).

    ``namespace`` and ``arms`` are the robot's layout as ``ctwin serve --topics`` prints it:
    one arm's topics sit at the namespace, several arms' under ``/<ns>/<arm>``. ``mode`` is
    ``"peer"`` (the robot listens at ``endpoint``) or ``"client"`` (``endpoint`` is a router).
    ``timeout_s`` bounds every wait for the robot; past it the robot is lost.
    """

    def __init__(
        self,
        endpoint: str,
        namespace: str = "ctwin",
        arms: Sequence[str] = ("arm",),
        domain: int = 0,
        mode: str = "peer",
        joint_names: Optional[Sequence[Sequence[str]]] = None,
        topics: Optional[dict] = None,
        timeout_s: float = 30.0,
        watch_robot_node: bool = True,
    ):
        if mode not in ("peer", "client"):
            raise CtwinError(f'mode {mode!r}: "peer" or "client"')
        self.endpoint = endpoint
        self.namespace = "/" + namespace.strip("/")
        self.arms = list(arms)
        self.domain = int(domain)
        self.timeout_s = float(timeout_s)
        self.joint_names = [list(n) for n in (joint_names or [JOINT_NAMES] * len(self.arms))]
        one = len(self.arms) == 1
        self._arm_prefix = [self.namespace if one else f"{self.namespace}/{a}" for a in self.arms]
        self._truth_topic = [
            f"{self.namespace}/twin/truth_cp" if one else f"{self.namespace}/twin/{a}/truth_cp"
            for a in self.arms
        ]
        cam = f"{self.namespace}/camera"
        self._topics = {
            "left_image": f"{cam}/left/image_raw",
            "right_image": f"{cam}/right/image_raw",
            "left_info": f"{cam}/left/camera_info",
            "right_info": f"{cam}/right/camera_info",
            "region_request": f"{cam}/region_request",
        }
        self._topics.update(topics or {})
        self._cond = threading.Condition()
        self._states = [dict() for _ in self.arms]  # stamp → ψ
        self._markers = [dict() for _ in self.arms]  # stamp → (pose7, cov)
        self._truth = [dict() for _ in self.arms]
        self._cp = [dict() for _ in self.arms]
        self._operating = [None] * len(self.arms)
        self._lenses = [dict(), dict()]  # stamp → {"image": msg, "info": msg}
        self._resets = []
        self._lost: Optional[str] = None
        self._robot_seen = False
        self._stamp: Optional[int] = None
        self._last_frame_stamp: Optional[int] = None
        self._last_frame: Optional[Frame] = None
        # The period last answered (with a frame or without), and the newest period a twin
        # whose camera runs on its own clock said has no frame (``twin/no_frame``).
        self._answered_period: Optional[int] = None
        self._no_frame_at: Optional[int] = None
        self._rates = np.zeros((len(self.arms), 6))
        self._entities = []
        self._routes = {}
        if _FORKED_AFTER_SESSION:
            raise CtwinError(
                "this process was forked after its parent opened a Zenoh session, and Zenoh "
                "cannot run in it: start workers with the 'spawn' or 'forkserver' context "
                "(gymnasium.vector.AsyncVectorEnv(..., context='spawn')), or make the "
                "environments before opening any client in the parent"
            )
        global _SESSION_OPENED
        _SESSION_OPENED = True
        self._session = zenoh.open(self._config(endpoint, mode))
        try:
            self._declare(watch_robot_node)
        except Exception:
            self.close()
            raise

    # --- set-up -------------------------------------------------------------------------

    @staticmethod
    def _config(endpoint: str, mode: str) -> "zenoh.Config":
        conf = {
            "mode": mode,
            "connect": {"endpoints": [endpoint]},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        }
        if mode == "peer":
            conf["listen"] = {"endpoints": ["tcp/127.0.0.1:0"]}
        return zenoh.Config.from_json5(json.dumps(conf))

    def _subscribe(self, topic, ros_type, handle):
        """Route ``topic``'s samples to ``handle`` (see :meth:`_listen`)."""
        self._routes[wire.key_expr(topic, ros_type, self.domain)] = (ros_type, handle)

    def _dispatch(self, sample):
        route = self._routes.get(str(sample.key_expr))
        if route is None:
            return
        ros_type, handle = route
        try:
            msg = wire.decode(sample.payload.to_bytes(), ros_type)
        except Exception:  # a payload that does not decode is dropped, as the Rust side does
            return
        with self._cond:
            handle(msg)
            self._cond.notify_all()

    def _listen(self):
        """One subscriber for every topic under the namespace, so that the robot's samples
        are handled in the order it sent them (zenoh-python runs each subscriber's callbacks
        on a thread of its own): an arm's ``measured_js`` comes after the rest of its state.
        Topics elsewhere (a rig's cameras) get a subscriber each."""
        prefix = f"{self.domain}/{self.namespace.strip('/')}/"
        self._entities.append(self._session.declare_subscriber(prefix + "**", self._dispatch))
        for key in self._routes:
            if not key.startswith(prefix):
                self._entities.append(self._session.declare_subscriber(key, self._dispatch))

    def _declare(self, watch_robot_node):
        zid = str(self._session.zid())
        self._entities.append(
            self._session.liveliness().declare_token(
                wire.liveliness_token(self.domain, zid, 0, 0, "NN", self.namespace, CLIENT_NODE)
            )
        )
        pub = lambda topic, ty: wire.Publisher(  # noqa: E731
            self._session, self.domain, self.namespace, CLIENT_NODE, topic, ty
        )
        self._servo_jv = [pub(f"{p}/servo_jv", wire.JOINT_STATE) for p in self._arm_prefix]
        self._region = pub(self._topics["region_request"], wire.REGION_REQUEST)
        self._reset = pub(f"{self.namespace}/twin/reset", wire.STRING_STAMPED)
        for k, prefix in enumerate(self._arm_prefix):
            self._subscribe(f"{prefix}/measured_js", wire.JOINT_STATE, self._on_state(k))
            self._subscribe(
                f"{prefix}/tracker/marker_pose_covariance",
                wire.POSE_WITH_COVARIANCE_STAMPED,
                self._on_marker(k),
            )
            self._subscribe(self._truth_topic[k], wire.POSE_STAMPED, self._on_pose(self._truth[k]))
            self._subscribe(f"{prefix}/measured_cp", wire.POSE_STAMPED, self._on_pose(self._cp[k]))
            self._subscribe(f"{prefix}/operating_state", wire.OPERATING_STATE, self._on_operating(k))
        for lens, side in enumerate(("left", "right")):
            self._subscribe(self._topics[f"{side}_image"], wire.IMAGE, self._on_lens(lens, "image"))
            self._subscribe(self._topics[f"{side}_info"], wire.CAMERA_INFO, self._on_lens(lens, "info"))
        self._subscribe(f"{self.namespace}/twin/reset_done", wire.STRING_STAMPED, self._on_reset)
        self._subscribe(f"{self.namespace}/twin/no_frame", wire.STRING_STAMPED, self._on_no_frame)
        self._listen()
        if watch_robot_node:
            key = f"@ros2_lv/{self.domain}/*/*/*/NN/%/{wire.mangle(self.namespace)}/{ROBOT_NODE}"
            self._entities.append(
                self._session.liveliness().declare_subscriber(key, self._on_robot_token, history=True)
            )

    # --- what comes in (zenoh's threads; under the condition's lock) ----------------------

    @staticmethod
    def _keep(d: dict, stamp: int, value, depth: int = 8):
        d[stamp] = value
        while len(d) > depth:
            del d[min(d)]

    def _on_state(self, k):
        names = self.joint_names[k]

        def handle(msg):
            stamp = wire.stamp_ns(msg.header)
            if list(msg.name):
                order = {n: i for i, n in enumerate(msg.name)}
                if not all(n in order for n in names):
                    self._lost = f"measured_js of {self.arms[k]} lacks the joints {names}"
                    return
                q = np.array([msg.position[order[n]] for n in names], dtype=float)
            else:
                q = np.asarray(msg.position, dtype=float)[:6]
            self._keep(self._states[k], stamp, q)

        return handle

    def _on_marker(self, k):
        def handle(msg):
            cov = np.asarray(msg.pose.covariance, dtype=float).reshape(6, 6)
            self._keep(self._markers[k], wire.stamp_ns(msg.header), (_pose7(msg.pose.pose), cov))

        return handle

    def _on_pose(self, store):
        return lambda msg: self._keep(store, wire.stamp_ns(msg.header), _pose7(msg.pose))

    def _on_operating(self, k):
        def handle(msg):
            self._operating[k] = msg.state
            if msg.state in ("DISABLED", "FAULT") and self._robot_seen:
                self._lost = f"the robot reports {msg.state}"

        return handle

    def _on_lens(self, lens, part):
        def handle(msg):
            stamp = wire.stamp_ns(msg.header)
            entry = self._lenses[lens].setdefault(stamp, {})
            entry[part] = msg
            while len(self._lenses[lens]) > 4:
                del self._lenses[lens][min(self._lenses[lens])]

        return handle

    def _on_no_frame(self, msg):
        stamp = wire.stamp_ns(msg.header)
        self._no_frame_at = stamp if self._no_frame_at is None else max(self._no_frame_at, stamp)

    def _on_reset(self, msg):
        answer = json.loads(msg.string)
        if "error" not in answer:
            # Everything before the reset is of the old run: forget it before the new
            # period's state arrives (Zenoh keeps a session's order).
            for d in (*self._states, *self._markers, *self._truth, *self._cp, *self._lenses):
                d.clear()
        self._resets.append(answer)

    def _on_robot_token(self, sample):
        with self._cond:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._lost = "the robot's node left (its process ended or its link went silent)"
            else:
                self._robot_seen = True
            self._cond.notify_all()

    # --- waiting ------------------------------------------------------------------------

    def _check_alive(self):
        """Raise when the robot is known to be gone (a subclass adds its process)."""
        if self._lost:
            raise RobotLost(self._lost)

    def _wait(self, ready, what: str, timeout_s: Optional[float] = None):
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        with self._cond:
            while True:
                value = ready()
                if value is not None:
                    return value
                self._check_alive()
                left = deadline - time.monotonic()
                if left <= 0:
                    raise RobotLost(f"no {what} within {self.timeout_s if timeout_s is None else timeout_s:.1f} s")
                self._cond.wait(min(left, 0.05))

    def _common_stamp(self, after: Optional[int]):
        """The newest stamp every arm has a state of, later than ``after``."""
        stamps = None
        for s in self._states:
            keys = {t for t in s if after is None or t > after}
            stamps = keys if stamps is None else stamps & keys
        return max(stamps) if stamps else None

    def wait_for_robot(self, timeout_s: Optional[float] = None) -> "State":
        """Wait for the first state of every arm."""
        self._stamp = self._wait(lambda: self._common_stamp(None), "state of every arm", timeout_s)
        return self.state()

    # --- the API --------------------------------------------------------------------------

    def state(self) -> State:
        """Every arm's state at the current period."""
        if self._stamp is None:
            return self.wait_for_robot()
        t = self._stamp
        with self._cond:
            markers = [m.get(t) for m in self._markers]
            return State(
                stamp_ns=t,
                joints=np.stack([s[t] for s in self._states]),
                marker_poses=[m[0] if m else None for m in markers],
                marker_covariances=[m[1] if m else None for m in markers],
                truth=[d.get(t) for d in self._truth],
                measured_cp=[d.get(t) for d in self._cp],
            )

    def marker_pose(self, arm: int = 0):
        """Arm ``arm``'s wrist marker ``ll_T_wm`` this period and its 6×6 covariance, or
        ``None`` when the robot-side tracker lost it (``ctwin serve --tracker``)."""
        s = self.state()
        pose = s.marker_poses[arm]
        return None if pose is None else (pose, s.marker_covariances[arm])

    def command(self, rates) -> None:
        """Set the joint rates (rad/s, m/s) of every arm (shape ``(arms, 6)``, or ``(6,)`` for
        one arm) that the next :meth:`step` sends."""
        r = np.asarray(rates, dtype=float)
        if r.shape == (6,) and len(self.arms) == 1:
            r = r[None, :]
        if r.shape != (len(self.arms), 6):
            raise CtwinError(f"rates of shape {r.shape}: ({len(self.arms)}, 6) wanted")
        if not np.all(np.isfinite(r)):
            raise CtwinError("rates must be finite")
        self._rates = r.copy()

    def step(self) -> State:
        """Send the rates for this period and wait for the next period's state."""
        if self._stamp is None:
            self.wait_for_robot()
        self._check_alive()
        now = self._stamp
        for k, pub in enumerate(self._servo_jv):
            pub.put(
                wire.T[wire.JOINT_STATE](
                    header=wire.header(now, "tc"),
                    name=list(self.joint_names[k]),
                    position=np.array([], dtype=np.float64),
                    velocity=self._rates[k].astype(np.float64),
                    effort=np.array([], dtype=np.float64),
                )
            )
        self._stamp = self._wait(lambda: self._common_stamp(now), "state of the next period")
        return self.state()

    def frame(self, regions=None) -> Optional[Frame]:
        """This period's stereo frame: whole frames, or per lens the rectangles
        ``[(x, y, w, h), …]`` of ``regions = (left, right)`` (their bounding box comes back).

        The robot renders one frame a period: asked again in the same period, this returns
        the frame it sent first, whatever the regions. A twin whose camera runs on its own
        clock (a scenario's ``[camera] rate_hz``) has a frame only in the periods one
        arrives, stamped at its mid-exposure, some periods back: in the others this is
        ``None``."""
        if self._stamp is None:
            self.wait_for_robot()
        now = self._stamp
        if self._answered_period == now:
            return self._last_frame
        roi = lambda x, y, w, h: wire.T["sensor_msgs/msg/RegionOfInterest"](  # noqa: E731
            x_offset=int(x), y_offset=int(y), height=int(h), width=int(w), do_rectify=False
        )
        left, right = regions or ((), ())
        first = self._last_frame_stamp is None
        with self._cond:
            # What came before the request (a whole frame the robot sent while nobody
            # asked) is no answer to it.
            for lens in self._lenses:
                lens.clear()
        self._region.put(
            wire.T[wire.REGION_REQUEST](
                header=wire.header(0 if first else self._last_frame_stamp),
                first=first,
                left=[roi(*r) for r in left],
                right=[roi(*r) for r in right],
            )
        )

        last = self._last_frame_stamp

        def complete():
            lefts = [
                t
                for t, e in self._lenses[0].items()
                if len(e) == 2 and t <= now and (last is None or t > last)
            ]
            if lefts:
                tl = max(lefts)
                rights = [t for t, e in self._lenses[1].items() if t >= tl and len(e) == 2]
                if rights:
                    return tl, min(rights)
            if self._no_frame_at is not None and self._no_frame_at >= now:
                return "none"
            return None

        answer = self._wait(complete, "stereo frame")
        self._answered_period = now
        if answer == "none":
            self._last_frame = None
            return None
        tl, tr = answer
        self._last_frame_stamp = tl
        with self._cond:
            lenses = [self._lenses[0][tl], self._lenses[1][tr]]
        out = []
        for entry, t in zip(lenses, (tl, tr)):
            info = entry["info"]
            out.append(
                Lens(
                    image=image_array(entry["image"]),
                    offset=(int(info.roi.x_offset), int(info.roi.y_offset)),
                    info=info,
                    stamp_ns=t,
                )
            )
        self._last_frame = Frame(*out)
        return self._last_frame

    def reset(self, seed: Optional[int] = None, load_kg: Optional[float] = None, with_targets: bool = False) -> dict:
        """Back to the scenario's start (twin only), with ``seed`` and every arm's tip load
        ``load_kg`` when given. Returns the twin's answer (``docs/python.md``: seed, dt, each
        arm's registration, geometry, limits and, with ``with_targets``, its path)."""
        request = {"with_targets": bool(with_targets)}
        if seed is not None:
            request["seed"] = int(seed)
        if load_kg is not None:
            request["load_kg"] = float(load_kg)
        with self._cond:
            self._resets.clear()
        self._reset.put(wire.T[wire.STRING_STAMPED](header=wire.header(0), string=json.dumps(request)))
        answer = self._wait(lambda: self._resets[0] if self._resets else None, "answer to the reset")
        if "error" in answer:
            raise CtwinError(f"reset refused: {answer['error']}")
        self._last_frame_stamp = None
        self._answered_period = None
        self._no_frame_at = None
        self._rates[:] = 0.0
        start = int(answer["stamp_ns"])
        self._stamp = self._wait(
            lambda: start if all(start in s for s in self._states) else None, "state after the reset"
        )
        return answer

    def close(self) -> None:
        """Undeclare everything and close the session."""
        for e in getattr(self, "_servo_jv", []) + [getattr(self, "_region", None), getattr(self, "_reset", None)]:
            if e is not None:
                e.undeclare()
        for e in self._entities:
            try:
                e.undeclare()
            except Exception:
                pass
        self._entities = []
        session, self._session = getattr(self, "_session", None), None
        if session is not None:
            try:
                session.close()
            except Exception:
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
