"""Gymnasium environments over a served twin (``ctwin serve --tracker``, lock-step).

Each environment owns one :class:`ctwin.Twin` (its own ``ctwin serve`` process on its own
loopback port), started at its first ``reset`` and stopped by :meth:`close` (and when the
process ends); making an environment reads the scenario with ``ctwin serve --describe`` and
opens no session, so that ``gymnasium.vector.AsyncVectorEnv`` may fork its workers after
the parent made its template environment. One ``step`` is one period of the scenario
(1/60 s).

Spaces (SI; poses ``[x, y, z, qx, qy, qz, qw]``):

- observation, a ``Dict``:
  ``joints`` ψ = [φ, d, θ1, δ1, θ2, δ2] (rad, m; within the joint limits);
  ``marker_pose`` the wrist marker ``ll_T_wm`` from the robot-side tracker (zeros and the
  identity quaternion when not tracked); ``marker_valid`` 1 when tracked this period;
  ``goal_pose`` the goal ``tc_T_tip`` in the trocar frame.
- action: joint rates (rad/s, m/s) within the controller's limits (90°/s for φ and θ,
  20 mm/s feed, 360°/s for δ), clipped to them.
- reward: ``−(ε_P / 1 mm + ε_R / 10°)`` each step, from the twin's true tip against the goal.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import kinematics as kin
from ..client import CtwinError
from ..twin import Twin, describe

#: The scenario the environments serve unless told otherwise: the paper's cube path with a
#: 120 g tip load (a copy of ``scenarios/scenarios/cube-120g-closed.toml``).
DEFAULT_SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "cube-120g-closed.toml"

#: Reward weights: 1 per mm of position error, 1 per 10° of orientation error.
POSITION_SCALE_MM = 1.0
ORIENTATION_SCALE_DEG = 10.0


def reward_of(position_error_m: float, orientation_error_rad: float) -> float:
    """``−(ε_P / 1 mm + ε_R / 10°)``."""
    return -(
        position_error_m * 1e3 / POSITION_SCALE_MM
        + np.degrees(orientation_error_rad) / ORIENTATION_SCALE_DEG
    )


class CtwinEnv(gym.Env):
    """The common part: the twin, the spaces, the observation; a task sets the goal."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 60}

    def __init__(
        self,
        scenario=None,
        render_mode: Optional[str] = None,
        max_episode_steps: int = 300,
        ctwin: Optional[str] = None,
        fast: bool = True,
        log=None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise CtwinError(f"render_mode {render_mode!r}: only 'rgb_array'")
        self.render_mode = render_mode
        self.max_episode_steps = int(max_episode_steps)
        self.scenario = scenario or DEFAULT_SCENARIO
        self._twin_args = dict(fast=fast, tracker=True, ctwin=ctwin, log=log)
        self.twin: Optional[Twin] = None
        self.info = describe(self.scenario, fast=fast, ctwin=ctwin)
        if len(self.info["arms"]) != 1:
            raise CtwinError("the environments drive one arm; this scenario has several")
        arm = self.info["arms"][0]
        self.arm = arm
        self.dt = float(self.info["dt"])
        self.metadata = dict(self.metadata, render_fps=round(1.0 / self.dt))
        lo = np.array([b[0] if b[0] is not None else -np.inf for b in arm["joint_bounds"]])
        hi = np.array([b[1] if b[1] is not None else np.inf for b in arm["joint_bounds"]])
        pose = spaces.Box(-np.inf, np.inf, shape=(7,), dtype=np.float64)
        self.observation_space = spaces.Dict(
            {
                "joints": spaces.Box(lo, hi, dtype=np.float64),
                "marker_pose": pose,
                "marker_valid": spaces.Discrete(2),
                "goal_pose": pose,
            }
        )
        rate = np.asarray(arm["max_rate"], dtype=np.float64)
        self.action_space = spaces.Box(-rate, rate, dtype=np.float64)
        self._steps = 0
        self._goal = np.eye(4)
        self._state = None

    # A task's part -----------------------------------------------------------------------

    def _start(self, rng: np.random.Generator) -> None:
        """Reset the twin for a new episode and set the goal."""
        raise NotImplementedError

    def _goal_now(self) -> np.ndarray:
        return self._goal

    def _terminated(self, position_error: float, orientation_error: float) -> bool:
        return False

    # gymnasium's API -------------------------------------------------------------------

    def _observation(self) -> dict:
        s = self._state
        pose = s.marker_poses[0]
        valid = pose is not None
        return {
            "joints": s.joints[0].astype(np.float64),
            "marker_pose": np.asarray(pose, dtype=np.float64) if valid else np.array([0, 0, 0, 0, 0, 0, 1.0]),
            "marker_valid": int(valid),
            "goal_pose": kin.pose7(self._goal_now()),
        }

    def _errors(self):
        truth = self._state.truth[0]
        if truth is None:
            raise CtwinError("the twin sent no truth for this period")
        return kin.pose_error(self._goal_now(), kin.pose_matrix(truth))

    def _info(self, ep, er) -> dict:
        return {
            "position_error_mm": ep * 1e3,
            "orientation_error_deg": float(np.degrees(er)),
            "time_s": self._state.time_s,
        }

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if self.twin is None:
            self.twin = Twin(self.scenario, **self._twin_args)
        self._steps = 0
        self._start(self.np_random)
        self._state = self.twin.state()
        ep, er = self._errors()
        return self._observation(), self._info(ep, er)

    def step(self, action):
        if self._state is None:
            raise CtwinError("call reset() before step()")
        rates = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        self.twin.command(rates)
        self._state = self.twin.step()
        self._steps += 1
        ep, er = self._errors()
        terminated = self._terminated(ep, er)
        truncated = not terminated and self._steps >= self.max_episode_steps
        return self._observation(), reward_of(ep, er), terminated, truncated, self._info(ep, er)

    @property
    def server_pid(self) -> Optional[int]:
        """The process id of this environment's ``ctwin serve`` (for supervision)."""
        p = self.twin.process if self.twin is not None else None
        return None if p is None else p.pid

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self.twin is None:
            raise CtwinError("call reset() before render()")
        grey = self.twin.frame().left.image
        return np.repeat(grey[:, :, None], 3, axis=2)

    def close(self):
        twin = getattr(self, "twin", None)
        if twin is not None:
            twin.close()
            self.twin = None
        super().close()


class ReachPoseEnv(CtwinEnv):
    """``ctwin/ReachPose-v0``: reach a goal pose sampled near the start under a random tip load.

    Each reset draws from the episode's seed the twin's seed, a tip load of 0–150 g and a goal
    ``tc_T_tip``: the start pose moved 3–10 mm in a uniformly random direction and turned by
    0–10° about a random axis. Terminated when ε_P ≤ 0.5 mm and ε_R ≤ 1°; truncated after
    ``max_episode_steps`` (300, 5 s).
    """

    MAX_LOAD_KG = 0.15
    SUCCESS_POSITION_M = 0.5e-3
    SUCCESS_ANGLE_RAD = np.radians(1.0)

    def _start(self, rng):
        seed = int(rng.integers(0, 2**31 - 1))
        self.load_kg = float(rng.uniform(0.0, self.MAX_LOAD_KG))
        self.twin.reset(seed=seed, load_kg=self.load_kg)
        start = kin.pose_matrix(self.twin.state().truth[0])
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        goal = start.copy()
        goal[:3, 3] += direction * rng.uniform(3e-3, 10e-3)
        goal[:3, :3] = kin.exp_so3(axis * np.radians(rng.uniform(0.0, 10.0))) @ start[:3, :3]
        self._goal = goal

    def _terminated(self, ep, er):
        return ep <= self.SUCCESS_POSITION_M and er <= self.SUCCESS_ANGLE_RAD

    def _info(self, ep, er):
        return dict(super()._info(ep, er), load_kg=self.load_kg)


class FollowCubeEnv(CtwinEnv):
    """``ctwin/FollowCube-v0``: follow the paper's cube path (Table I) under its 120 g load.

    The goal is the path's target of the current period (it moves at 5 mm/s). Each reset
    draws the twin's seed from the episode's seed. Terminated when the tip is more than 20 mm
    off the path; truncated at the path's end (1691 periods in the fast variant).
    """

    LOST_M = 20e-3

    def __init__(self, *args, max_episode_steps: Optional[int] = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.targets = [kin.pose_matrix(t) for t in self.info["arms"][0]["targets"]]
        self.max_episode_steps = int(max_episode_steps or len(self.targets))

    def _start(self, rng):
        self.twin.reset(seed=int(rng.integers(0, 2**31 - 1)))

    def _goal_now(self):
        return self.targets[min(self._steps, len(self.targets) - 1)]

    def _terminated(self, ep, er):
        return ep > self.LOST_M
