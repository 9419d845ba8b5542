"""Corpus retargeting as Ray tasks: one task per shard, each running the Rust batch
in-process on its worker (``bodyhand retarget --shard I/N``), then the merge of the
shards' manifests (``--merge-shards N``). Every shard writes into the same output folder
(a shared filesystem on a cluster); a finished clip is never redone, so rerunning after a
lost worker or a killed job completes the rest.

    import ray, bodyhand.ray
    ray.init()
    summary = bodyhand.ray.run_corpus("assets/robots/ao29/ao29.toml", "calib.json",
                                      "corpus/", "out/", shards=4)

Needs ``pip install ray`` (the ``bodyhand[ray]`` extra).
"""

import os

from . import _bodyhand

__all__ = ["run_corpus", "run_shard"]


def run_shard(robot, calibration, input, out, shard, exports=(), rigs=None, cwd=None):
    """Runs one shard ("I/N") in this process; returns its summary (what a task runs)."""
    if cwd is not None:
        os.chdir(cwd)
    r = _bodyhand.Robot(str(robot))
    cal = _bodyhand.Calibration.load(str(calibration))
    return _bodyhand.retarget_shard(r, cal, str(input), str(out), shard, list(exports), None if rigs is None else str(rigs))


def run_corpus(robot, calibration, input, out, shards, exports=(), rigs=None, num_cpus_per_task=1, max_retries=3):
    """Retargets the motion files of ``input`` into ``out`` as ``shards`` Ray tasks and
    merges their manifests into ``out/manifest.json``; returns the merged summary with each
    shard's under ``"shards"``. Relative paths resolve against this process's working
    directory (the tasks are given it). Needs ``ray.init()`` first (or starts a local
    instance the way ``ray.remote`` does)."""
    import ray

    cwd = os.getcwd()
    task = ray.remote(num_cpus=num_cpus_per_task, max_retries=max_retries)(run_shard)
    refs = [task.remote(robot, calibration, input, out, f"{i}/{shards}", tuple(exports), rigs, cwd) for i in range(shards)]
    per_shard = ray.get(refs)
    merged = _bodyhand.merge_retarget_shards(str(input), str(out), int(shards))
    merged["shards"] = per_shard
    return merged
