//! The human-motion action gate (design.md §10.2-10.3). In: a 25-frame window of the
//! human reference at 50 Hz (15 past, the current frame, 9 future). Out: the residual
//! authority multipliers m^M (waist, arms, wrists, hands) and m^L (legs) in [floor, 1].
//!
//! Per group: features normalized with fixed bounds, a weighted mean g, a smoothstep over
//! [0, edge], exponential smoothing ḡ_t = ḡ_{t−1} + α (g_t − ḡ_{t−1}), then
//! m = floor + (1 − floor) ḡ (m = 0.5 + 0.5 ḡ at the default floor). The smoothed state starts at
//! the first step's value, so a clip or stream that opens mid-task gets its authority at
//! once rather than after a ramp.

use crate::config::GateConfig;
use crate::features::{FeatureScratch, FeatureValues, GateFeatures};
use crate::merge::GateMultipliers;
use bodyhand_motion::canonical::HumanFrame;

/// The gate window: `WINDOW` frames, `PAST` before the current one, `FUTURE` after it
/// (SONIC's 180 ms buffer), at `GATE_FPS` — the control grid's window.
pub use bodyhand_motion::timing::{CONTROL_HZ as GATE_FPS, WINDOW_FUTURE as FUTURE, WINDOW_LEN as WINDOW, WINDOW_PAST as PAST};

/// One step of the gate.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct GateOutput {
    /// Upper-body/hand multiplier.
    pub m_manip: f64,
    /// Leg multiplier.
    pub m_loco: f64,
    /// Raw (pre-smoothing) smoothstep score of the manipulation group.
    pub g_manip: f64,
    /// Raw (pre-smoothing) smoothstep score of the locomotion group.
    pub g_loco: f64,
    pub features: GateFeatures,
}

impl GateOutput {
    /// The two multipliers the merge applies.
    pub fn multipliers(&self) -> GateMultipliers {
        GateMultipliers { manip: self.m_manip, loco: self.m_loco }
    }
}

/// 3x² − 2x³ over [0, edge], clamped.
pub fn smoothstep(edge: f64, g: f64) -> f64 {
    let x = (g / edge).clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// A score of each group: manipulation (waist, arms, wrists, hands) and locomotion (legs).
#[derive(Debug, Clone, Copy, PartialEq)]
struct GroupScores {
    manip: f64,
    loco: f64,
}

/// The stateful gate: features, scores and the smoothed state of both groups.
#[derive(Debug, Clone)]
pub struct ActionGate {
    cfg: GateConfig,
    scratch: FeatureScratch,
    /// ḡ of both groups; None before the first step.
    smoothed: Option<GroupScores>,
}

impl ActionGate {
    /// `cfg` must satisfy [`GateConfig::validate`] (as every loaded config does).
    pub fn new(cfg: &GateConfig) -> ActionGate {
        debug_assert!(cfg.validate().is_ok(), "invalid gate config: {:?}", cfg.validate());
        ActionGate { cfg: *cfg, scratch: FeatureScratch::new(WINDOW), smoothed: None }
    }

    /// Forgets the smoothing state (a new clip or a reconnected stream).
    pub fn reset(&mut self) {
        self.smoothed = None;
    }

    /// One 50 Hz step on `window` (WINDOW frames, index PAST is the current frame).
    pub fn step(&mut self, window: &[HumanFrame]) -> GateOutput {
        assert_eq!(window.len(), WINDOW, "the action gate takes {WINDOW} frames ({PAST} past, current, {FUTURE} future)");
        self.step_with(|k| &window[k])
    }

    /// One step on the window `frame(0..WINDOW)`, for callers that index a longer clip.
    pub fn step_with<'a>(&mut self, frame: impl Fn(usize) -> &'a HumanFrame) -> GateOutput {
        let raw = self.scratch.measure(WINDOW, frame, self.cfg.locomotion.alternation_scale_m);
        let normalized = self.normalize(&raw);
        let (m, l) = (&self.cfg.manipulation, &self.cfg.locomotion);
        let manip = (m.workspace.weight * normalized.workspace
            + m.wrist_activity.weight * normalized.wrist_activity
            + m.finger_activity.weight * normalized.finger_activity
            + m.bimanual_proximity.weight * normalized.bimanual_proximity)
            / (m.workspace.weight + m.wrist_activity.weight + m.finger_activity.weight + m.bimanual_proximity.weight);
        let loco = (l.leg_range.weight * normalized.leg_range
            + l.foot_swing.weight * normalized.foot_swing
            + l.alternation.weight * normalized.alternation)
            / (l.leg_range.weight + l.foot_swing.weight + l.alternation.weight);
        let s = &self.cfg.score;
        let (g_manip, g_loco) = (smoothstep(s.smoothstep_edge, manip), smoothstep(s.smoothstep_edge, loco));
        let smoothed = match self.smoothed {
            None => GroupScores { manip: g_manip, loco: g_loco },
            Some(b) => GroupScores { manip: b.manip + s.smoothing * (g_manip - b.manip), loco: b.loco + s.smoothing * (g_loco - b.loco) },
        };
        self.smoothed = Some(smoothed);
        GateOutput {
            m_manip: s.floor + (1.0 - s.floor) * smoothed.manip,
            m_loco: s.floor + (1.0 - s.floor) * smoothed.loco,
            g_manip,
            g_loco,
            features: GateFeatures { raw, normalized },
        }
    }

    fn normalize(&self, raw: &FeatureValues) -> FeatureValues {
        let (m, l) = (&self.cfg.manipulation, &self.cfg.locomotion);
        FeatureValues {
            workspace: m.workspace.normalize(raw.workspace),
            wrist_activity: m.wrist_activity.normalize(raw.wrist_activity),
            finger_activity: m.finger_activity.normalize(raw.finger_activity),
            bimanual_proximity: m.bimanual_proximity.normalize(raw.bimanual_proximity),
            leg_range: l.leg_range.normalize(raw.leg_range),
            foot_swing: l.foot_swing.normalize(raw.foot_swing),
            alternation: l.alternation.normalize(raw.alternation),
        }
    }
}

/// The gate over a whole 50 Hz clip; windows at the clip's ends repeat its first or last
/// frame.
pub fn gate_clip(cfg: &GateConfig, frames: &[HumanFrame]) -> Vec<GateOutput> {
    if frames.is_empty() {
        return Vec::new();
    }
    let mut gate = ActionGate::new(cfg);
    let last = frames.len() as isize - 1;
    (0..frames.len() as isize).map(|t| gate.step_with(|k| &frames[(t + k as isize - PAST as isize).clamp(0, last) as usize])).collect()
}
