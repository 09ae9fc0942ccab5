"""The examples run as a user runs them, and say what they claim."""

import re
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_the_numpy_resolved_rate_controller_follows_the_cube_over_the_transport(ctwin_binary):
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "resolved_rate_cube.py"), "--no-compare"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    mean = float(re.search(r"ε_P ([0-9.]+) ±", out.stdout).group(1))
    # ctwin run's paper PD reaches 0.83 mm on this path; the resolved-rate law with the
    # path's feed-forward and no dead-zone must not be worse.
    assert mean < 0.83, out.stdout
    assert "marker tracked in 1691" in out.stdout


def test_the_random_rollout_writes_its_video(ctwin_binary, tmp_path):
    gif = tmp_path / "reach.gif"
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "random_reach_video.py"), "--steps", "8", "--every", "2", "--out", str(gif)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    import imageio.v2 as imageio

    frames = imageio.mimread(gif)
    assert len(frames) == 4 and frames[0].shape == (270, 480, 3)
