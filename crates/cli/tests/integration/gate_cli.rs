//! `bodyhand gate` as a user runs it: JSON summary keys, the plot is a PNG, regime labels
//! from a synthesized corpus's manifest, one-line errors naming the bad file.

use crate::common;
use common::bodyhand;

fn run_json(args: &[&str]) -> serde_json::Value {
    let out = bodyhand().args(args).output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn gate_summarizes_a_corpus_clip_and_plots_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    run_json(&["motion", "synth-corpus", "--out", d, "--per-regime", "1", "--seconds", "12", "--seed", "3", "--json"]);
    let plot = dir.path().join("plots/manip.png");
    let per_frame = dir.path().join("manip.gate.json");
    let clip = dir.path().join("manipulation-000.bvh");
    let v = run_json(&["gate", clip.to_str().unwrap(), "--json", "--plot", plot.to_str().unwrap(), "--out", per_frame.to_str().unwrap()]);
    for key in ["clip", "source", "config", "regime", "fps", "frames", "duration_s", "m_manip", "m_loco", "plot", "out"] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    for group in ["m_manip", "m_loco"] {
        for key in ["mean", "p10", "p90", "frac_above_0_75"] {
            let x = v[group][key].as_f64().unwrap_or_else(|| panic!("{group}.{key}: {v}"));
            assert!((0.0..=1.0).contains(&x), "{group}.{key} = {x}");
        }
        assert!(v[group]["p10"].as_f64() <= v[group]["p90"].as_f64());
    }
    assert_eq!(v["regime"], "manipulation");
    assert_eq!(v["fps"], 50.0);
    assert_eq!(v["frames"], 601);
    assert_eq!(v["plot"], plot.to_str().unwrap());
    // This clip's one event ends at 5.75 s (the next did not fit): about half of it is
    // manipulation, and the legs stay at the floor throughout.
    assert!(v["m_manip"]["mean"].as_f64().unwrap() > 0.62, "{v}");
    assert!(v["m_manip"]["p90"].as_f64().unwrap() > 0.95, "{v}");
    assert!(v["m_loco"]["mean"].as_f64().unwrap() < 0.55, "{v}");
    let png = std::fs::read(&plot).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(png.len() > 10_000, "a {} byte plot is too small to hold the curves", png.len());
    let frames: serde_json::Value = serde_json::from_slice(&std::fs::read(&per_frame).unwrap()).unwrap();
    assert_eq!(frames["frames"].as_array().unwrap().len(), 601);
    assert!(frames["frames"][300]["features"]["raw"]["workspace"].is_number());
    // No temporary files left beside the outputs.
    let stray: Vec<_> = std::fs::read_dir(dir.path().join("plots"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".tmp"))
        .collect();
    assert!(stray.is_empty());

    let walk = dir.path().join("locomotion-000.bvh");
    let v = run_json(&["gate", walk.to_str().unwrap(), "--json"]);
    assert_eq!(v["regime"], "locomotion");
    assert!(v["plot"].is_null());
    assert!(v["m_loco"]["mean"].as_f64().unwrap() > v["m_manip"]["mean"].as_f64().unwrap() + 0.15, "{v}");
}

#[test]
fn bad_inputs_fail_with_one_line_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.bvh");
    std::fs::write(&bad, "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n").unwrap();
    let plot = dir.path().join("never.png");
    let out = bodyhand().args(["gate", bad.to_str().unwrap(), "--json", "--plot", plot.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("broken.bvh"), "{err}");
    assert!(!plot.exists(), "no plot for a failed run");

    let cfg = dir.path().join("gate.toml");
    std::fs::write(&cfg, "[score]\nsmoothing = 2.0\n").unwrap();
    let clip = dir.path().join("walk.bvh");
    run_json(&["motion", "synth", "--regime", "locomotion", "--seconds", "4", "--out", clip.to_str().unwrap(), "--json"]);
    let out = bodyhand().args(["gate", clip.to_str().unwrap(), "--config", cfg.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("gate.toml") && err.contains("score.smoothing"), "{err}");
}
