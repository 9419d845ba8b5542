//! `bodyhand suite build`, `bodyhand eval` and `bodyhand bench sim` as a user runs them.

use std::collections::HashSet;
use std::path::Path;
use std::process::Command;

fn bodyhand() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_bodyhand"));
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
    c
}

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn seeds(dir: &Path) -> HashSet<u64> {
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("suite.json")).unwrap()).unwrap();
    m["motions"].as_array().unwrap().iter().map(|x| x["seed"].as_u64().unwrap()).collect()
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

    // A rerun recording of one episode: written whole, or not at all.
    let rrd = dir.path().join("episode.rrd");
    let r = json(&bodyhand().args(["eval", "--suite", s, "--replicas", "1", "--record", rrd.to_str().unwrap(), "--json"]).output().unwrap());
    let frames = r["recording"]["frames"].as_u64().unwrap();
    assert!(frames > 100, "{r:#}");
    let bytes = std::fs::read(&rrd).unwrap();
    assert_eq!(&bytes[..4], b"RRF2", "a rerun .rrd file");
    assert!(bytes.len() as u64 > 200 * frames, "{} bytes for {frames} frames", bytes.len());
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
    json(&bodyhand().args(["suite", "build", "--out", t, "--per-regime", "1", "--seed", "1234", "--regimes", "manipulation,close-bimanual", "--mirror", "--spare", "2", "--json"]).output().unwrap());
    let (a, b) = (seeds(&suite), seeds(&train));
    assert!(!a.is_empty() && !b.is_empty());
    assert!(a.is_disjoint(&b), "suite and training corpus share seeds: {:?}", a.intersection(&b).collect::<Vec<_>>());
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
