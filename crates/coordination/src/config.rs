//! Gate constants (design.md §10.3-10.4): feature bounds and weights of the action gate, its score
//! shaping, and the distance bands of the geometry reward gates. `configs/gate.toml`
//! holds the same values as the `Default` impls and documents each one; a TOML may
//! override any subset.

use bodyhand_fileio::InvalidSetting;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Why a gate configuration could not be used; every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum GateConfigError {
    // The io error is the `source`, printed after this line in the error chain.
    #[error("{path}: cannot read gate config")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path}: invalid gate config: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: invalid gate config: {setting}")]
    Invalid { path: PathBuf, setting: InvalidSetting },
}

/// A feature normalized linearly from `lo` (0) to `hi` (1), clamped, and its weight in
/// its group's weighted mean.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureBand {
    pub lo: f64,
    pub hi: f64,
    pub weight: f64,
}

impl FeatureBand {
    /// `value` mapped to [0, 1].
    pub fn normalize(&self, value: f64) -> f64 {
        ((value - self.lo) / (self.hi - self.lo)).clamp(0.0, 1.0)
    }
}

/// Bimanual proximity: 1 when the wrists are `near_m` apart or closer, 0 from `far_m`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProximityBand {
    pub near_m: f64,
    pub far_m: f64,
    pub weight: f64,
}

impl ProximityBand {
    pub fn normalize(&self, distance: f64) -> f64 {
        ((self.far_m - distance) / (self.far_m - self.near_m)).clamp(0.0, 1.0)
    }
}

/// Manipulation features: bounds in metres, the workspace in arm lengths.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ManipulationConfig {
    /// Window mean of the larger wrist offset from its hanging position below the
    /// shoulder, root frame, in the subject's arm lengths (unitless).
    pub workspace: FeatureBand,
    /// Larger of the two wrists' P90−P10 range norms, root frame (m).
    pub wrist_activity: FeatureBand,
    /// Largest P90−P10 range of a fingertip-to-wrist distance (m).
    pub finger_activity: FeatureBand,
    /// P10 of the inter-wrist distance over the window (m).
    pub bimanual_proximity: ProximityBand,
}

impl Default for ManipulationConfig {
    fn default() -> Self {
        ManipulationConfig {
            workspace: FeatureBand { lo: 0.25, hi: 0.55, weight: 0.45 },
            wrist_activity: FeatureBand { lo: 0.04, hi: 0.20, weight: 0.15 },
            finger_activity: FeatureBand { lo: 0.005, hi: 0.03, weight: 0.15 },
            bimanual_proximity: ProximityBand { near_m: 0.15, far_m: 0.35, weight: 0.25 },
        }
    }
}

/// Locomotion features: bounds in metres, alternation unitless.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocomotionConfig {
    /// Largest P90−P10 range norm of a knee or ankle relative to the pelvis, root frame (m).
    pub leg_range: FeatureBand,
    /// Larger P90−P10 range of the two ankle heights (m).
    pub foot_swing: FeatureBand,
    /// Negated left–right correlation of the ankles' forward offsets.
    pub alternation: FeatureBand,
    /// Regularizing amplitude (m) of that correlation, so that millimetre sway while
    /// standing cannot look like perfect alternation.
    pub alternation_scale_m: f64,
}

impl Default for LocomotionConfig {
    fn default() -> Self {
        LocomotionConfig {
            leg_range: FeatureBand { lo: 0.025, hi: 0.15, weight: 0.40 },
            foot_swing: FeatureBand { lo: 0.01, hi: 0.05, weight: 0.35 },
            alternation: FeatureBand { lo: 0.0, hi: 0.6, weight: 0.25 },
            alternation_scale_m: 0.03,
        }
    }
}

/// From the aggregated score to the multiplier.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScoreConfig {
    /// Smoothstep over [0, smoothstep_edge] of the aggregated score.
    pub smoothstep_edge: f64,
    /// Exponential smoothing coefficient α: ḡ_t = ḡ_{t−1} + α (g_t − ḡ_{t−1}).
    pub smoothing: f64,
    /// m = floor + (1 − floor) ḡ.
    pub floor: f64,
}

impl Default for ScoreConfig {
    fn default() -> Self {
        ScoreConfig { smoothstep_edge: 0.60, smoothing: 0.25, floor: 0.5 }
    }
}

/// A logistic gate over a distance band [lo_m, hi_m]: midpoint at the centre, slope such
/// that the band edges give `edge_level` and 1 − `edge_level`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistanceBand {
    pub lo_m: f64,
    pub hi_m: f64,
}

/// Geometry reward gates (design.md §10.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardGateConfig {
    /// Close gate of the inter-hand fingertip terms, on the mean left/right fingertip distance.
    pub interhand_tips: DistanceBand,
    /// Close gate of the inter-wrist terms, on the inter-wrist distance.
    pub inter_wrist: DistanceBand,
    /// Far gate of the wrist-direction term, on the inter-wrist distance.
    pub wrist_dir_far: DistanceBand,
    /// Gate value at the band's near edge for close gates (far edge for the far gate).
    pub edge_level: f64,
}

