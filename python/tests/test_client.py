"""ctwin.Twin against a served fast cube: state, steps, frames, the robot-side tracker, reset,
and what happens when the server dies."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import ctwin
from conftest import CUBE, reset_signals, stop
from ctwin import kinematics as kin


def test_the_first_state_is_the_scenarios_start(twin):
    s = twin.state()
    assert s.stamp_ns == 0 and s.joints.shape == (1, 6)
    arm = twin.info["arms"][0]
    # The twin settles each arm at the Rust IK of its first target: the numpy model agrees.
    start = kin.forward(arm["geometry"], s.joints[0])
    target = kin.pose_matrix(arm["targets"][0])
    ep, er = kin.pose_error(target, start)
    assert ep < 1e-6 and er < 1e-6
    assert twin.info["frames"] == len(arm["targets"]) == 1691
    assert twin.info["dt"] == pytest.approx(1 / 60)


def test_steps_follow_the_twins_clock_and_the_rates_move_the_arm(twin):
    twin.reset(seed=1)
    q0 = twin.state().joints[0].copy()
    rates = np.array([0.0, 0.01, 0.0, 0.0, 0.0, 0.0])  # feed 10 mm/s
    for k in range(1, 31):
        twin.command(rates)
        s = twin.step()
        assert s.stamp_ns == round(k * 1e9 / 60)
    # 30 periods of 10 mm/s: 5 mm of feed (the arm's rate limits let it through at once).
    assert s.joints[0][1] - q0[1] == pytest.approx(0.005, abs=2e-4)
    with pytest.raises(ctwin.CtwinError):
        twin.command(np.zeros(5))
    with pytest.raises(ctwin.CtwinError):
        twin.command([np.nan] * 6)


def test_the_robot_side_tracker_sees_the_marker_where_the_truth_is(twin):
    twin.reset(seed=1)
    arm = twin.info["arms"][0]
    tc_t_ll = kin.pose_matrix(arm["tc_t_ll"])
    wm_t_tip = kin.pose_matrix(arm["wm_t_tip"])
    seen = 0
    for _ in range(10):
        twin.command(np.zeros(6))
        s = twin.step()
        tracked = twin.marker_pose()
        if tracked is None:
            continue
        pose, cov = tracked
        seen += 1
        tip = tc_t_ll @ kin.pose_matrix(pose) @ wm_t_tip
        ep, er = kin.pose_error(kin.pose_matrix(s.truth[0]), tip)
        assert ep < 1e-3 and np.degrees(er) < 3.0
        assert cov.shape == (6, 6) and np.all(np.diag(cov) > 0)
    assert seen == 10


def test_a_frame_is_the_whole_stereo_pair_with_its_calibration(twin):
    f = twin.frame()
    assert f.left.image.shape == (1080, 1920) and f.left.image.dtype == np.uint8
    assert f.right.image.shape == (1080, 1920)
    assert f.left.offset == (0, 0) and f.left.stamp_ns == twin.state().stamp_ns
    assert f.left.info.k[0] > 100 and f.left.info.distortion_model
    assert 5 < f.left.image.mean() < 250
    # One frame a period: asked again, the same one.
    assert twin.frame().left.stamp_ns == f.left.stamp_ns
    # A region: only its bounding box comes back, placed by its offset.
    twin.command(np.zeros(6))
    twin.step()
    r = twin.frame(regions=([(100, 200, 64, 32)], [(300, 400, 16, 16)]))
    assert r.left.image.shape == (32, 64) and r.left.offset == (100, 200)


def test_a_reset_with_the_same_seed_repeats_the_run_bit_for_bit(twin):
    def run(seed):
        twin.reset(seed=seed, load_kg=0.08)
        out = []
        for k in range(20):
            twin.command([0.0, 0.0, 0.2 * np.sin(k / 5), 0.0, 0.0, 0.0])
            s = twin.step()
            out.append(np.concatenate([s.joints[0], s.truth[0], s.marker_poses[0]]))
        return np.array(out)

    a, b = run(4), run(4)
    assert np.array_equal(a, b)
    answer = twin.reset(seed=9, load_kg=0.0)
    assert answer["seed"] == 9 and answer["arms"][0]["load_kg"] == 0.0
    with pytest.raises(ctwin.CtwinError, match="load_kg"):
        twin.reset(load_kg=5.0)
    twin.state()  # still served after a refused reset


def test_a_second_client_reads_the_same_robot(twin):
    with ctwin.Robot(twin.endpoint) as robot:
        assert robot.state().joints.shape == (1, 6)


def test_a_bad_scenario_and_a_missing_binary_are_clear_errors(ctwin_binary, tmp_path):
    with pytest.raises(ctwin.CtwinError, match="no scenario file"):
        ctwin.Twin(tmp_path / "none.toml")
    with pytest.raises(ctwin.CtwinError, match="not an executable"):
        ctwin.Twin(CUBE, ctwin=str(tmp_path / "ctwin"))
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nframe_rate_hz = "fast"\n')
    with pytest.raises(ctwin.CtwinError, match="bad.toml"):
        ctwin.Twin(bad)


def test_a_killed_server_raises_at_once_instead_of_hanging(ctwin_binary):
    with ctwin.Twin(CUBE, seed=1) as t:
        t.step()
        t.process.kill()
        started = time.monotonic()
        with pytest.raises(ctwin.RobotLost) as error:
            for _ in range(100):
                t.step()
        assert time.monotonic() - started < 5.0
        assert "exited" in str(error.value) or "left" in str(error.value)


def test_ctrl_c_stops_the_server(ctwin_binary, tmp_path):
    script = tmp_path / "hold.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import sys, time, ctwin
            with ctwin.Twin({str(CUBE)!r}) as t:
                print(t.process.pid, flush=True)
                while True:
                    time.sleep(0.1)
            """
        )
    )
    # Ctrl-C reaches the script as it would from a terminal, also when this run was started
    # in the background (its SIGINT then ignored, and a child inherits that).
    p = subprocess.Popen(
        [sys.executable, str(script)],
        stdout=subprocess.PIPE,
        text=True,
        env=os.environ.copy(),
        preexec_fn=reset_signals,
    )
    server = None
    try:
        server = int(p.stdout.readline())
        p.send_signal(signal.SIGINT)
        p.wait(timeout=20)
        assert_gone(server)
    finally:
        stop(p)
        if server is not None:
            try:
                os.kill(server, signal.SIGKILL)
            except ProcessLookupError:
                pass


