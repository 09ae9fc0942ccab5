"""``ctwin.Twin``: a served twin on a free loopback port, started and stopped with its
context; and ``ctwin.Robot``: the same client for a robot that already runs."""

from __future__ import annotations

import atexit
import ctypes
import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import tomllib
import weakref
from pathlib import Path
from typing import Optional

from .client import Client, CtwinError, JOINT_NAMES, ServerExited

_LIVE = weakref.WeakSet()


def find_ctwin(explicit: Optional[str] = None) -> str:
    """The ``ctwin`` binary: ``explicit``, else ``$CTWIN``, else ``ctwin`` on ``PATH``."""
    for candidate in (explicit, os.environ.get("CTWIN")):
        if candidate:
            path = Path(candidate)
            if path.is_file() and os.access(path, os.X_OK):
                return str(path)
            raise CtwinError(f"ctwin binary {candidate!r} (from {'CTWIN' if candidate != explicit else 'the argument'}) is not an executable file")
    found = shutil.which("ctwin")
    if not found:
        raise CtwinError(
            "no ctwin binary: put it on PATH or set CTWIN (cargo build --release; target/release/ctwin)"
        )
    return found


def free_port() -> int:
    """A TCP port on loopback that nothing listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _die_with_parent():
    """In the child: SIGTERM when the parent dies (a crashed worker leaves no server), and
    SIGINT and SIGTERM at their defaults, whatever this process inherited (a job started in
    the background by a shell ignores SIGINT, and so would its children)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def _arm_names(scenario: str, ctwin: str) -> list:
    """The arms of a scenario as ``ctwin serve --topics`` lays them out."""
    out = subprocess.run(
        [ctwin, "serve", "--scenario", scenario, "--topics"], capture_output=True, text=True, timeout=60
    )
    if out.returncode != 0:
        raise CtwinError(f"ctwin serve --scenario {scenario}: {out.stderr.strip()}")
    names = []
    for line in out.stdout.splitlines():
        topic = line.split("\t")[0]
        if topic.endswith("/servo_jv"):
            parts = topic.strip("/").split("/")
            names.append(parts[-2] if len(parts) > 2 else "arm")
    return names


def describe(scenario, fast: bool = True, ctwin: Optional[str] = None) -> dict:
    """What a served twin of ``scenario`` would answer to a reset (``ctwin serve --describe``):
    period, each arm's registration, geometry, limits and path; no server, no session."""
    binary = find_ctwin(ctwin)
    cmd = [binary, "serve", "--scenario", str(scenario), "--describe"] + (["--fast"] if fast else [])
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if out.returncode != 0:
        raise CtwinError(f"ctwin serve --scenario {scenario}: {out.stderr.strip()}")
    return json.loads(out.stdout)


