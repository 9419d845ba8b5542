//! Stage: geometric validation — frame-wise post-IK target errors against per-class limits.

use crate::config::GeometricConfig;
use crate::record::{Decision, Verdict};
use bodyhand_retarget::RetargetedClip;

pub const STAGE: &str = "geometric";

fn pos_limit(cfg: &GeometricConfig, name: &str) -> f64 {
    if name.contains("root") || name.contains("pelvis") {
        cfg.root_pos_m
    } else if name.contains("head") {
        cfg.head_pos_m
    } else if name.contains("wrist") {
        cfg.wrist_pos_m
    } else if name.contains("ankle") {
        cfg.ankle_pos_m
    } else {
        cfg.other_pos_m
    }
}

/// Rejects a clip when more than `max_bad_fraction` of its frames have an effector
/// beyond its position or orientation limit; the figures name the worst effector.
pub fn validate(clip: &RetargetedClip, cfg: &GeometricConfig) -> Decision {
    let names = &clip.meta.effectors;
    let limits: Vec<f64> = names.iter().map(|n| pos_limit(cfg, n)).collect();
    let t = clip.frames().max(1);
    let mut bad_frames = 0usize;
    let mut bad_per_effector = vec![0usize; names.len()];
    let (mut max_pos, mut max_ori) = (0.0f64, 0.0f64);
    for (pe, oe) in clip.pos_err.iter().zip(&clip.ori_err) {
        let mut bad = false;
        for k in 0..names.len() {
            max_pos = max_pos.max(pe[k]);
            max_ori = max_ori.max(oe[k]);
            if pe[k] > limits[k] || oe[k] > cfg.ori_rad {
                bad_per_effector[k] += 1;
                bad = true;
            }
        }
        bad_frames += bad as usize;
    }
    let fraction = bad_frames as f64 / t as f64;
    let worst = (0..names.len()).max_by_key(|&k| bad_per_effector[k]).unwrap_or(0);
    let figures = [
        ("bad_frame_fraction", fraction),
        ("max_pos_err_m", max_pos),
        ("max_ori_err_rad", max_ori),
        ("worst_effector_bad_fraction", bad_per_effector.get(worst).copied().unwrap_or(0) as f64 / t as f64),
    ];
    if fraction > cfg.max_bad_fraction {
        Decision::new(STAGE, Verdict::Rejected, format!("target_error:{}", names.get(worst).map(String::as_str).unwrap_or("?")), &figures)
    } else {
        Decision::new(STAGE, Verdict::Kept, "ok", &figures)
    }
}