def assert_gone(pid, within_s=10.0):
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        # A zombie child of this process counts as gone once reaped elsewhere; poll /proc.
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().split()[2] == "Z":
                    return
        except FileNotFoundError:
            return
        time.sleep(0.1)
    raise AssertionError(f"server {pid} still runs")


def test_a_robot_described_by_a_robot_connection_file(ctwin_binary, tmp_path):
    config = tmp_path / "rig.toml"
    config.write_text(
        textwrap.dedent(
            """
            [transport]
            domain = 3
            [arm]
            namespace = "/rig"
            joint_names = ["j_phi", "j_d", "j_t1", "j_d1", "j_t2", "j_d2"]
            """
        )
    )
    endpoint = f"tcp/127.0.0.1:{ctwin.free_port()}"
    server = subprocess.Popen(
        [ctwin_binary, "serve", "--scenario", str(CUBE), "--fast", "--robot-config", str(config), "--listen", endpoint],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        with ctwin.Robot(endpoint, robot_config=config) as robot:
            q0 = robot.state().joints[0]
            robot.command([0.0, 0.01, 0.0, 0.0, 0.0, 0.0])
            s = robot.step()
            assert s.stamp_ns == round(1e9 / 60)
            assert s.joints[0][1] > q0[1]
        bad = tmp_path / "bad.toml"
        bad.write_text('[arm]\ncommand = "servo_jp"\n')
        with pytest.raises(ctwin.CtwinError, match="command"):
            ctwin.Robot(endpoint, robot_config=bad)
    finally:
        stop(server)


def test_a_robot_through_a_zenoh_router(ctwin_binary, tmp_path):
    from conftest import REPO

    router_bin = REPO / "target" / "release" / "examples" / "router"
    if not router_bin.exists():
        pytest.skip("hil's router example is built by `cargo test --workspace --release`")
    config = tmp_path / "client.toml"
    config.write_text('[transport]\nmode = "client"\n[arm]\nnamespace = "/PSM1"\n')
    router_at = f"tcp/127.0.0.1:{ctwin.free_port()}"
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    router = subprocess.Popen([str(router_bin), router_at], **quiet)
    server = None
    try:
        time.sleep(0.5)
        server = subprocess.Popen(
            [ctwin_binary, "serve", "--scenario", str(CUBE), "--fast", "--robot-config", str(config), "--connect", router_at],
            **quiet,
        )
        with ctwin.Robot(router_at, robot_config=config) as robot:
            robot.state()
            for _ in range(3):
                robot.command(np.zeros(6))
                s = robot.step()
            assert s.stamp_ns == round(3e9 / 60)
            assert robot.frame().left.image.shape == (1080, 1920)
    finally:
        for p in (server, router):
            stop(p)


def test_a_camera_on_its_own_clock_sends_frames_only_when_they_arrive(ctwin_binary):
    # 10 Hz at 150 ms (+ up to 10 ms): beside the 60 Hz periods, a frame about every sixth
    # period, stamped at its mid-exposure some nine periods back; none in the others.
    from conftest import REPO

    clocked = REPO / "scenarios" / "scenarios" / "cube-120g-camera-10hz.toml"
    with ctwin.Twin(clocked, seed=1, fast=True, tracker=False) as twin:
        frames, stamps = [], []
        for _ in range(40):
            f = twin.frame()
            now = twin.state().stamp_ns
            if f is not None:
                ages_ms = (now - f.left.stamp_ns) * 1e-6
                assert 150.0 <= ages_ms <= 160.0 + 1000 / 60, ages_ms
                frames.append(f.left.stamp_ns)
            stamps.append(now)
            # Asked again in the period: the same answer.
            again = twin.frame()
            assert (again is None) == (f is None)
            twin.command(np.zeros(6))
            twin.step()
        # 40 periods of 60 Hz are 0.65 s: the frames exposed at 0, 0.1, … 0.4 s (0.5 s) have come.
        assert len(frames) in (5, 6), frames
        gaps = np.diff(frames) * 1e-9
        assert np.allclose(gaps, 0.1, atol=1e-6), gaps
