"""``ctwin.RunSummary`` reads what ``ctwin run`` writes, and refuses what it cannot read."""

import json
import math
import subprocess

import pytest

import ctwin

HOLD = """name = "hold"
seed = 2
[manipulator]
load_g = 20.0
[control]
mode = "closed"
[path]
kind = "hold"
position_mm = [16.7, 0.0, 117.5]
duration_s = 1.0
[output]
mcap = false
"""


@pytest.fixture(scope="module")
def hold_summary(ctwin_binary, tmp_path_factory):
    dir = tmp_path_factory.mktemp("summary")
    (dir / "hold.toml").write_text(HOLD)
    subprocess.run(
        [ctwin_binary, "run", "--scenario", str(dir / "hold.toml"), "--out", str(dir)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    return dir / "hold" / "summary.json"


def test_a_run_s_summary_reads_typed(hold_summary):
    s = ctwin.RunSummary.read(hold_summary.parent)
    assert s.version == ctwin.summary.SUMMARY_VERSION
    assert (s.scenario, s.frames, s.law) == ("hold", 60, "paper_pd")
    assert s.robot is None and s.suture is None
    # In process the camera is the loop's own: 60 Hz, no latency.
    assert s.camera_timing.rate_hz == pytest.approx(60.0) and s.camera_timing.latency_ms == 0.0
    [arm] = s.arms
    assert arm.closed_loop and arm.load_g == 20.0
    # Every frame either shows the marker or is a loss with a reason.
    assert arm.frames_with_vision + arm.frames_without_marker == s.frames
    assert arm.position_mm.max >= arm.position_mm.mean >= 0.0
    assert arm.modes.closed_loop_frames + arm.modes.predicted_frames + arm.modes.open_loop_frames <= s.frames
    # The untyped rest is still there.
    assert s.raw["arms"][0]["following_error"]["position_mm"]["mean"] == arm.position_mm.mean


def test_another_version_or_a_missing_field_is_a_clear_error(hold_summary):
    d = json.loads(hold_summary.read_text())
    with pytest.raises(ctwin.SummaryError, match="version 2"):
        ctwin.RunSummary.from_dict({**d, "version": 2})
    with pytest.raises(ctwin.SummaryError, match="version 0"):
        ctwin.RunSummary.from_dict({k: v for k, v in d.items() if k != "version"})
    arm = {k: v for k, v in d["arms"][0].items() if k != "modes"}
    with pytest.raises(ctwin.SummaryError, match=r"arms\[0\]: no field 'modes'"):
        ctwin.RunSummary.from_dict({**d, "arms": [arm]})


def test_a_figure_over_no_samples_reads_as_nan(hold_summary):
    # A robot lost before its first frame has no mean error: null in the file, NaN here.
    d = json.loads(hold_summary.read_text())
    d["arms"][0]["following_error"]["position_mm"]["mean"] = None
    s = ctwin.RunSummary.from_dict(d)
    assert math.isnan(s.arms[0].position_mm.mean)
