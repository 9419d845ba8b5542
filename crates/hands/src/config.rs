//! The hand-retargeting configuration file: the profile's `[hands] config`, `hands.toml`
//! next to the profile by default, or `--hands-config` on the commands that retarget hands.
//! The vector set names fingers; a hand with fewer fingers uses the vectors among its own.
//! See `assets/robots/ao29/hands.toml` for the documented reference.

use bodyhand_fileio::InvalidSetting;
use bodyhand_robot::FINGER_NAMES;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct HandsConfigError {
    pub file: PathBuf,
    pub message: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandsConfig {
    pub vectors: VectorsSection,
    pub weights: WeightsSection,
    pub thresholds: ThresholdsSection,
    pub scaling: ScalingSection,
    pub regularization: RegularizationSection,
    pub solver: SolverSection,
    pub filter: FilterSection,
    /// Passive joints tied to active ones where the MJCF has no joint equality.
    #[serde(default, rename = "coupling")]
    pub couplings: Vec<crate::kinematics::Coupling>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VectorsSection {
    /// Wrist → fingertip vectors, by finger name.
    pub palm_to_tip: Vec<String>,
    /// S1: thumb → fingertip vectors, by finger name (not "thumb").
    pub thumb_to_finger: Vec<String>,
    /// S2: fingertip → fingertip pairs among the non-thumb fingers.
    pub finger_to_finger: Vec<[String; 2]>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightsSection {
    /// Weight of every vector whose pair is not close (DexPilot: 1).
    pub far: f64,
    /// Weight of the wrist → fingertip vectors.
    pub palm_to_tip: f64,
    /// S1 weight while the thumb–finger pair is close (DexPilot: 200).
    pub thumb_close: f64,
    /// S2 weight while both fingers of the pair are close to the thumb (DexPilot: 400).
    pub finger_close: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThresholdsSection {
    /// A thumb–finger pair becomes close when the human distance drops below this (m).
    pub enter_m: f64,
    /// ... and stops being close when it rises above this (m).
    pub exit_m: f64,
    /// Projected S1 target length while close (m): the tips should touch.
    pub thumb_target_m: f64,
    /// Projected S2 target length while both are close (m): keeps pinching fingers apart.
    pub finger_target_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BetaMode {
    /// β = robot chain length / the subject's measured hand chain length (per clip).
    Subject,
    /// β = robot chain length / `reference_hand_length_m`.
    Reference,
    /// β = `beta`.
    Fixed,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScalingSection {
    pub mode: BetaMode,
    /// Mean wrist→fingertip bone-chain length of the reference adult human hand (m).
    pub reference_hand_length_m: f64,
    /// β for mode = "fixed".
    pub beta: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegularizationSection {
    /// γ in γ‖q − q_prev‖² (q_prev: the previous frame's solution), per rad².
    pub gamma: f64,
    /// Weight of the pull ρ‖q − q_rest‖² toward the profile's home pose, per rad².
    pub rest: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSection {
    /// Most Levenberg–Marquardt iterations (accepted or rejected steps) per solve.
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub relative_tolerance: f64,
    /// Initial Levenberg–Marquardt damping (relative to the Gauss–Newton diagonal).
    pub initial_damping: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilterSection {
    /// Output low-pass: out = α·solution + (1 − α)·previous out; 1 disables it.
    pub alpha: f64,
}

fn bad(file: &Path, message: impl Into<String>) -> HandsConfigError {
    HandsConfigError { file: file.to_path_buf(), message: message.into() }
}

impl HandsConfig {
    /// The conventional location: `hands.toml` in the profile's directory.
    pub fn path_next_to(profile: &Path) -> PathBuf {
        profile.parent().unwrap_or(Path::new(".")).join("hands.toml")
    }

    /// The config of `robot`: `explicit` (a `--hands-config` flag) if given, else the
    /// profile's `[hands] config`, else `hands.toml` next to the profile.
    pub fn for_robot(robot: &bodyhand_robot::Robot, explicit: Option<&Path>) -> Result<HandsConfig, HandsConfigError> {
        match explicit {
            Some(p) => Self::load(p),
            None => Self::load(&robot.hands_config),
        }
    }

    pub fn load(path: &Path) -> Result<HandsConfig, HandsConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| bad(path, format!("cannot read hand retargeting config: {e}")))?;
        let cfg: HandsConfig =
            toml::from_str(&text).map_err(|e| bad(path, format!("invalid hand retargeting TOML: {}", e.message().trim())))?;
        cfg.validate().map_err(|m| bad(path, m.to_string()))?;
        Ok(cfg)
    }

    /// Checks ranges and finger names; the message names the offending key.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let finger = |n: &str, key: &str| -> Result<usize, InvalidSetting> {
            FINGER_NAMES
                .iter()
                .position(|f| *f == n)
                .ok_or_else(|| InvalidSetting::new(key, format!("'{n}'"), format!("is not a finger (expected one of {FINGER_NAMES:?})")))
        };
        for n in &self.vectors.palm_to_tip {
            finger(n, "vectors.palm_to_tip")?;
        }
        for n in &self.vectors.thumb_to_finger {
            if finger(n, "vectors.thumb_to_finger")? == 0 {
                return Err(InvalidSetting::new("vectors.thumb_to_finger", "'thumb'", "cannot pair the thumb with itself"));
            }
        }
        for [a, b] in &self.vectors.finger_to_finger {
            let (i, j) = (finger(a, "vectors.finger_to_finger")?, finger(b, "vectors.finger_to_finger")?);
            if i == 0 || j == 0 || i == j {
                return Err(InvalidSetting::new(
                    "vectors.finger_to_finger",
                    format!("['{a}', '{b}']"),
                    "must name two different non-thumb fingers",
                ));
            }
        }
        let count = self.vectors.palm_to_tip.len() + self.vectors.thumb_to_finger.len() + self.vectors.finger_to_finger.len();
        if count == 0 || count > crate::objective::MAX_VECTORS {
            return Err(InvalidSetting::new("vectors (count)", count, format!("must be in 1..={}", crate::objective::MAX_VECTORS)));
        }
        let positive = |v: f64, key: &str| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(InvalidSetting::new(key, v, "must be positive and finite"))
            }
        };
        let non_negative = |v: f64, key: &str| {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(InvalidSetting::new(key, v, "must be >= 0 and finite"))
            }
        };
        for c in &self.couplings {
            if !(c.ratio.is_finite() && c.offset.is_finite()) || c.joint == c.source {
                return Err(InvalidSetting::new(
                    format!("couplings (joint '{}')", c.joint),
                    format!("ratio {}, offset {}, source '{}'", c.ratio, c.offset, c.source),
                    "needs a finite ratio and offset and another joint as the source",
                ));
            }
        }
        positive(self.weights.far, "weights.far")?;
        non_negative(self.weights.palm_to_tip, "weights.palm_to_tip")?;
        positive(self.weights.thumb_close, "weights.thumb_close")?;
        positive(self.weights.finger_close, "weights.finger_close")?;
        positive(self.thresholds.enter_m, "thresholds.enter_m")?;
        positive(self.thresholds.exit_m, "thresholds.exit_m")?;
        if self.thresholds.exit_m < self.thresholds.enter_m {
            return Err(InvalidSetting::new(
                "thresholds.exit_m",
                self.thresholds.exit_m,
                format!("must be >= thresholds.enter_m = {} (hysteresis)", self.thresholds.enter_m),
            ));
        }
        non_negative(self.thresholds.thumb_target_m, "thresholds.thumb_target_m")?;
        non_negative(self.thresholds.finger_target_m, "thresholds.finger_target_m")?;
        positive(self.scaling.reference_hand_length_m, "scaling.reference_hand_length_m")?;
        positive(self.scaling.beta, "scaling.beta")?;
        non_negative(self.regularization.gamma, "regularization.gamma")?;
        non_negative(self.regularization.rest, "regularization.rest")?;
        if self.solver.max_iterations == 0 || self.solver.max_iterations > crate::solver::MAX_ITERATIONS {
            return Err(InvalidSetting::new(
                "solver.max_iterations",
                self.solver.max_iterations,
                format!("must be in 1..={}", crate::solver::MAX_ITERATIONS),
            ));
        }
        non_negative(self.solver.relative_tolerance, "solver.relative_tolerance")?;
        positive(self.solver.initial_damping, "solver.initial_damping")?;
        if !(self.filter.alpha > 0.0 && self.filter.alpha <= 1.0) {
            return Err(InvalidSetting::new("filter.alpha", self.filter.alpha, "must be in (0, 1]"));
        }
        Ok(())
    }
}
