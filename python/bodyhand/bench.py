"""Python call overhead next to the Rust benchmarks, and Ray next to one process, in one run:

    python -m bodyhand.bench [--cli target/release/bodyhand] [--json] [--no-ray]

times the per-frame ``HandRetargeter.retarget`` call and ``Retargeter.retarget`` on the
bundled clips and runs ``bodyhand bench hands`` / ``bodyhand bench retarget`` on the same
clips, then prints both side by side with the overhead; then synthesizes a corpus and
retargets and curates it with one process (``bodyhand retarget``, ``bodyhand curate``)
and with ``bodyhand.ray.run_corpus`` over 4 shards on a local Ray instance (127.0.0.1),
in clips/s, checking that both wrote the same manifest and decisions. Run from the
repository root.
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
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


def cli_env():
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = os.path.abspath("third_party/mujoco/lib") + ":" + env.get("LD_LIBRARY_PATH", "")
    return env


def timed_cli(cli, *args):
    t0 = time.perf_counter()
    subprocess.run([cli, *map(str, args)], env=cli_env(), capture_output=True, text=True, check=True)
    return time.perf_counter() - t0


def ray_vs_single(cli, shards, per_regime, seconds):
    """Retarget and curate one synthesized corpus with one process and with Ray."""
    import ray

    import bodyhand.ray as bray

    with tempfile.TemporaryDirectory(prefix="bodyhand-bench-") as tmp:
        tmp = pathlib.Path(tmp)
        corpus, calib = tmp / "corpus", tmp / "calib.json"
        subprocess.run([cli, "motion", "synth-corpus", "--out", str(corpus), "--per-regime", str(per_regime), "--seed", "31",
                        "--seconds", str(seconds)], env=cli_env(), capture_output=True, check=True)
        subprocess.run([cli, "calibrate", "--out", str(calib)], env=cli_env(), capture_output=True, check=True)
        clips = len(list(corpus.glob("*.bvh")))
        single_rt = timed_cli(cli, "retarget", "--calib", calib, "--input", corpus, "--out", tmp / "single_rt")
        single_cur = timed_cli(cli, "curate", "--input", tmp / "single_rt", "--out", tmp / "single_cur")
        cpus = os.cpu_count() or 2
        ray.init(num_cpus=cpus, _node_ip_address="127.0.0.1", include_dashboard=False, log_to_driver=False)
        try:
            t0 = time.perf_counter()
            bray.run_corpus(ROBOT, calib, corpus, tmp / "ray_rt", shards=shards)
            ray_rt = time.perf_counter() - t0
            # Retargeting resumes every clip; what is left is the curation.
            t0 = time.perf_counter()
            bray.run_corpus(ROBOT, calib, corpus, tmp / "ray_rt", shards=shards, curate=tmp / "ray_cur")
            ray_cur = time.perf_counter() - t0
        finally:
            ray.shutdown()
        same = ((tmp / "single_rt/manifest.json").read_bytes() == (tmp / "ray_rt/manifest.json").read_bytes()
                and (tmp / "single_cur/decisions.jsonl").read_bytes() == (tmp / "ray_cur/decisions.jsonl").read_bytes())

    def rate(s):
        return {"seconds": s, "clips_per_s": clips / s}

    return {
        "clips": clips, "seconds_per_clip": seconds, "shards": shards, "ray_cpus": cpus, "same_outputs": same,
        "retarget": {"single_process": rate(single_rt), "ray": rate(ray_rt)},
        "curate": {"single_process": rate(single_cur), "ray": rate(ray_cur)},
        "retarget_and_curate": {"single_process": rate(single_rt + single_cur), "ray": rate(ray_rt + ray_cur)},
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cli", default="target/release/bodyhand")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--no-ray", action="store_true", help="skip the Ray-against-one-process corpus timing")
    ap.add_argument("--ray-shards", type=int, default=4)
    ap.add_argument("--ray-per-regime", type=int, default=2, help="synthesized clips per regime (5 regimes)")
    ap.add_argument("--ray-seconds", type=float, default=12.0, help="seconds per synthesized clip")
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
                  "overhead_us_per_call_p50": py_hands["p50_us"] - rust_hands["p50_us"],
                  "overhead_percent": 100.0 * (py_hands["mean_us"] / rust_hands["mean_us"] - 1.0),
                  "overhead_percent_p50": 100.0 * (py_hands["p50_us"] / rust_hands["p50_us"] - 1.0)},
        "retarget": {
            "rust": rust_body,
            "python": py_body,
            "python_over_rust_time": rust_body["frames_per_s_per_core"] / py_body["frames_per_s"],
            "overhead_percent": 100.0 * (rust_body["frames_per_s_per_core"] / py_body["frames_per_s"] - 1.0),
        },
    }
    if not a.no_ray:
        out["ray"] = ray_vs_single(a.cli, a.ray_shards, a.ray_per_regime, a.ray_seconds)
    if a.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return
    h, b = out["hands"], out["retarget"]
    print(f"hand retargeting, one hand per frame ({HANDS_CLIP}):")
    print(f"  bodyhand bench hands   mean {rust_hands['mean_us']:8.2f} us  p50 {rust_hands['p50_us']:8.2f}  p99 {rust_hands['p99_us']:8.2f}")
    print(f"  HandRetargeter.retarget mean {py_hands['mean_us']:7.2f} us  p50 {py_hands['p50_us']:8.2f}  p99 {py_hands['p99_us']:8.2f}")
    print(f"  Python overhead        {h['overhead_us_per_call']:+.2f} us per call (mean, {h['overhead_percent']:+.1f}%), "
          f"{h['overhead_us_per_call_p50']:+.2f} us (p50, {h['overhead_percent_p50']:+.1f}%)")
    print(f"body retargeting ({BODY_CLIP}, {py_body['frames']} frames):")
    print(f"  bodyhand bench retarget {rust_body['frames_per_s_per_core']:9.0f} frames/s")
    print(f"  Retargeter.retarget     {py_body['frames_per_s']:9.0f} frames/s  ({b['python_over_rust_time']:.3f}x the Rust time, "
          f"overhead {b['overhead_percent']:+.1f}%)")
    if "ray" in out:
        r = out["ray"]
        print(f"corpus job, {r['clips']} synthesized clips of {r['seconds_per_clip']:g} s (Ray: {r['shards']} shards, "
              f"{r['ray_cpus']} CPUs, 127.0.0.1; outputs identical: {r['same_outputs']}):")
        for stage in ["retarget", "curate", "retarget_and_curate"]:
            one, ray_ = r[stage]["single_process"], r[stage]["ray"]
            print(f"  {stage:<20} one process {one['clips_per_s']:7.3f} clips/s ({one['seconds']:6.1f} s)   "
                  f"Ray {ray_['clips_per_s']:7.3f} clips/s ({ray_['seconds']:6.1f} s)")


if __name__ == "__main__":
    main()
