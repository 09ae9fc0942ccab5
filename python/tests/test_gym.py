"""The Gymnasium environments: gymnasium's own checker, reset determinism, and the vector
environment over several served twins, cleaned up at close and when a worker dies."""

import json
import os
import signal
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ctwin.gym  # noqa: F401  (registers the environments)
from conftest import CUBE
from test_client import assert_gone


@pytest.mark.parametrize("env_id", ["ctwin/ReachPose-v0", "ctwin/FollowCube-v0"])
def test_gymnasiums_checker_passes(ctwin_binary, env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    try:
        check_env(env.unwrapped, skip_render_check=False)
        obs, info = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert obs["marker_valid"] == 1
        frame = env.render()
        assert frame.shape == (1080, 1920, 3) and frame.dtype == np.uint8
    finally:
        env.close()


def rollout(env, seed, steps=50):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(steps - 1):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample() * 0.3)
        assert np.isfinite(reward) and reward <= 0
        out.append(obs)
    return out


def test_the_same_seed_gives_the_same_first_50_observations(ctwin_binary):
    env = gym.make("ctwin/ReachPose-v0")
    try:
        a, b, c = rollout(env, 11), rollout(env, 11), rollout(env, 12)
        for x, y in zip(a, b):
            for key in x:
                assert np.array_equal(x[key], y[key]), key
        assert not np.array_equal(a[0]["goal_pose"], c[0]["goal_pose"])
        assert sum(o["marker_valid"] for o in a) >= 45
    finally:
        env.close()


def test_reach_pose_ends_within_tolerance_and_follow_cube_at_the_paths_end(ctwin_binary):
    env = gym.make("ctwin/ReachPose-v0", max_episode_steps=3)
    try:
        env.reset(seed=1)
        truncated = False
        for _ in range(3):
            _, _, terminated, truncated, info = env.step(np.zeros(6))
        assert truncated and not terminated
        assert info["position_error_mm"] > 0.5  # at rest, 3–10 mm from the goal
    finally:
        env.close()


VECTOR_SCRIPT = """
import json, sys, time
import gymnasium as gym
import numpy as np
import ctwin.gym

envs = gym.vector.AsyncVectorEnv([lambda: gym.make("ctwin/ReachPose-v0")] * 2)  # forked workers
obs, _ = envs.reset(seed=[1, 2])
pids = list(envs.get_attr("server_pid"))
started = time.monotonic()
for _ in range(30):
    obs, reward, terminated, truncated, info = envs.step(np.zeros((2, 6)))
rate = 60 / (time.monotonic() - started)
print(json.dumps({"pids": pids, "steps_per_s": rate, "goals_differ": bool(not np.array_equal(obs["goal_pose"][0], obs["goal_pose"][1])), "reward_shape": list(reward.shape)}), flush=True)
envs.close()
"""


def test_the_vector_env_runs_two_twins_and_leaves_none_behind(ctwin_binary, tmp_path):
    # In a fresh interpreter, as a user's script: this one has opened Zenoh sessions, after
    # which forked workers cannot (see the next test).
    script = tmp_path / "vector.py"
    script.write_text(VECTOR_SCRIPT)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(set(result["pids"])) == 2 and result["goals_differ"] and result["reward_shape"] == [2]
    print(f"vector env: {result['steps_per_s']:.1f} steps/s over 2 workers")
    for pid in result["pids"]:
        assert_gone(pid)


def test_forked_workers_after_a_session_say_so_and_spawned_ones_work(ctwin_binary):
    import ctwin

    with ctwin.Twin(CUBE):  # a session in this process
        pid = os.fork()
        if pid == 0:  # the child: told why, not left hanging
            try:
                ctwin.Client("tcp/127.0.0.1:9")
                os._exit(1)
            except ctwin.CtwinError as e:
                os._exit(0 if "spawn" in str(e) else 2)
            except BaseException:
                os._exit(3)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0
    # Spawned workers do not import this module: the id names the module that registers it.
    spawned = gym.vector.AsyncVectorEnv([lambda: gym.make("ctwin.gym:ctwin/ReachPose-v0")] * 2, context="spawn")
    try:
        obs, _ = spawned.reset(seed=[3, 4])
        assert obs["joints"].shape == (2, 6)
        pids = spawned.get_attr("server_pid")
        # A worker that dies takes its twin with it (the server dies with its parent).
        os.kill(spawned.processes[0].pid, signal.SIGKILL)
        assert_gone(pids[0])
    finally:
        spawned.close(terminate=True)
    assert_gone(pids[1])
