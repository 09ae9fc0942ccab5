"""Gymnasium environments over a served twin: ``ctwin/ReachPose-v0`` and
``ctwin/FollowCube-v0`` (see :mod:`ctwin.gym.envs` for spaces, reward and termination).
Importing this module registers them; ``gymnasium.make("ctwin.gym:ctwin/ReachPose-v0")``
imports it itself (gymnasium 1.x loads no plugins), which a spawned worker needs."""

import gymnasium

from .envs import CtwinEnv, FollowCubeEnv, ReachPoseEnv, reward_of

ENV_IDS = ("ctwin/ReachPose-v0", "ctwin/FollowCube-v0")


def register_envs() -> None:
    """Register the environments (idempotent)."""
    for env_id, entry in zip(ENV_IDS, ("ctwin.gym.envs:ReachPoseEnv", "ctwin.gym.envs:FollowCubeEnv")):
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry)


register_envs()

__all__ = ["CtwinEnv", "ENV_IDS", "FollowCubeEnv", "ReachPoseEnv", "register_envs", "reward_of"]
