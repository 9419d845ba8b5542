"""bodyhand.ray.run_corpus on a local Ray cluster (head on 127.0.0.1, shut down at the
end): four shards of a synthesized corpus, retargeted and curated, equal one process
(``bodyhand retarget`` then ``bodyhand curate``) byte for byte, and a shard whose worker
is killed mid-run, in either stage, completes on the rerun with nothing lost."""

import os
import pathlib
import shutil
import subprocess
import time

import pytest

import bodyhand
import bodyhand.ray as bray
from conftest import REPO, ROBOT, cli_path, run_cli

ray = pytest.importorskip("ray")


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, _node_ip_address="127.0.0.1", include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def run_cli_in(cwd, *args):
    env = dict(os.environ)
    lib = str(REPO / "third_party/mujoco/lib")
    env["LD_LIBRARY_PATH"] = lib + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    p = subprocess.run([str(cli_path()), *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True)
    assert p.returncode == 0, f"bodyhand {' '.join(map(str, args))} failed:\n{p.stderr}"


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus_job")
    corpus = root / "corpus"
    run_cli("motion", "synth-corpus", "--out", corpus, "--per-regime", 2, "--seed", 31, "--seconds", 24)
    calib = root / "calib.json"
    run_cli("calibrate", "--out", calib)
    single = root / "single"
    t0 = time.perf_counter()
    run_cli("retarget", "--calib", calib, "--input", corpus, "--out", single, "--export", "beyondmimic")
    single_s = time.perf_counter() - t0
    # One process curates in a folder of its own, by the relative paths every run below
    # uses too (the records name the clips' paths as given).
    single_cwd = root / "single_cwd"
    shutil.copytree(single, single_cwd / "rt")
    run_cli_in(single_cwd, "curate", "--robot", ROBOT, "--input", "rt", "--out", "cur", "--target-clips", 6)
    return root, corpus, calib, single, single_s, single_cwd / "cur"


def outputs(dir):
    return {p.name: p.read_bytes() for p in sorted(pathlib.Path(dir).iterdir()) if not p.name.startswith("manifest.shard-")}


def tree(dir):
    dir = pathlib.Path(dir)
    return {str(p.relative_to(dir)): p.read_bytes() for p in sorted(dir.rglob("*")) if p.is_file() and ".shard-" not in p.name}


def assert_same(a, b):
    assert list(a) == list(b)
    for name in a:
        assert a[name] == b[name], f"{name} differs"


def fnv1a(name):
    h = 0xCBF29CE484222325
    for b in name.encode():
        h = ((h ^ b) * 0x100000001B3) % (1 << 64)
    return h


def test_four_shards_equal_one_process(cluster, job, tmp_path, monkeypatch):
    root, corpus, calib, single, single_s, single_cur = job
    monkeypatch.chdir(tmp_path)
    t0 = time.perf_counter()
    summary = bray.run_corpus(ROBOT, calib, corpus, "rt", shards=4, exports=["beyondmimic"], curate="cur", target_clips=6)
    ray_s = time.perf_counter() - t0
    clips = summary["clips"]
    assert clips == 10 and not summary["failed"]
    assert sum(s["clips"] for s in summary["shards"]) == clips
    assert sum(s["clips"] for s in summary["curate_shards"]) == clips
    assert summary["curate"]["funnel"][0]["clips"] == clips
    assert_same(outputs(single), outputs("rt"))
    assert_same(tree(single_cur), tree("cur"))
    print(f"\nretarget {clips} clips: one process (bodyhand retarget) {clips / single_s:.2f} clips/s; "
          f"Ray, 4 shards, retarget + curate on this machine {clips / ray_s:.2f} clips/s ({single_s:.2f} s vs {ray_s:.2f} s)")


def test_killed_worker_then_rerun_loses_nothing(cluster, job, tmp_path, monkeypatch):
    root, corpus, calib, single, _, single_cur = job
    monkeypatch.chdir(tmp_path)
    out, cur = tmp_path / "rt", tmp_path / "cur"

    def kill_when(ref, appeared):
        deadline = time.time() + 120
        while time.time() < deadline and not appeared():
            time.sleep(0.01)
        ray.cancel(ref, force=True)
        with pytest.raises((ray.exceptions.TaskCancelledError, ray.exceptions.WorkerCrashedError)):
            ray.get(ref)

    # Retargeting: shard 0's worker killed once it has written a clip.
    task = ray.remote(num_cpus=1, max_retries=0)(bray.run_shard)
    ref = task.remote(ROBOT, calib, corpus, "rt", "0/4", ("beyondmimic",), None, os.getcwd())
    kill_when(ref, lambda: any(p.name.endswith(".retarget.npz") for p in (out.iterdir() if out.exists() else [])))
    assert not (out / "manifest.shard-0-of-4.json").exists(), "the shard was killed before it finished"
    with pytest.raises(bodyhand.BodyhandError, match="has not finished"):
        bodyhand._bodyhand.merge_retarget_shards(str(corpus), "rt", 4)

    # Curation: the shard with the most clips retargeted, then its curate worker killed
    # once it has recorded a clip.
    names = [p.name.split(".")[0] for p in sorted(corpus.glob("*.bvh"))]
    big = max(range(1, 4), key=lambda i: sum(fnv1a(n) % 4 == i for n in names))
    assert sum(fnv1a(n) % 4 == big for n in names) >= 3
    ray.get(task.remote(ROBOT, calib, corpus, "rt", f"{big}/4", ("beyondmimic",), None, os.getcwd()))
    curate_task = ray.remote(num_cpus=1, max_retries=0)(bray.run_curate_shard)
    ref = curate_task.remote(ROBOT, "rt", "cur", f"{big}/4", None, os.getcwd())
    records = cur / "records"
    kill_when(ref, lambda: records.exists() and any(p.suffix == ".json" for p in records.iterdir()))
    assert not (cur / f"curate.shard-{big}-of-4.json").exists(), "the curate shard was killed before it finished"
    with pytest.raises(bodyhand.BodyhandError, match="has not finished"):
        bodyhand._bodyhand.merge_curate_shards(bodyhand.Robot(str(ROBOT)), "rt", "cur", 4)

    summary = bray.run_corpus(ROBOT, calib, corpus, "rt", shards=4, exports=["beyondmimic"], curate="cur", target_clips=6)
    assert summary["clips"] == 10
    assert summary["shards"][0]["resumed"] >= 1, "clips the killed worker finished are kept"
    assert summary["curate_shards"][big]["resumed"] >= 1, "clips the killed curate worker finished are kept"
    assert_same(outputs(single), outputs(out))
    assert_same(tree(single_cur), tree(cur))
