#!/usr/bin/env python3
"""A random policy on ``ctwin/ReachPose-v0``, with the left endoscope view saved as a GIF.

    CTWIN=target/release/ctwin python python/examples/random_reach_video.py --out reach.gif

Each recorded frame is the whole left view, shrunk by ``--shrink`` (4: 480×270).
"""

import argparse
import time

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np

import ctwin.gym  # noqa: F401  (registers the environments)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="reach.gif")
    parser.add_argument("--steps", type=int, default=120)
    parser.add_argument("--every", type=int, default=4, help="record every n-th step")
    parser.add_argument("--shrink", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    env = gym.make("ctwin/ReachPose-v0", render_mode="rgb_array")
    frames, total = [], 0.0
    try:
        obs, info = env.reset(seed=args.seed)
        env.action_space.seed(args.seed)
        print(f"goal {np.round(obs['goal_pose'][:3] * 1e3, 2)} mm, load {info['load_kg'] * 1e3:.0f} g")
        started = time.monotonic()
        for k in range(args.steps):
            obs, reward, terminated, truncated, info = env.step(0.3 * env.action_space.sample())
            total += reward
            if k % args.every == 0:
                frames.append(env.render()[:: args.shrink, :: args.shrink])
            if terminated or truncated:
                break
        elapsed = time.monotonic() - started
    finally:
        env.close()
    imageio.mimsave(args.out, frames, duration=args.every / 60, loop=0)
    print(
        f"{k + 1} steps in {elapsed:.1f} s (with {len(frames)} whole frames rendered), return {total:.1f}, "
        f"final ε_P {info['position_error_mm']:.2f} mm, ε_R {info['orientation_error_deg']:.2f}°; "
        f"{len(frames)} frames → {args.out}"
    )


if __name__ == "__main__":
    main()
