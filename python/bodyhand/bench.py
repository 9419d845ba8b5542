"""Python call overhead next to the Rust benchmarks, in one run:

    python -m bodyhand.bench [--cli target/release/bodyhand] [--json]

times the per-frame ``HandRetargeter.retarget`` call and ``Retargeter.retarget`` on the
bundled clips and runs ``bodyhand bench hands`` / ``bodyhand bench retarget`` on the same
clips, then prints both side by side with the overhead. Run from the repository root.
"""

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

import bodyhand

HANDS_CLIP = "crates/motion/tests/fixtures/real/perception_neuron_milad.bvh"
BODY_CLIP = "crates/motion/tests/fixtures/real/cmu_walk.bvh"
ROBOT = "assets/robots/ao29/ao29.toml"
PAIRS = "assets/calibration/ao29_pairs.json"


def cli_bench(cli, *args):
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = os.path.abspath("third_party/mujoco/lib") + ":" + env.get("LD_LIBRARY_PATH", "")
    p = subprocess.run([cli, "bench", *args, "--json"], env=env, capture_output=True, text=True, check=True)
    return json.loads(p.stdout)


def python_hands(robot, clip, repeats):
    keypoints = clip.hand_keypoints
    times = []
    for side_index, side in enumerate(robot.hands):
        hand = bodyhand.HandRetargeter(robot, side)
        hand.calibrate_to_subject(keypoints[:, side_index])
        frames = [np.ascontiguousarray(keypoints[t, side_index]) for t in range(len(clip))]
        for _ in range(repeats):
            hand.reset()
            for f in frames:
                t0 = time.perf_counter_ns()
                hand.retarget(f)
                times.append(time.perf_counter_ns() - t0)
    us = np.array(times) / 1e3
    return {"hand_calls": len(us), "mean_us": float(us.mean()), "p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99))}


def python_retarget(robot, clip, repeats):
    cal = bodyhand.calibrate(robot, PAIRS)
    r = bodyhand.Retargeter(robot, cal)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        r.retarget(clip)
        best = min(best, time.perf_counter() - t0)
    return {"frames": len(clip), "seconds": best, "frames_per_s": len(clip) / best}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cli", default="target/release/bodyhand")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    robot = bodyhand.Robot(ROBOT)
    hands_clip = bodyhand.load_motion(HANDS_CLIP)
    body_clip = bodyhand.load_motion(BODY_CLIP)
    rust_hands = cli_bench(a.cli, "hands", "--input", HANDS_CLIP)
    py_hands = python_hands(robot, hands_clip, a.repeats)
    rust_body = cli_bench(a.cli, "retarget", "--input", BODY_CLIP)
    py_body = python_retarget(robot, body_clip, a.repeats)
    out = {
        "hands": {"rust": rust_hands, "python": py_hands, "overhead_us_per_call": py_hands["mean_us"] - rust_hands["mean_us"],
                  "overhead_us_per_call_p50": py_hands["p50_us"] - rust_hands["p50_us"]},
        "retarget": {
            "rust": rust_body,
            "python": py_body,
            "python_over_rust_time": rust_body["frames_per_s_per_core"] / py_body["frames_per_s"],
        },
    }
    if a.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return
    h, b = out["hands"], out["retarget"]
    print(f"hand retargeting, one hand per frame ({HANDS_CLIP}):")
    print(f"  bodyhand bench hands   mean {rust_hands['mean_us']:8.2f} us  p50 {rust_hands['p50_us']:8.2f}  p99 {rust_hands['p99_us']:8.2f}")
    print(f"  HandRetargeter.retarget mean {py_hands['mean_us']:7.2f} us  p50 {py_hands['p50_us']:8.2f}  p99 {py_hands['p99_us']:8.2f}")
    print(f"  Python overhead        {h['overhead_us_per_call']:+.2f} us per call (mean), {h['overhead_us_per_call_p50']:+.2f} us (p50)")
    print(f"body retargeting ({BODY_CLIP}, {py_body['frames']} frames):")
    print(f"  bodyhand bench retarget {rust_body['frames_per_s_per_core']:9.0f} frames/s")
    print(f"  Retargeter.retarget     {py_body['frames_per_s']:9.0f} frames/s  ({b['python_over_rust_time']:.2f}x the Rust time)")


if __name__ == "__main__":
    main()