impl Default for RewardGateConfig {
    fn default() -> Self {
        RewardGateConfig {
            interhand_tips: DistanceBand { lo_m: 0.10, hi_m: 0.20 },
            inter_wrist: DistanceBand { lo_m: 0.20, hi_m: 0.40 },
            wrist_dir_far: DistanceBand { lo_m: 0.20, hi_m: 0.40 },
            edge_level: 0.95,
        }
    }
}

/// Everything in configs/gate.toml.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GateConfig {
    pub manipulation: ManipulationConfig,
    pub locomotion: LocomotionConfig,
    pub score: ScoreConfig,
    pub reward_gates: RewardGateConfig,
}

impl GateConfig {
    /// Reads and validates a gate TOML.
    pub fn load(path: impl AsRef<Path>) -> Result<GateConfig, GateConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| GateConfigError::Read { path: path.to_path_buf(), source })?;
        let cfg: GateConfig = toml::from_str(&text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            let what = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
            let message = match line {
                Some(l) => format!("line {l}: {what}"),
                None => what,
            };
            GateConfigError::Parse { path: path.to_path_buf(), message }
        })?;
        cfg.validate().map_err(|setting| GateConfigError::Invalid { path: path.to_path_buf(), setting })?;
        Ok(cfg)
    }

    /// Checks every constant; the message names the offending key.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let band = |name: &str, b: &FeatureBand| -> Result<(), InvalidSetting> {
            if !(b.lo.is_finite() && b.hi.is_finite() && b.hi > b.lo) {
                return Err(InvalidSetting::new(format!("{name} [lo, hi]"), format!("[{}, {}]", b.lo, b.hi), "needs finite lo < hi"));
            }
            if !(b.weight.is_finite() && b.weight >= 0.0) {
                return Err(InvalidSetting::new(format!("{name}.weight"), b.weight, "must be finite and >= 0"));
            }
            Ok(())
        };
        let m = &self.manipulation;
        band("manipulation.workspace", &m.workspace)?;
        band("manipulation.wrist_activity", &m.wrist_activity)?;
        band("manipulation.finger_activity", &m.finger_activity)?;
        let p = &m.bimanual_proximity;
        if !(p.near_m.is_finite() && p.far_m.is_finite() && p.near_m >= 0.0 && p.far_m > p.near_m) {
            return Err(InvalidSetting::new(
                "manipulation.bimanual_proximity [near_m, far_m]",
                format!("[{}, {}]", p.near_m, p.far_m),
                "needs 0 <= near_m < far_m",
            ));
        }
        if !(p.weight.is_finite() && p.weight >= 0.0) {
            return Err(InvalidSetting::new("manipulation.bimanual_proximity.weight", p.weight, "must be finite and >= 0"));
        }
        let weights = m.workspace.weight + m.wrist_activity.weight + m.finger_activity.weight + p.weight;
        if weights <= 0.0 {
            return Err(InvalidSetting::new("manipulation feature weights (sum)", weights, "must be positive"));
        }
        let l = &self.locomotion;
        band("locomotion.leg_range", &l.leg_range)?;
        band("locomotion.foot_swing", &l.foot_swing)?;
        band("locomotion.alternation", &l.alternation)?;
        let weights = l.leg_range.weight + l.foot_swing.weight + l.alternation.weight;
        if weights <= 0.0 {
            return Err(InvalidSetting::new("locomotion feature weights (sum)", weights, "must be positive"));
        }
        if !(l.alternation_scale_m.is_finite() && l.alternation_scale_m > 0.0) {
            return Err(InvalidSetting::new("locomotion.alternation_scale_m", l.alternation_scale_m, "must be > 0"));
        }
        let s = &self.score;
        if !(s.smoothstep_edge.is_finite() && s.smoothstep_edge > 0.0) {
            return Err(InvalidSetting::new("score.smoothstep_edge", s.smoothstep_edge, "must be > 0"));
        }
        if !(s.smoothing > 0.0 && s.smoothing <= 1.0) {
            return Err(InvalidSetting::new("score.smoothing", s.smoothing, "must be in (0, 1]"));
        }
        if !(s.floor >= 0.0 && s.floor <= 1.0) {
            return Err(InvalidSetting::new("score.floor", s.floor, "must be in [0, 1]"));
        }
        let r = &self.reward_gates;
        for (name, b) in [("interhand_tips", r.interhand_tips), ("inter_wrist", r.inter_wrist), ("wrist_dir_far", r.wrist_dir_far)] {
            if !(b.lo_m.is_finite() && b.hi_m.is_finite() && b.lo_m >= 0.0 && b.hi_m > b.lo_m) {
                return Err(InvalidSetting::new(
                    format!("reward_gates.{name} [lo_m, hi_m]"),
                    format!("[{}, {}]", b.lo_m, b.hi_m),
                    "needs 0 <= lo_m < hi_m",
                ));
            }
        }
        if !(r.edge_level > 0.5 && r.edge_level < 1.0) {
            return Err(InvalidSetting::new("reward_gates.edge_level", r.edge_level, "must be in (0.5, 1)"));
        }
        Ok(())
    }
}
