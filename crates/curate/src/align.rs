//! Stage: foot-height alignment. One constant root-height shift puts the soles of the
//! reliable double-support frames (every foot slow and near the clip's support
//! minimum) on the floor; the trajectory's own height variation is kept. Clips without
//! such frames, or with a sole still deeper than the limit after the shift, are rejected.

use crate::config::AlignConfig;
use crate::record::{Decision, Verdict};
use crate::replay::FootTrace;

pub const STAGE: &str = "align";

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((p / 100.0) * (v.len() - 1) as f64).round() as usize;
    v[i.min(v.len() - 1)]
}

/// Returns the decision and the root-height shift (m) to apply when not rejected.
pub fn align(trace: &FootTrace, fps: f64, cfg: &AlignConfig) -> (Decision, f64) {
    let feet = trace.low.len();
    let frames = trace.low.first().map_or(0, Vec::len);
    let slow: &Vec<Vec<bool>> =
        &(0..feet).map(|k| (0..frames).map(|f| trace.speed(k, f, fps, false) < cfg.support_speed_mps).collect()).collect();
    let mut slow_heights: Vec<f64> =
        (0..feet).flat_map(|k| (0..frames).filter(move |&f| slow[k][f]).map(move |f| trace.low[k][f])).collect();
    if slow_heights.is_empty() {
        return (Decision::new(STAGE, Verdict::Rejected, "no_reliable_support", &[("support_frames", 0.0)]), 0.0);
    }
    let floor = percentile(&mut slow_heights, cfg.support_min_percentile);
    let mut levels: Vec<f64> = (0..frames)
        .filter(|&f| (0..feet).all(|k| slow[k][f] && trace.low[k][f] <= floor + cfg.support_band_m))
        .map(|f| (0..feet).map(|k| trace.low[k][f]).sum::<f64>() / feet as f64)
        .collect();
    let need = ((cfg.min_support_s * fps).ceil() as usize).max(2);
    let support = levels.len();
    if support < need {
        let figs = [("support_frames", support as f64), ("needed_frames", need as f64), ("support_floor_m", floor)];
        return (Decision::new(STAGE, Verdict::Rejected, "no_reliable_support", &figs), 0.0);
    }
    let shift = -percentile(&mut levels, 50.0);
    let lowest = trace.low.iter().flatten().copied().fold(f64::INFINITY, f64::min);
    let penetration = (-(lowest + shift)).max(0.0);
    let figs = [("shift_m", shift), ("support_frames", support as f64), ("penetration_after_m", penetration), ("support_floor_m", floor)];
    if penetration > cfg.max_penetration_m {
        return (Decision::new(STAGE, Verdict::Rejected, "penetration", &figs), 0.0);
    }
    let verdict = if shift.abs() > 5e-4 { Verdict::Repaired } else { Verdict::Kept };
    (Decision::new(STAGE, verdict, if verdict == Verdict::Kept { "ok" } else { "height_shifted" }, &figs), shift)
}
