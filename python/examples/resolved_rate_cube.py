#!/usr/bin/env python3
"""A resolved-rate controller in numpy that follows the paper's cube path over the transport.

It starts its own served twin (``ctwin.Twin``, the fast 120 g cube, ctwin's tracker on the
robot side), and each period:

1. estimates the tip ``tc_T_tip`` from vision, ``tc_T_ll · ll_T_wm · wm_T_tip`` (paper eq. 7),
   and keeps the offset between that and the nominal model; without a marker it goes on with
   ``model(ψ) ⊕ offset``;
2. commands ``ψ̇ = J⁺ (v_ff + K e)``: the damped pseudo-inverse of the numpy model's Jacobian,
   the path's velocity as feed-forward and a proportional term on the pose error;
3. clips the rates to the controller's limits.

It then prints its ε_P and ε_R (the twin's true tip against the path, the first 2 s
excluded, as ``ctwin run`` counts them) beside those of ``ctwin run`` on the same scenario.

    CTWIN=target/release/ctwin python python/examples/resolved_rate_cube.py [--no-compare]
"""

import argparse
import subprocess
import tempfile
from pathlib import Path

import numpy as np

import ctwin
from ctwin import kinematics as kin

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "scenarios" / "cube-120g-closed.toml"
SETTLE_S = 2.0  # ctwin run leaves the first 2 s of a cube out of its statistics
GAIN_POSITION = 6.0  # 1/s, the paper's P
GAIN_ORIENTATION = 6.0  # 1/s
DAMPING = 1e-3


def damped_pinv(j, damping=DAMPING):
    # Rows in m and rad: scale the angular rows by 10 mm so both count alike.
    w = np.diag([1, 1, 1, 0.01, 0.01, 0.01])
    jw = w @ j
    return np.linalg.solve(jw.T @ jw + damping**2 * np.eye(6), jw.T) @ w


def run_over_transport(scenario, seed):
    errors = []
    with ctwin.Twin(scenario, seed=seed, fast=True, tracker=True) as twin:
        arm = twin.info["arms"][0]
        g, dt = arm["geometry"], twin.info["dt"]
        tc_t_ll, wm_t_tip = kin.pose_matrix(arm["tc_t_ll"]), kin.pose_matrix(arm["wm_t_tip"])
        targets = [kin.pose_matrix(t) for t in arm["targets"]]
        max_rate = np.array(arm["max_rate"])
        offset_p, offset_r = np.zeros(3), np.eye(3)
        seen = 0
        s = twin.state()
        for k in range(len(targets)):
            q = s.joints[0]
            model = kin.forward(g, q)
            if s.marker_poses[0] is not None:
                seen += 1
                vision = tc_t_ll @ kin.pose_matrix(s.marker_poses[0]) @ wm_t_tip
                offset_p = vision[:3, 3] - model[:3, 3]
                offset_r = vision[:3, :3] @ model[:3, :3].T
            tip = np.eye(4)
            tip[:3, :3] = offset_r @ model[:3, :3]
            tip[:3, 3] = model[:3, 3] + offset_p
            goal, ahead = targets[k], targets[min(k + 1, len(targets) - 1)]
            feed = np.concatenate([(ahead[:3, 3] - goal[:3, 3]) / dt, kin.log_so3(ahead[:3, :3] @ goal[:3, :3].T) / dt])
            err = np.concatenate(
                [GAIN_POSITION * (goal[:3, 3] - tip[:3, 3]), GAIN_ORIENTATION * kin.log_so3(goal[:3, :3] @ tip[:3, :3].T)]
            )
            rates = damped_pinv(kin.jacobian(g, q)) @ (feed + err)
            # One common scale keeps the direction of the motion when a joint is at its limit.
            rates *= min(1.0, np.min(max_rate / np.maximum(np.abs(rates), 1e-12)))
            truth = kin.pose_matrix(s.truth[0])
            errors.append(kin.pose_error(goal, truth))
            twin.command(rates)
            s = twin.step()
    e = np.array(errors[int(round(SETTLE_S / dt)) :])
    return e, seen, len(errors)


def ctwin_run(scenario):
    with tempfile.TemporaryDirectory() as out:
        subprocess.run(
            [ctwin.find_ctwin(), "run", "--scenario", str(scenario), "--fast", "--out", out],
            check=True,
            capture_output=True,
        )
        arm = ctwin.RunSummary.read(next(Path(out).glob("*/summary.json"))).arms[0]
    return arm.position_mm, arm.orientation_deg


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default=SCENARIO)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--no-compare", action="store_true", help="skip the in-process ctwin run")
    args = parser.parse_args()
    e, seen, frames = run_over_transport(args.scenario, args.seed)
    p_mm, r_deg = e[:, 0] * 1e3, np.degrees(e[:, 1])
    print(f"numpy resolved rate over Zenoh: {frames} frames, marker tracked in {seen}")
    print(f"  ε_P {p_mm.mean():.3f} ± {p_mm.std():.3f} mm (max {p_mm.max():.3f})")
    print(f"  ε_R {r_deg.mean():.3f} ± {r_deg.std():.3f}° (max {r_deg.max():.3f})")
    if not args.no_compare:
        p, r = ctwin_run(args.scenario)
        print("ctwin run (the paper's PD, in process):")
        print(f"  ε_P {p.mean:.3f} ± {p.std:.3f} mm (max {p.max:.3f})")
        print(f"  ε_R {r.mean:.3f} ± {r.std:.3f}° (max {r.max:.3f})")


if __name__ == "__main__":
    main()
