//! Stage: foot-height alignment. One constant root-height shift puts the soles of the
//! reliable double-support frames (every foot slow and near the clip's support
//! minimum) on the floor; the trajectory's own height variation is kept. Clips without
//! such frames, or with a sole still deeper than the limit after the shift, are rejected.

use crate::config::AlignConfig;
use crate::record::{Decision, Verdict};
use crate::replay::FootTrace;

pub const STAGE: &str = "align";

fn percentile(v: &mut [f64], p: f64) -> f64 {
    // Unstable: allocation-free, and under a total order it sorts exactly as a stable sort.
    v.sort_unstable_by(f64::total_cmp);
    let i = ((p / 100.0) * (v.len() - 1) as f64).round() as usize;
    v[i.min(v.len() - 1)]
}

/// Buffers [`align_with`] reuses, so a stream re-estimating its shift allocates nothing
/// once they have grown to its window.
#[derive(Debug, Default)]
pub struct AlignScratch {
    slow: Vec<Vec<bool>>,
    heights: Vec<f64>,
    levels: Vec<f64>,
}

/// Returns the decision and the root-height shift (m) to apply when not rejected.
pub fn align(trace: &FootTrace, fps: f64, cfg: &AlignConfig) -> (Decision, f64) {
    align_with(trace, fps, cfg, &mut AlignScratch::default())
}

/// What the alignment found, before it is written up as a [`Decision`] (which allocates).
enum Outcome {
    NoSupport { support: usize, need: usize, floor: Option<f64> },
    Penetration { shift: f64, support: usize, penetration: f64, floor: f64 },
    Shift { shift: f64, support: usize, penetration: f64, floor: f64 },
}

fn estimate_shift(trace: &FootTrace, fps: f64, cfg: &AlignConfig, scratch: &mut AlignScratch) -> Outcome {
    let feet = trace.low.len();
    let frames = trace.low.first().map_or(0, Vec::len);
    let AlignScratch { slow, heights, levels } = scratch;
    slow.resize_with(feet, Vec::new);
    for (k, s) in slow.iter_mut().enumerate() {
        s.clear();
        s.extend((0..frames).map(|f| trace.speed(k, f, fps, false) < cfg.support_speed_mps));
    }
    heights.clear();
    for k in 0..feet {
        heights.extend((0..frames).filter(|&f| slow[k][f]).map(|f| trace.low[k][f]));
    }
    let need = ((cfg.min_support_s * fps).ceil() as usize).max(2);
    if heights.is_empty() {
        return Outcome::NoSupport { support: 0, need, floor: None };
    }
    let floor = percentile(heights, cfg.support_min_percentile);
    levels.clear();
    levels.extend(
        (0..frames)
            .filter(|&f| (0..feet).all(|k| slow[k][f] && trace.low[k][f] <= floor + cfg.support_band_m))
            .map(|f| (0..feet).map(|k| trace.low[k][f]).sum::<f64>() / feet as f64),
    );
    let support = levels.len();
    if support < need {
        return Outcome::NoSupport { support, need, floor: Some(floor) };
    }
    let shift = -percentile(levels, 50.0);
    let lowest = trace.low.iter().flatten().copied().fold(f64::INFINITY, f64::min);
    let penetration = (-(lowest + shift)).max(0.0);
    if penetration > cfg.max_penetration_m {
        Outcome::Penetration { shift, support, penetration, floor }
    } else {
        Outcome::Shift { shift, support, penetration, floor }
    }
}

fn shift_figures(shift: f64, support: usize, penetration: f64, floor: f64) -> [(&'static str, f64); 4] {
    [("shift_m", shift), ("support_frames", support as f64), ("penetration_after_m", penetration), ("support_floor_m", floor)]
}

/// [`align`] with caller-owned buffers.
pub fn align_with(trace: &FootTrace, fps: f64, cfg: &AlignConfig, scratch: &mut AlignScratch) -> (Decision, f64) {
    match estimate_shift(trace, fps, cfg, scratch) {
        Outcome::NoSupport { floor: None, .. } => {
            (Decision::new(STAGE, Verdict::Rejected, "no_reliable_support", &[("support_frames", 0.0)]), 0.0)
        }
        Outcome::NoSupport { support, need, floor: Some(floor) } => {
            let figs = [("support_frames", support as f64), ("needed_frames", need as f64), ("support_floor_m", floor)];
            (Decision::new(STAGE, Verdict::Rejected, "no_reliable_support", &figs), 0.0)
        }
        Outcome::Penetration { shift, support, penetration, floor } => {
            let figs = shift_figures(shift, support, penetration, floor);
            (Decision::new(STAGE, Verdict::Rejected, "penetration", &figs), 0.0)
        }
        Outcome::Shift { shift, support, penetration, floor } => {
            let figs = shift_figures(shift, support, penetration, floor);
            let verdict = if shift.abs() > 5e-4 { Verdict::Repaired } else { Verdict::Kept };
            (Decision::new(STAGE, verdict, if verdict == Verdict::Kept { "ok" } else { "height_shifted" }, &figs), shift)
        }
    }
}

/// The same alignment for a motion that arrives frame by frame (the live loop): the
/// shift [`align`] would give the trailing `window` frames. Pushing a frame and
/// re-estimating allocate nothing.
#[derive(Debug)]
pub struct StreamingAlign {
    cfg: AlignConfig,
    fps: f64,
    window: usize,
    /// The trailing frames, oldest first.
    trace: FootTrace,
    scratch: AlignScratch,
}

impl StreamingAlign {
    pub fn new(cfg: &AlignConfig, fps: f64, feet: usize, window: usize) -> StreamingAlign {
        let window = window.max(2);
        let trace = FootTrace {
            low: (0..feet).map(|_| Vec::with_capacity(window)).collect(),
            centre: (0..feet).map(|_| Vec::with_capacity(window)).collect(),
        };
        let scratch = AlignScratch {
            slow: (0..feet).map(|_| Vec::with_capacity(window)).collect(),
            heights: Vec::with_capacity(feet * window),
            levels: Vec::with_capacity(window),
        };
        StreamingAlign { cfg: cfg.clone(), fps, window, trace, scratch }
    }

    /// Forgets every frame (a new session, or the stream jumped).
    pub fn reset(&mut self) {
        self.trace.low.iter_mut().for_each(Vec::clear);
        self.trace.centre.iter_mut().for_each(Vec::clear);
    }

    /// Appends one frame: per foot, the sole height and the sole centre.
    pub fn push(&mut self, low: &[f64], centre: &[[f64; 3]]) {
        let full = self.trace.low.first().is_some_and(|l| l.len() == self.window);
        for (k, (l, c)) in self.trace.low.iter_mut().zip(&mut self.trace.centre).enumerate() {
            if full {
                l.rotate_left(1);
                c.rotate_left(1);
                l[self.window - 1] = low[k];
                c[self.window - 1] = centre[k];
            } else {
                l.push(low[k]);
                c.push(centre[k]);
            }
        }
    }

    /// The shift for the frames held, or None where [`align`] would reject them (no
    /// reliable double support yet, or a sole too deep after the shift).
    pub fn estimate(&mut self) -> Option<f64> {
        match estimate_shift(&self.trace, self.fps, &self.cfg, &mut self.scratch) {
            Outcome::Shift { shift, .. } => Some(shift),
            Outcome::NoSupport { .. } | Outcome::Penetration { .. } => None,
        }
    }
}
