"""Corpus jobs as Ray tasks: retargeting, then curation, one task per shard, each running
the Rust batch in-process on its worker (``bodyhand retarget --shard I/N``, then
``bodyhand curate --shard I/N``), then the merges (``--merge-shards N``): the shards'
retarget manifests joined, and curation's selection run over every shard's clips.
Every shard writes into the same output folders (a shared filesystem on a cluster); a
finished clip is never redone, so rerunning after a lost worker or a killed job
completes the rest.

    import ray, bodyhand.ray
    ray.init()
    summary = bodyhand.ray.run_corpus("assets/robots/ao29/ao29.toml", "calib.json",
                                      "corpus/", "retargeted/", shards=4, curate="curated/")

Needs ``pip install ray`` (the ``bodyhand[ray]`` extra).
"""

import os

from . import _bodyhand

__all__ = ["run_corpus", "run_shard", "run_curate_shard"]


def run_shard(robot, calibration, input, out, shard, exports=(), rigs=None, cwd=None):
    """Retargets one shard ("I/N") in this process; returns its summary (what a task runs)."""
    if cwd is not None:
        os.chdir(cwd)
    r = _bodyhand.Robot(str(robot))
    cal = _bodyhand.Calibration.load(str(calibration))
    return _bodyhand.retarget_shard(r, cal, str(input), str(out), shard, list(exports), None if rigs is None else str(rigs))


def run_curate_shard(robot, input, out, shard, config=None, cwd=None, after=None):
    """Curates one shard ("I/N") of the retargeted folder ``input`` into ``out`` in this
    process (the per-clip stages; selection runs at the merge); returns its summary.
    ``after`` is the shard's retarget result, so a task waits for that shard only."""
    if cwd is not None:
        os.chdir(cwd)
    r = _bodyhand.Robot(str(robot))
    summary = _bodyhand.curate_shard(r, str(input), str(out), shard, None if config is None else str(config))
    return summary


def run_corpus(robot, calibration, input, out, shards, exports=(), rigs=None, curate=None, curate_config=None,
               target_clips=None, target_hours=None, num_cpus_per_task=1, max_retries=3):
    """Retargets the motion files of ``input`` into ``out`` as ``shards`` Ray tasks and
    merges their manifests into ``out/manifest.json``; returns the merged summary with each
    shard's under ``"shards"``.

    With ``curate`` (a folder), each shard's clips are then curated into it by one more
    task per shard, started as soon as that shard's retargeting has finished (clips are
    assigned to shards by name in both stages), and once all have finished the selection
    (down to ``target_clips`` or ``target_hours`` if given) runs over every clip, writing
    what one ``bodyhand curate --input out --out curate`` run writes; the curation report
    is under ``"curate"``, each curate shard's summary under ``"curate_shards"``.

    Relative paths resolve against this process's working directory (the tasks are given
    it). Needs ``ray.init()`` first (or starts a local instance the way ``ray.remote``
    does)."""
    import ray

    cwd = os.getcwd()
    task = ray.remote(num_cpus=num_cpus_per_task, max_retries=max_retries)(run_shard)
    refs = [task.remote(robot, calibration, input, out, f"{i}/{shards}", tuple(exports), rigs, cwd) for i in range(shards)]
    curate_refs = []
    if curate is not None:
        curate_task = ray.remote(num_cpus=num_cpus_per_task, max_retries=max_retries)(run_curate_shard)
        curate_refs = [curate_task.remote(robot, out, curate, f"{i}/{shards}", curate_config, cwd, refs[i]) for i in range(shards)]
    per_shard = ray.get(refs)
    merged = _bodyhand.merge_retarget_shards(str(input), str(out), int(shards))
    merged["shards"] = per_shard
    if curate is not None:
        merged["curate_shards"] = ray.get(curate_refs)
        merged["curate"] = _bodyhand.merge_curate_shards(
            _bodyhand.Robot(str(robot)), str(out), str(curate), int(shards),
            None if curate_config is None else str(curate_config), target_clips, target_hours)
    return merged
