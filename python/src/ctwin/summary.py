"""``summary.json`` of a ``ctwin run``, read with typed accessors.

The file is written by ctwin's ``RunSummary`` (the Rust crate ``ctwin-scenarios``, module
``summary``), which documents every field. This module reads the same JSON into frozen
dataclasses: a field the Rust side renames fails here at read time with its name, not deep
inside a script as a ``KeyError``. Units are in the field names (``_mm``, ``_deg``, ``_s``,
``_hz``, ``_g``). Parts a run may lack (``robot``, ``suture``, ``faults``, the single-arm
top level) are ``None``; everything is also kept whole in ``raw``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: The ``summary.json`` version this client reads (ctwin's ``SUMMARY_VERSION``).
SUMMARY_VERSION = 1


class SummaryError(ValueError):
    """A ``summary.json`` that is not this version's, or lacks a field."""


def _get(d: dict, key: str, where: str) -> Any:
    try:
        return d[key]
    except (KeyError, TypeError):
        raise SummaryError(f"{where}: no field {key!r}") from None


def _figure(d: dict, key: str, where: str) -> float:
    """A figure over no samples is ``null`` in the file (JSON has no NaN): NaN here."""
    v = _get(d, key, where)
    return float("nan") if v is None else float(v)


@dataclass(frozen=True)
class Stats:
    """A mean, spread and largest value."""

    mean: float
    std: float
    max: float

    @classmethod
    def _read(cls, d: dict, where: str) -> Stats:
        return cls(*(_figure(d, k, where) for k in ("mean", "std", "max")))


@dataclass(frozen=True)
class SettledStats:
    """A following error's mean, spread, 99th percentile and largest value."""

    mean: float
    std: float
    p99: float
    max: float

    @classmethod
    def _read(cls, d: dict, where: str) -> SettledStats:
        return cls(*(_figure(d, k, where) for k in ("mean", "std", "p99", "max")))


@dataclass(frozen=True)
class ModeCounts:
    """Frames by the controller's mode, switches and refused measurements."""

    closed_loop_frames: int
    predicted_frames: int
    open_loop_frames: int
    switches: int
    rejected_measurements: int

    @classmethod
    def _read(cls, d: dict, where: str) -> ModeCounts:
        names = ("closed_loop_frames", "predicted_frames", "open_loop_frames", "switches",
                 "rejected_measurements")
        return cls(*(int(_get(d, k, where)) for k in names))


@dataclass(frozen=True)
class Arm:
    """One arm's figures (``arms[k]``)."""

    name: str
    law: str
    closed_loop: bool
    load_g: float
    marker_id: int
    #: ε_P (mm) and ε_R (°) after the settling hold.
    position_mm: SettledStats
    orientation_deg: SettledStats
    #: The tracker against the truth.
    vision_position_mm: Stats
    vision_orientation_deg: Stats
    frames_with_vision: int
    frames_without_marker: int
    modes: ModeCounts
    converged: bool

    @classmethod
    def _read(cls, d: dict, where: str) -> Arm:
        fe = _get(d, "following_error", where)
        ve = _get(d, "vision_error", where)
        w = f"{where}.following_error"
        v = f"{where}.vision_error"
        return cls(
            name=str(_get(d, "name", where)),
            law=str(_get(d, "law", where)),
            closed_loop=bool(_get(d, "closed_loop", where)),
            load_g=_figure(d, "load_g", where),
            marker_id=int(_get(d, "marker_id", where)),
            position_mm=SettledStats._read(_get(fe, "position_mm", w), w + ".position_mm"),
            orientation_deg=SettledStats._read(
                _get(fe, "orientation_deg", w), w + ".orientation_deg"
            ),
            vision_position_mm=Stats._read(_get(ve, "position_mm", v), v + ".position_mm"),
            vision_orientation_deg=Stats._read(
                _get(ve, "orientation_deg", v), v + ".orientation_deg"
            ),
            frames_with_vision=int(_get(ve, "frames_with_vision", v)),
            frames_without_marker=int(
                _get(_get(d, "tracker_losses", where), "frames", where + ".tracker_losses")
            ),
            modes=ModeCounts._read(_get(d, "modes", where), where + ".modes"),
            converged=bool(
                _get(_get(d, "convergence", where), "converged", where + ".convergence")
            ),
        )


