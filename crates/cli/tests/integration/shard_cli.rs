//! `bodyhand retarget --shard I/N` and `--merge-shards N` as a cluster job runs them: four
//! shards into one folder, merged, against one process over the same corpus, byte for byte.

use std::path::{Path, PathBuf};

use crate::common;
use common::{bodyhand, json};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every file of `dir` (name -> bytes), shard manifests left out.
fn files(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| !p.file_name().unwrap().to_str().unwrap().starts_with("manifest.shard-"))
        .map(|p| (p.file_name().unwrap().to_str().unwrap().to_string(), std::fs::read(&p).unwrap()))
        .collect()
}

#[test]
fn four_shards_merged_equal_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let corpus = dir.path().join("corpus");
    bodyhand_motion::synth::synth_corpus(&corpus, 2, 77, 12.0, |_| {}).unwrap();
    let calib = dir.path().join("calib.json");
    json(&bodyhand().args(["calibrate", "--json", "--out", s(&calib)]).output().unwrap());
    let retarget = |out: &PathBuf, extra: &[&str]| {
        let mut c = bodyhand();
        c.args(["retarget", "--json", "--calib", s(&calib), "--input", s(&corpus), "--out", s(out), "--export", "beyondmimic"]).args(extra);
        c.output().unwrap()
    };
    let single = dir.path().join("single");
    let v = json(&retarget(&single, &[]));
    let total = v["clips"].as_u64().unwrap();
    assert_eq!(total, 10);

    let sharded = dir.path().join("sharded");
    let mut counts = Vec::new();
    for i in 0..4 {
        let v = json(&retarget(&sharded, &["--shard", &format!("{i}/4")]));
        assert_eq!(v["shard"], format!("{i}/4"));
        assert!(sharded.join(format!("manifest.shard-{i}-of-4.json")).is_file());
        counts.push(v["clips"].as_u64().unwrap());
        if i == 2 {
            // Three of four shards done: the merge refuses and writes nothing.
            let out = bodyhand().args(["retarget", "--input", s(&corpus), "--out", s(&sharded), "--merge-shards", "4"]).output().unwrap();
            assert!(!out.status.success());
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(err.contains("shard 3/4 has not finished"), "{err}");
            assert!(!sharded.join("manifest.json").exists());
        }
    }
    assert_eq!(counts.iter().sum::<u64>(), total, "every clip in exactly one shard: {counts:?}");
    assert!(counts.iter().filter(|&&c| c > 0).count() >= 2, "the clips spread over shards: {counts:?}");
    let v = json(
        &bodyhand().args(["retarget", "--json", "--input", s(&corpus), "--out", s(&sharded), "--merge-shards", "4"]).output().unwrap(),
    );
    assert_eq!(v["clips"].as_u64().unwrap(), total);

    let (a, b) = (files(&single), files(&sharded));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        assert!(bytes == &b[name], "{name} differs between the single run and the merged shards");
    }
    assert!(a.contains_key("manifest.json") && a.keys().filter(|k| k.ends_with(".motion.npz")).count() == 10);

    // A shard rerun resumes: nothing is redone, the manifest says so.
    let v = json(&retarget(&sharded, &["--shard", "1/4"]));
    assert_eq!(v["resumed"], v["clips"]);
}

#[test]
fn bad_shard_arguments_are_one_error_line() {
    let out =
        bodyhand().args(["retarget", "--calib", "x.json", "--input", "crates", "--out", "/tmp/none", "--shard", "4/4"]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("expected I/N with 0 <= I < N"), "{err}");
}
