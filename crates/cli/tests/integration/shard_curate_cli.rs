//! `bodyhand curate --shard I/N` / `--merge-shards N` and `bodyhand suite build --shard I/N`
//! / `--merge-shards N` as a cluster job runs them: four shards into one folder, merged,
//! against one process writing the same folder path, byte for byte (every file, the
//! shards' own records left out), and merges refused while a shard is missing or ran
//! with other settings.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::common;
use common::{bodyhand, json};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every file under `dir` (relative path -> bytes), the shards' own files left out.
fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else if !p.file_name().unwrap().to_str().unwrap().contains(".shard-") {
                out.insert(p.strip_prefix(root).unwrap().display().to_string(), std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn assert_same_tree(single: &Path, merged: &Path) {
    let (a, b) = (tree(single), tree(merged));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        assert!(bytes == &b[name], "{name} differs between the single run and the merged shards");
    }
}

fn stderr_of(out: &std::process::Output) -> String {
    assert!(!out.status.success(), "expected a refusal");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn curate_four_shards_merged_equal_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let corpus = dir.path().join("corpus");
    bodyhand_motion::synth::synth_corpus(&corpus, 2, 41, 12.0, |_| {}).unwrap();
    let calib = dir.path().join("calib.json");
    json(&bodyhand().args(["calibrate", "--json", "--out", s(&calib)]).output().unwrap());
    let retargeted = dir.path().join("retargeted");
    json(&bodyhand().args(["retarget", "--json", "--calib", s(&calib), "--input", s(&corpus), "--out", s(&retargeted)]).output().unwrap());

    // Both runs write the folder `out` (records and the report name it), one after the other.
    let out = dir.path().join("curated");
    let curate =
        |extra: &[&str]| bodyhand().args(["curate", "--json", "--input", s(&retargeted), "--out", s(&out)]).args(extra).output().unwrap();
    let single = json(&curate(&["--target-clips", "6"]));
    assert_eq!(single["funnel"][0]["clips"], 10);
    let single_dir = dir.path().join("single");
    std::fs::rename(&out, &single_dir).unwrap();

    let mut owned = Vec::new();
    for i in 0..4 {
        let v = json(&curate(&["--shard", &format!("{i}/4")]));
        assert_eq!(v["shard"], format!("{i}/4"));
        assert!(out.join(format!("curate.shard-{i}-of-4.json")).is_file());
        owned.push(v["clips"].as_u64().unwrap());
        if i == 2 {
            // Three of four shards done: the merge refuses and writes nothing.
            let err = stderr_of(&curate(&["--merge-shards", "4"]));
            assert!(err.contains("shard 3/4 has not finished") && err.lines().count() == 1, "{err}");
            assert!(!out.join("report.json").exists() && !out.join("decisions.jsonl").exists());
        }
    }
    assert_eq!(owned.iter().sum::<u64>(), 10, "every clip in exactly one shard: {owned:?}");
    assert!(owned.iter().filter(|&&c| c > 0).count() >= 2, "the clips spread over shards: {owned:?}");
    // A merge with other settings than the shards ran with is refused in one line.
    let err = stderr_of(&curate(&["--merge-shards", "4", "--self-collision-depth", "0.5"]));
    assert!(err.contains("shard 0/4 was curated with another robot, curation configuration") && err.lines().count() == 1, "{err}");
    assert!(!out.join("report.json").exists());

    let merged = json(&curate(&["--merge-shards", "4", "--target-clips", "6"]));
    assert_eq!(merged["funnel"], single["funnel"]);
    assert_eq!(merged["selected"], single["selected"]);
    assert_same_tree(&single_dir, &out);
    for f in ["report.json", "decisions.jsonl", "coverage.png", "scores.png", "curate.fingerprint"] {
        assert!(out.join(f).is_file(), "{f}");
    }

    // A shard rerun resumes: nothing is redone.
    let v = json(&curate(&["--shard", "1/4"]));
    assert_eq!(v["resumed"], v["clips"]);
}

#[test]
fn suite_build_four_shards_merged_equal_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("suite");
    let build = |extra: &[&str]| {
        bodyhand()
            .args(["suite", "build", "--json", "--out", s(&out), "--per-regime", "1", "--spare", "0", "--seed", "5"])
            .args(["--seconds", "12", "--regimes", "manipulation,locomotion", "--mirror"])
            .args(extra)
            .output()
            .unwrap()
    };
    let single = json(&build(&[]));
    let single_dir: PathBuf = dir.path().join("single");
    std::fs::rename(&out, &single_dir).unwrap();

    let mut retargeted = 0;
    for i in 0..4 {
        let v = json(&build(&["--shard", &format!("{i}/4")]));
        assert_eq!(v["shard"], format!("{i}/4"));
        retargeted += v["retargeted"].as_u64().unwrap();
        if i == 0 {
            let err = stderr_of(&build(&["--merge-shards", "4"]));
            assert!(err.contains("shard 1/4 has not finished"), "{err}");
            assert!(!out.join("suite.json").exists());
        }
    }
    // Two regimes x two synthesized motions, each with its mirror.
    assert_eq!(retargeted, 8);
    let err = stderr_of(&build(&["--merge-shards", "4", "--self-collision-depth", "0.5"]));
    assert!(err.contains("was built with another seed"), "{err}");
    let merged = json(&build(&["--merge-shards", "4"]));
    assert_eq!(merged["motions"], single["motions"]);
    assert_same_tree(&single_dir, &out);
    assert!(out.join("suite.json").is_file() && out.join("corpus/manifest.json").is_file() && out.join("retarget/manifest.json").is_file());
}

#[test]
fn bad_curate_shard_arguments_are_refused() {
    let out =
        bodyhand().args(["curate", "--input", "crates", "--out", "/tmp/none", "--shard", "0/4", "--target-clips", "3"]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--target-clips") && err.contains("--shard"), "{err}");
}
