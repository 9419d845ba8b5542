//! Geometry reward gates at hand-computed distances, and the gate TOML: the shipped file
//! equals the defaults, bad files fail naming the file and the key.

use crate::common;

use bodyhand_coordination::config::DistanceBand;
use bodyhand_coordination::reward_gates::{close_gate, far_gate, gate_distances};
use bodyhand_coordination::{reward_gates, GateConfig, RewardGateConfig};
use bodyhand_motion::canonical::HumanFrame;
use bodyhand_motion::synth::Regime;
use std::path::Path;

fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// A real frame with the left hand a copy of the right shifted `tips` along y (so every
/// pair of corresponding fingertips is `tips` apart) and the wrists `wrists` apart.
fn frame_with(tips: f64, wrists: f64) -> HumanFrame {
    let mut f = common::clip50(Regime::LowActivity, 2.0, 0).frames[0].clone();
    f.hands[0].keypoints = f.hands[1].keypoints.map(|p| [p[0], p[1] + tips, p[2]]);
    let r = f.body_pos[21];
    f.body_pos[20] = [r[0] + wrists * 0.6, r[1] + wrists * 0.8, r[2]];
    f
}

#[test]
fn tips_gate_is_a_logistic_through_ten_to_twenty_centimetres() {
    let cfg = RewardGateConfig::default();
    for (d, want) in [(0.10, 0.95), (0.15, 0.5), (0.20, 0.05)] {
        let g = reward_gates(&cfg, &frame_with(d, 0.3));
        assert!((g.interhand_tips - want).abs() < 1e-9, "tips at {d} m: {}", g.interhand_tips);
    }
    let g = |d| reward_gates(&cfg, &frame_with(d, 0.3)).interhand_tips;
    assert!(g(0.0) > 0.99 && g(0.5) < 1e-4);
    assert!(g(0.12) > g(0.13) && g(0.13) > g(0.17));
}

#[test]
fn wrist_gates_are_logistics_through_twenty_to_forty_centimetres() {
    let cfg = RewardGateConfig::default();
    for (d, close, far) in [(0.20, 0.95, 0.05), (0.30, 0.5, 0.5), (0.40, 0.05, 0.95)] {
        let f = frame_with(0.15, d);
        assert!((gate_distances(&f).inter_wrist_m - d).abs() < 1e-12);
        let g = reward_gates(&cfg, &f);
        assert!((g.inter_wrist - close).abs() < 1e-9, "wrists at {d} m: close gate {}", g.inter_wrist);
        assert!((g.wrist_dir_far - far).abs() < 1e-9, "wrists at {d} m: far gate {}", g.wrist_dir_far);
        assert!((g.inter_wrist + g.wrist_dir_far - 1.0).abs() < 1e-12);
    }
    // Hand-computed slope: k = 2 ln 19 / 0.2 m; at 0.25 m the close gate is 1/(1+e^{-k/20}).
    let k = 2.0 * 19f64.ln() / 0.2;
    let band = DistanceBand { lo_m: 0.2, hi_m: 0.4 };
    assert!((close_gate(&band, 0.95, 0.25) - 1.0 / (1.0 + (-k * 0.05).exp())).abs() < 1e-12);
    assert!((far_gate(&band, 0.95, 0.35) - close_gate(&band, 0.95, 0.25)).abs() < 1e-12);
}

#[test]
fn reward_gates_read_human_distances_on_real_clips() {
    let cfg = RewardGateConfig::default();
    // Hanging arms: hands far apart, close gates off, far gate on.
    let rest = &common::clip50(Regime::Locomotion, 4.0, 0).frames[0];
    let g = reward_gates(&cfg, rest);
    assert!(g.interhand_tips < 0.01 && g.inter_wrist < 0.2 && g.wrist_dir_far > 0.8, "{g:?}");
    // A close-bimanual clip brings the fingertips together at some point.
    let clip = common::clip50(Regime::CloseBimanual, 6.0, 1);
    let max_tips = clip.frames.iter().map(|f| reward_gates(&cfg, f).interhand_tips).fold(0.0, f64::max);
    assert!(max_tips > 0.9, "closest fingertip gate {max_tips}");
}

#[test]
fn shipped_gate_toml_equals_the_defaults() {
    let cfg = GateConfig::load(repo().join("configs/gate.toml")).unwrap();
    assert_eq!(cfg, GateConfig::default());
    GateConfig::default().validate().unwrap();
}

#[test]
fn partial_files_override_only_what_they_name() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("g.toml");
    std::fs::write(&p, "[score]\nsmoothing = 0.5\n[manipulation.workspace]\nlo = 0.2\nhi = 0.6\nweight = 1.0\n").unwrap();
    let cfg = GateConfig::load(&p).unwrap();
    assert_eq!(cfg.score.smoothing, 0.5);
    assert_eq!(cfg.manipulation.workspace.hi, 0.6);
    assert_eq!(cfg.locomotion, GateConfig::default().locomotion);
}

#[test]
fn bad_gate_files_fail_naming_the_file_and_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("[locomotion.foot_swing]\nlo = 0.05\nhi = 0.01\nweight = 1.0\n", "locomotion.foot_swing"),
        ("[score]\nsmoothing = 1.5\n", "score.smoothing"),
        ("[score]\nsmothing = 0.2\n", "smothing"),
        ("[reward_gates.inter_wrist]\nlo_m = 0.4\nhi_m = 0.2\n", "reward_gates.inter_wrist"),
        ("[manipulation.bimanual_proximity]\nnear_m = 0.3\nfar_m = 0.1\nweight = 1.0\n", "bimanual_proximity"),
        ("[score\n", "invalid gate config"),
    ];
    for (i, (text, key)) in cases.iter().enumerate() {
        let p = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&p, text).unwrap();
        let e = GateConfig::load(&p).unwrap_err().to_string();
        assert!(e.contains(&p.display().to_string()) && e.contains(key), "{text:?} -> {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    let missing = dir.path().join("missing.toml");
    let e = GateConfig::load(&missing).unwrap_err().to_string();
    assert!(e.contains("missing.toml") && e.contains("cannot read"), "{e}");
}
