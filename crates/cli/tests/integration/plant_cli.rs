//! `bodyhand suite build`, `bodyhand eval` and `bodyhand bench sim` as a user runs them.

use std::collections::HashSet;
use std::path::Path;

use crate::common;
use common::{bodyhand, json};

fn seeds(dir: &Path) -> HashSet<u64> {
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("suite.json")).unwrap()).unwrap();
    m["motions"].as_array().unwrap().iter().map(|x| x["seed"].as_u64().unwrap()).collect()
}

fn motion_names(dir: &Path) -> Vec<String> {
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("suite.json")).unwrap()).unwrap();
    m["motions"].as_array().unwrap().iter().map(|x| x["name"].as_str().unwrap().to_string()).collect()
}

#[test]
fn suite_eval_and_bench_sim_on_a_small_suite() {
    let dir = tempfile::tempdir().unwrap();
    let suite = dir.path().join("suite");
    let s = suite.to_str().unwrap();
    let v = json(&bodyhand().args(["suite", "build", "--out", s, "--per-regime", "1", "--spare", "2", "--json"]).output().unwrap());
    assert_eq!(v["corpus_seed"], 9001, "the documented benchmark seed");
    assert!(v["motions"].as_u64().unwrap() >= 4, "{v:#}");

    let e = json(&bodyhand().args(["eval", "--suite", s, "--replicas", "2", "--tracking", "--json"]).output().unwrap());
    let off = &e["conditions"]["residual-off"];
    for k in ["root_xy_m", "root_ori_deg", "wrist_dist_cm", "wrist_rot_deg", "interhand_tips_cm", "thumb_tips_cm", "success_rate"] {
        assert!(off[k].as_f64().is_some_and(f64::is_finite), "{k}: {off:#}");
        assert!(off["per_regime"].as_object().unwrap().values().all(|r| r[k].as_f64().is_some()), "{k} per regime");
    }
    assert!(off["raw_sat_pct"].is_null(), "Residual Off has no saturation");
    assert!(off["success_rate"].as_f64().unwrap() >= 0.95, "{off:#}");

    // A rerun recording of one episode: written whole, or not at all; a build without
    // the rerun feature refuses before it evaluates anything.
    let rrd = dir.path().join("episode.rrd");
    if cfg!(feature = "rerun") {
        let r = json(
            &bodyhand().args(["eval", "--suite", s, "--replicas", "1", "--record", rrd.to_str().unwrap(), "--json"]).output().unwrap(),
        );
        let frames = r["recording"]["frames"].as_u64().unwrap();
        assert!(frames > 100, "{r:#}");
        let bytes = std::fs::read(&rrd).unwrap();
        assert_eq!(&bytes[..4], b"RRF2", "a rerun .rrd file");
        assert!(bytes.len() as u64 > 200 * frames, "{} bytes for {frames} frames", bytes.len());
    } else {
        let out = bodyhand().args(["eval", "--suite", s, "--replicas", "1", "--record", rrd.to_str().unwrap(), "--json"]).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && out.stdout.is_empty(), "{err}");
        assert!(err.contains("episode.rrd") && err.contains("--features rerun") && err.trim().lines().count() == 1, "{err}");
        assert!(!rrd.exists());
    }
    // A CSV trace of one walk at harness 0 (the reference tracker falls there): one row
    // per frame from the reset on, and the row that ends it names the test its own
    // columns fail.
    let csv = dir.path().join("walk.csv");
    let walk = motion_names(&suite).into_iter().find(|n| n.starts_with("locomotion")).unwrap();
    let r = json(
        &bodyhand()
            .args([
                "eval",
                "--suite",
                s,
                "--replicas",
                "1",
                "--harness",
                "0",
                "--trace",
                csv.to_str().unwrap(),
                "--record-motion",
                &walk,
                "--json",
            ])
            .output()
            .unwrap(),
    );
    assert_eq!(r["trace"]["motion"], walk.as_str());
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header, bodyhand_plant::trace::COLUMNS);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len() as u64, r["trace"]["rows"].as_u64().unwrap());
    assert!(rows.iter().enumerate().all(|(i, row)| row.len() == header.len() && row[1] == i.to_string()), "one row per frame");
    let col = |row: &Vec<&str>, name: &str| row[header.iter().position(|h| *h == name).unwrap()].parse::<f64>().unwrap();
    let last = rows.last().unwrap();
    let (root, height, distal) = (col(last, "root_err_m"), col(last, "root_height_err_m"), col(last, "distal_height_err_m"));
    let (root_limit, distal_limit) = (col(last, "root_limit_m"), col(last, "distal_limit_m"));
    let end = header.iter().position(|h| *h == "termination").unwrap();
    match last[end] {
        "root_height" => assert!(height > root_limit, "{last:?}"),
        "distal_height" => assert!(height <= root_limit && distal > distal_limit, "{last:?}"),
        "root_position" => assert!(root > root_limit && height <= root_limit && distal <= distal_limit, "{last:?}"),
        other => panic!("the walk should end on a termination test, got '{other}'"),
    }
    let within = |row: &Vec<&str>| {
        col(row, "root_err_m") <= col(row, "root_limit_m") && col(row, "distal_height_err_m") <= col(row, "distal_limit_m")
    };
    assert!(rows[..rows.len() - 1].iter().all(|row| row[end].is_empty() && within(row)));
    assert!(rows.iter().all(|row| col(row, "push_m_s") == 0.0), "no kicks without --pushes");
    // With --pushes (harnessed, so the walk lasts), the kicks show where they land: every
    // 1-3 s, each at most 0.5 m/s per horizontal axis.
    let pushed = dir.path().join("pushed.csv");
    let args = ["eval", "--suite", s, "--replicas", "1", "--pushes", "--trace", pushed.to_str().unwrap(), "--record-motion", &walk];
    assert!(bodyhand().args(args).output().unwrap().status.success());
    let text = std::fs::read_to_string(&pushed).unwrap();
    let pushed_rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let kicks: Vec<(usize, f64)> = pushed_rows.iter().map(|row| col(row, "push_m_s")).enumerate().filter(|(_, k)| *k > 0.0).collect();
    assert!(!kicks.is_empty() && kicks.iter().all(|(_, k)| *k <= 0.5 * 2f64.sqrt() + 1e-3), "{kicks:?}");
    assert!(kicks.windows(2).all(|w| (50..=150).contains(&(w[1].0 - w[0].0))), "kicks 1-3 s apart: {kicks:?}");
    let out = bodyhand().args(["eval", "--suite", s, "--record-motion", &walk]).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--trace"));

    let out = bodyhand().args(["eval", "--suite", s, "--record", "/nonexistent-dir/e.rrd"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent-dir"));

    let b = json(&bodyhand().args(["bench", "sim", "--suite", s, "--seconds", "1", "--envs", "4", "--json"]).output().unwrap());
    for k in ["plant_steps_per_s", "raw_steps_per_s", "ratio"] {
        assert!(b[k].as_f64().is_some_and(|x| x > 0.0), "{k}: {b:#}");
    }

    // A learned condition without its trained run is one clear error.
    let out = bodyhand().args(["eval", "--suite", s, "--conditions", "full", "--runs", dir.path().to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("policy.onnx") && err.lines().count() <= 2, "{err}");

    // The training corpus command documented in configs/residual.toml draws other seeds.
    let train = dir.path().join("train");
    let t = train.to_str().unwrap();
    let train_args = |out: &str| -> Vec<String> {
        [
            "suite",
            "build",
            "--out",
            out,
            "--per-regime",
            "1",
            "--seed",
            "1234",
            "--regimes",
            "manipulation,close-bimanual",
            "--mirror",
            "--spare",
            "2",
            "--json",
        ]
        .map(String::from)
        .to_vec()
    };
    json(&bodyhand().args(train_args(t)).output().unwrap());
    let (a, b) = (seeds(&suite), seeds(&train));
    assert!(!a.is_empty() && !b.is_empty());
    assert!(a.is_disjoint(&b), "suite and training corpus share seeds: {:?}", a.intersection(&b).collect::<Vec<_>>());

    // The same folder with another seed is refused in one line.
    let other = bodyhand()
        .args([
            "suite",
            "build",
            "--out",
            t,
            "--per-regime",
            "1",
            "--seed",
            "77",
            "--regimes",
            "manipulation,close-bimanual",
            "--mirror",
            "--spare",
            "2",
        ])
        .output()
        .unwrap();
    assert!(!other.status.success());
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(err.contains("another seed") && err.lines().count() == 1, "{err}");

    // SIGKILL at seeded points of the build (after a seeded number of clips have been
    // retargeted, plus a seeded delay: retargeting or curation), then a rerun: the clips
    // retargeted before it are kept, not redone, and the whole folder is what the
    // uninterrupted build wrote (arrays bit for bit, text but for the folder's own path).
    let killed = dir.path().join("killed").join("train");
    let k = killed.to_str().unwrap();
    let args = train_args(k);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let retargeted = |d: &Path| common::retargeted_inodes(&d.join("retarget")).len();
    let interrupted = common::kill_at_seeded_points(&args, || retargeted(&killed), 5, 2, 1..=3, 300);
    assert!(interrupted > 0, "no kill interrupted the build");
    let kept = common::retargeted_inodes(&killed.join("retarget"));
    assert!(!kept.is_empty(), "the kills came after some clips were retargeted");
    json(&bodyhand().args(&args).output().unwrap());
    let after = common::retargeted_inodes(&killed.join("retarget"));
    for (name, inode) in &kept {
        assert_eq!(after.get(name), Some(inode), "{name}: retargeted before the kill, redone by the rerun");
    }
    let manifest: serde_json::Value = serde_json::from_slice(&std::fs::read(killed.join("retarget/manifest.json")).unwrap()).unwrap();
    let resumed = manifest["clips"].as_array().unwrap().iter().filter(|c| c["resumed"] == true).count();
    assert_eq!(resumed, kept.len(), "the rerun's manifest lists the kept clips as resumed");
    common::assert_same_tree(&train, &killed);
}

#[test]
fn benchmark_and_training_seed_streams_are_disjoint_at_scale() {
    use bodyhand_motion::synth::{clip_seed, Regime};
    let draw = |corpus: u64| -> HashSet<u64> { Regime::ALL.iter().flat_map(|r| (0..500).map(move |i| clip_seed(corpus, *r, i))).collect() };
    // The corpus seeds the training configs document (`--seed N` in their comments).
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let documented = |file: &str| -> u64 {
        let text = std::fs::read_to_string(root.join("configs").join(file)).unwrap();
        let at = text.find("--seed ").unwrap_or_else(|| panic!("{file} documents no corpus seed"));
        text[at + 7..].split_whitespace().next().unwrap().parse().unwrap()
    };
    let suite = draw(9001);
    for file in ["residual.toml", "tracker.toml"] {
        let seed = documented(file);
        assert_ne!(seed, 9001, "{file}");
        assert!(suite.is_disjoint(&draw(seed)), "{file}: corpus seed {seed} shares clip seeds with the benchmark suite");
    }
}

#[test]
fn bad_suite_is_one_error_line() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("suite.json"), b"{not json").unwrap();
    let out = bodyhand().args(["eval", "--suite", dir.path().to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("suite.json") && err.lines().count() == 1, "{err}");
}