@dataclass(frozen=True)
class Robot:
    """The transport's figures, on a robot (``robot``)."""

    endpoint: str
    namespace: str
    truth_source: str
    frames: int
    frames_dropped: int
    frames_refused: int
    free_running: bool
    frame_bytes_per_frame: float
    lost: str | None

    @classmethod
    def _read(cls, d: dict, where: str) -> Robot:
        return cls(
            endpoint=str(_get(d, "endpoint", where)),
            namespace=str(_get(d, "namespace", where)),
            truth_source=str(_get(d, "truth_source", where)),
            frames=int(_get(d, "frames", where)),
            frames_dropped=int(_get(d, "frames_dropped", where)),
            frames_refused=int(_get(d, "frames_refused", where)),
            free_running=bool(_get(d, "free_running", where)),
            frame_bytes_per_frame=_figure(d, "frame_bytes_per_frame", where),
            lost=_get(d, "lost", where),
        )


@dataclass(frozen=True)
class Suture:
    """A suture's figures (``suture``); the distances are ``None`` where they do not exist."""

    success: bool
    reason: str | None
    entry_error_mm: float | None
    exit_error_mm: float | None
    tissue_tear_mm: float
    completion_s: float | None
    drops: int

    @classmethod
    def _read(cls, d: dict, where: str) -> Suture:
        return cls(
            success=bool(_get(d, "success", where)),
            reason=_get(d, "reason", where),
            entry_error_mm=_get(d, "entry_error_mm", where),
            exit_error_mm=_get(d, "exit_error_mm", where),
            tissue_tear_mm=_figure(d, "tissue_tear_mm", where),
            completion_s=_get(d, "completion_s", where),
            drops=int(_get(d, "drops", where)),
        )


@dataclass(frozen=True)
class CameraTiming:
    """The camera's clock as the controller measured it (``camera_timing``; ``None`` before
    two frames came)."""

    rate_hz: float
    latency_ms: float
    latency_jitter_ms: float


@dataclass(frozen=True)
class RunSummary:
    """One run's ``summary.json``."""

    version: int
    scenario: str
    law: str | None
    frames: int
    frame_rate_hz: float
    converged: bool
    frames_per_wall_second: float
    arms: tuple[Arm, ...]
    robot: Robot | None
    suture: Suture | None
    camera_timing: CameraTiming | None
    #: The whole file, for the fields this client does not type.
    raw: dict = field(repr=False, compare=False)

    @classmethod
    def from_dict(cls, d: dict, where: str = "summary.json") -> RunSummary:
        version = d.get("version", 0) if isinstance(d, dict) else 0
        if version != SUMMARY_VERSION:
            raise SummaryError(
                f"{where}: summary version {version}, this client reads version "
                f"{SUMMARY_VERSION}"
            )
        robot, suture, timing = d.get("robot"), d.get("suture"), _get(d, "camera_timing", where)
        return cls(
            version=version,
            scenario=str(_get(d, "scenario", where)),
            law=_get(d, "law", where),
            frames=int(_get(d, "frames", where)),
            frame_rate_hz=_figure(d, "frame_rate_hz", where),
            converged=bool(_get(d, "converged", where)),
            frames_per_wall_second=_figure(d, "frames_per_wall_second", where),
            arms=tuple(
                Arm._read(a, f"{where}: arms[{k}]")
                for k, a in enumerate(_get(d, "arms", where))
            ),
            robot=None if robot is None else Robot._read(robot, f"{where}: robot"),
            suture=None if suture is None else Suture._read(suture, f"{where}: suture"),
            camera_timing=None
            if timing is None
            else CameraTiming(
                *(_figure(timing, k, f"{where}: camera_timing")
                  for k in ("rate_hz", "latency_ms", "latency_jitter_ms"))
            ),
            raw=d,
        )

    @classmethod
    def read(cls, path: str | Path) -> RunSummary:
        """Read a run's ``summary.json`` (or the folder holding it)."""
        path = Path(path)
        if path.is_dir():
            path = path / "summary.json"
        return cls.from_dict(json.loads(path.read_text()), str(path))
