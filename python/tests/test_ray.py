"""bodyhand.ray.run_corpus on a local Ray cluster (head on 127.0.0.1, shut down at the
end): four shards of a synthesized corpus equal one process byte for byte, and a shard
whose worker is killed mid-run completes on the rerun with nothing lost."""

import pathlib
import time

import pytest

import bodyhand
import bodyhand.ray as bray
from conftest import run_cli

ray = pytest.importorskip("ray")

ROBOT = "assets/robots/ao29/ao29.toml"


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, _node_ip_address="127.0.0.1", include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus_job")
    corpus = root / "corpus"
    run_cli("motion", "synth-corpus", "--out", corpus, "--per-regime", 4, "--seed", 31, "--seconds", 24)
    calib = root / "calib.json"
    run_cli("calibrate", "--out", calib)
    single = root / "single"
    t0 = time.perf_counter()
    run_cli("retarget", "--calib", calib, "--input", corpus, "--out", single, "--export", "beyondmimic")
    single_s = time.perf_counter() - t0
    return root, corpus, calib, single, single_s


def outputs(dir):
    return {p.name: p.read_bytes() for p in sorted(pathlib.Path(dir).iterdir()) if not p.name.startswith("manifest.shard-")}


def test_four_shards_equal_one_process(cluster, job):
    root, corpus, calib, single, single_s = job
    out = root / "ray4"
    t0 = time.perf_counter()
    summary = bray.run_corpus(ROBOT, calib, corpus, out, shards=4, exports=["beyondmimic"])
    ray_s = time.perf_counter() - t0
    clips = summary["clips"]
    assert clips == 20 and not summary["failed"]
    assert sum(s["clips"] for s in summary["shards"]) == clips
    a, b = outputs(single), outputs(out)
    assert list(a) == list(b)
    for name in a:
        assert a[name] == b[name], f"{name} differs"
    print(f"\nretarget {clips} clips: one process (bodyhand retarget) {clips / single_s:.2f} clips/s; "
          f"Ray, 4 shards on this machine {clips / ray_s:.2f} clips/s ({single_s:.2f} s vs {ray_s:.2f} s)")


def test_killed_worker_then_rerun_loses_nothing(cluster, job):
    root, corpus, calib, single, _ = job
    out = root / "killed"
    task = ray.remote(num_cpus=1, max_retries=0)(bray.run_shard)
    import os
    ref = task.remote(ROBOT, calib, corpus, out, "0/4", ("beyondmimic",), None, os.getcwd())
    deadline = time.time() + 120
    while time.time() < deadline and not any(p.name.endswith(".retarget.npz") for p in (out.iterdir() if out.exists() else [])):
        time.sleep(0.01)
    ray.cancel(ref, force=True)
    with pytest.raises((ray.exceptions.TaskCancelledError, ray.exceptions.WorkerCrashedError)):
        ray.get(ref)
    assert not (out / "manifest.shard-0-of-4.json").exists(), "the shard was killed before it finished"
    with pytest.raises(bodyhand.BodyhandError, match="has not finished"):
        bodyhand._bodyhand.merge_retarget_shards(str(corpus), str(out), 4)
    summary = bray.run_corpus(ROBOT, calib, corpus, out, shards=4, exports=["beyondmimic"])
    assert summary["clips"] == 20
    assert summary["shards"][0]["resumed"] >= 1, "clips the killed worker finished are kept"
    a, b = outputs(single), outputs(out)
    assert list(a) == list(b)
    for name in a:
        assert a[name] == b[name], f"{name} differs"