class Twin(Client):
    """A twin of ``scenario`` served by ``ctwin serve`` on a free loopback port.

    ``fast`` serves the scenario's CI-sized variant (as ``ctwin run --fast``); ``tracker``
    runs ctwin's tracker on the robot side (``--tracker``), so :meth:`marker_pose` has a
    pose each period. The server's output goes to ``log`` (a path; a temporary file by
    default, whose tail any error quotes). Use it as a context manager: the server stops at
    exit, also on an error or Ctrl-C, and when this Python process dies.
    """

    def __init__(
        self,
        scenario,
        seed: Optional[int] = None,
        fast: bool = True,
        tracker: bool = True,
        ctwin: Optional[str] = None,
        namespace: str = "ctwin",
        startup_timeout_s: float = 120.0,
        timeout_s: float = 30.0,
        log=None,
    ):
        self.scenario = str(Path(scenario).resolve())
        if not Path(self.scenario).is_file():
            raise CtwinError(f"no scenario file {scenario}")
        self.binary = find_ctwin(ctwin)
        arms = _arm_names(self.scenario, self.binary)
        self.process = None
        self._log_path = Path(log) if log else Path(tempfile.mkstemp(prefix="ctwin-serve-", suffix=".log")[1])
        for attempt in range(3):
            port = free_port()
            self.endpoint = f"tcp/127.0.0.1:{port}"
            cmd = [self.binary, "serve", "--scenario", self.scenario, "--listen", self.endpoint, "--namespace", namespace]
            if fast:
                cmd.append("--fast")
            if tracker:
                cmd.append("--tracker")
            if seed is not None:
                cmd += ["--seed", str(int(seed))]
            self._log = open(self._log_path, "ab")
            self.process = subprocess.Popen(
                cmd, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent
            )
            _LIVE.add(self)
            try:
                super().__init__(self.endpoint, namespace=namespace, arms=arms, timeout_s=timeout_s)
                self.wait_for_robot(timeout_s=startup_timeout_s)
                self.info = self.reset(seed=seed, with_targets=True)
                return
            except ServerExited:
                # Another process took the port between choosing and binding it: try another.
                if "Address already in use" in self.log_tail() and attempt < 2:
                    self.close()
                    continue
                self.close()
                raise
            except BaseException:
                self.close()
                raise

    def log_tail(self, lines: int = 15) -> str:
        """The last lines the server wrote."""
        try:
            return "\n".join(self._log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def _check_alive(self):
        if self.process is not None and self.process.poll() is not None:
            raise ServerExited(
                f"ctwin serve exited with status {self.process.returncode}; its last output:\n{self.log_tail()}"
            )
        super()._check_alive()

    def _stop_process(self):
        p, self.process = self.process, None
        if p is not None and p.poll() is None:
            # SIGTERM, which `ctwin serve` handles as Ctrl-C (DISABLED, then exit 0), and which
            # no shell's job control leaves ignored.
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log = getattr(self, "_log", None)
        if log is not None:
            log.close()

    def close(self) -> None:
        """Close the session and stop the server (idempotent)."""
        if getattr(self, "_session", None) is not None:
            super().close()
        self._stop_process()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


@atexit.register
def _stop_all():
    for twin in list(_LIVE):
        try:
            twin.close()
        except Exception:
            pass


class Robot(Client):
    """The client for a robot that already runs at ``endpoint``: a served twin
    (``ctwin serve``), or a rig, through its router, described by a robot-connection file
    (``robot_config``, ``docs/robot.md``: ``[transport]`` mode and domain, ``[arm]``/``[[arm]]``
    namespace and joint names, ``[camera]`` topics). Without a file: ctwin's own layout
    (namespace ``ctwin``, one arm)."""

    #: Keys of a robot-connection file this client reads; the others are the Rust side's
    #: (TLS, CRTK enable, servo_jp) and are refused here by name rather than ignored.
    _READ = {
        "transport": {"mode", "domain", "lost_after_ms"},
        "arm": {"name", "namespace", "joint_names", "state_rate_hz"},
        "camera": {"left_image", "right_image", "left_info", "right_info", "lock_step", "encoding", "sync_slop_ms", "calibration", "rate_hz", "lens_offset_ms"},
        "robot": {"allow"},
    }

    def __init__(self, endpoint: str, robot_config=None, namespace: str = "ctwin", arms=("arm",), timeout_s: float = 30.0):
        kwargs = dict(namespace=namespace, arms=list(arms), timeout_s=timeout_s)
        if robot_config is not None:
            kwargs.update(self._read_config(Path(robot_config), timeout_s))
        super().__init__(endpoint, **kwargs)
        self.wait_for_robot()

    @classmethod
    def _read_config(cls, path: Path, timeout_s: float) -> dict:
        try:
            cfg = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as e:
            raise CtwinError(f"{path}: {e}") from e
        for table, keys in cls._READ.items():
            entries = cfg.get(table, {})
            for entry in entries if isinstance(entries, list) else [entries]:
                extra = set(entry) - keys
                if extra:
                    raise CtwinError(f"{path}: [{table}] {sorted(extra)} not supported by the Python client")
        if set(cfg) - set(cls._READ):
            raise CtwinError(f"{path}: unknown tables {sorted(set(cfg) - set(cls._READ))}")
        transport = cfg.get("transport", {})
        camera = cfg.get("camera", {})
        if camera.get("lock_step", True) is not True:
            raise CtwinError(f"{path}: the Python client steps in lock-step only (camera.lock_step = false)")
        if any(str(camera.get(k, "")).endswith("/compressed") for k in ("left_image", "right_image")):
            raise CtwinError(f"{path}: compressed image topics are not read by the Python client")
        arm = cfg.get("arm", {})
        arms = arm if isinstance(arm, list) else [arm]
        if isinstance(arm, list):
            names = [a["name"] for a in arms]
            namespace = arms[0].get("namespace", "/ctwin/" + names[0]).rsplit("/", 1)[0]
        else:
            names = ["arm"]
            namespace = arm.get("namespace", "/ctwin")
        out = {
            "namespace": namespace,
            "arms": names,
            "domain": int(transport.get("domain", 0)),
            "mode": transport.get("mode", "peer"),
            "joint_names": [a.get("joint_names", list(JOINT_NAMES)) for a in arms],
            "topics": {k: camera[k] for k in ("left_image", "right_image", "left_info", "right_info") if k in camera},
            "timeout_s": transport.get("lost_after_ms", timeout_s * 1e3) / 1e3 if "lost_after_ms" in transport else timeout_s,
            "watch_robot_node": False,
        }
        return out
