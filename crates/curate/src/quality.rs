//! Stage: quality screening. Four diagnostics from MuJoCo kinematic replay and finite
//! differences — contact-foot sliding, joint speed, self-collision, jerk — each divided
//! by its limit; the clip score is their weighted RMS (so one metric about twice its
//! limit, or several near theirs, fail the clip), rejected above `max_score` with the
//! largest contributor as the reason.

use crate::config::QualityConfig;
use crate::record::{Decision, Verdict};
use crate::replay::{FootTrace, Replay};

pub const STAGE: &str = "quality";

fn p(v: &mut [f64], pct: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[(((pct / 100.0) * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)]
}

/// The four raw diagnostics of one clip.
#[derive(Debug, Clone, Copy)]
pub struct Diagnostics {
    pub slide_p90_mps: f64,
    pub joint_speed_p99_rps: f64,
    pub collision_fraction: f64,
    pub max_self_penetration_m: f64,
    pub jerk_p99_rps3: f64,
}

/// `trace` must describe `qpos` already height-aligned (soles at the floor when in support).
pub fn diagnose(
    qpos: &[Vec<f64>],
    fps: f64,
    joint_adrs: &[usize],
    trace: &FootTrace,
    replay: &mut Replay,
    cfg: &QualityConfig,
) -> Diagnostics {
    let t = qpos.len();
    let mut slide = Vec::with_capacity(t * trace.low.len());
    for k in 0..trace.low.len() {
        for f in 0..t {
            if trace.low[k][f] < cfg.contact_height_m {
                slide.push(trace.speed(k, f, fps, true));
            }
        }
    }
    let mut speed = Vec::with_capacity(t);
    for f in 1..t {
        speed.push(joint_adrs.iter().map(|&a| (qpos[f][a] - qpos[f - 1][a]).abs() * fps).fold(0.0, f64::max));
    }
    let mut jerk = Vec::with_capacity(t);
    let stride = if cfg.jerk_rate_hz > 0.0 { ((fps / cfg.jerk_rate_hz).round() as usize).clamp(1, 64) } else { 1 };
    let rate = fps / stride as f64;
    let f3 = rate * rate * rate;
    for f in 3 * stride..t {
        let s = stride;
        jerk.push(
            joint_adrs
                .iter()
                .map(|&a| (qpos[f][a] - 3.0 * qpos[f - s][a] + 3.0 * qpos[f - 2 * s][a] - qpos[f - 3 * s][a]).abs() * f3)
                .fold(0.0, f64::max),
        );
    }
    let (mut hits, mut deepest) = (0usize, 0.0f64);
    for q in qpos {
        let d = replay.self_penetration(q);
        deepest = deepest.max(d);
        hits += (d > cfg.collision_depth_m) as usize;
    }
    Diagnostics {
        slide_p90_mps: p(&mut slide, 90.0),
        joint_speed_p99_rps: p(&mut speed, 99.0),
        collision_fraction: hits as f64 / t.max(1) as f64,
        max_self_penetration_m: deepest,
        jerk_p99_rps3: p(&mut jerk, 99.0),
    }
}

/// Score (weighted RMS of metric/limit) and the name of the largest contributor.
pub fn score(d: &Diagnostics, cfg: &QualityConfig) -> (f64, &'static str) {
    let terms = [
        ("foot_sliding", cfg.weight_slide, d.slide_p90_mps / cfg.slide_mps),
        ("joint_velocity", cfg.weight_velocity, d.joint_speed_p99_rps / cfg.joint_velocity_rps),
        ("self_collision", cfg.weight_collision, d.collision_fraction / cfg.collision_fraction),
        ("jerk", cfg.weight_jerk, d.jerk_p99_rps3 / cfg.jerk_rps3),
    ];
    let wsum: f64 = terms.iter().map(|t| t.1).sum::<f64>().max(1e-12);
    let s = (terms.iter().map(|t| t.1 * t.2 * t.2).sum::<f64>() / wsum).sqrt();
    let worst = terms.iter().max_by(|a, b| (a.1 * a.2 * a.2).total_cmp(&(b.1 * b.2 * b.2))).map_or("none", |t| t.0);
    (s, worst)
}

pub fn screen(d: &Diagnostics, cfg: &QualityConfig) -> Decision {
    let (s, worst) = score(d, cfg);
    let figs = [
        ("score", s),
        ("foot_slide_p90_mps", d.slide_p90_mps),
        ("joint_speed_p99_rps", d.joint_speed_p99_rps),
        ("self_collision_fraction", d.collision_fraction),
        ("max_self_penetration_m", d.max_self_penetration_m),
        ("jerk_p99_rps3", d.jerk_p99_rps3),
    ];
    if s > cfg.max_score {
        Decision::new(STAGE, Verdict::Rejected, worst, &figs)
    } else {
        Decision::new(STAGE, Verdict::Kept, "ok", &figs)
    }
}
