//! Plant settings (configs/plant.toml): control timing, support harness, terminations,
//! observation corruption, domain randomization and the reward of design.md §11.4. Every field
//! has the documented default of configs/plant.toml; a file may give any subset.

use crate::geometry::RobotGeometry;
use crate::reference::FrameGeometry;
use crate::sim::Randomization;
use bodyhand_fileio::InvalidSetting;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A plant config that cannot be used: the file and the problem, on one line.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct PlantConfigError {
    pub file: PathBuf,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// Physics substeps per 50 Hz control step (timestep from the MJCF, 5 ms for ao29).
    pub substeps: usize,
    pub harness: HarnessConfig,
    pub termination: TerminationConfig,
    pub corruption: CorruptionConfig,
    pub randomization: Randomization,
    pub reward: RewardConfig,
    /// Training episodes start at a random frame and last at most this many steps.
    pub max_episode_steps: usize,
    /// Joint position targets move at most the robot profile's group rates
    /// (`max_rate_rad_per_s`) per tick, as the live safety filter lets them
    /// (`control::command_rate`). Off only to measure what the limit costs.
    pub command_rate_limit: bool,
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            substeps: 4,
            harness: HarnessConfig::default(),
            termination: TerminationConfig::default(),
            corruption: CorruptionConfig::default(),
            randomization: Randomization { friction: 0.2, link_mass: 0.05, pd_gains: 0.05 },
            reward: RewardConfig::default(),
            max_episode_steps: 500,
            command_rate_limit: true,
        }
    }
}

/// Soft weld of the pelvis to the reference root (a spring-damper wrench on the pelvis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HarnessConfig {
    /// 0 = off, 1 = the nominal weld below; scales stiffness and damping.
    pub strength: f64,
    /// Natural frequency of the translational weld at strength 1 (Hz).
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    /// Natural frequency of the rotational weld at strength 1 (Hz).
    pub rotational_frequency_hz: f64,
    /// Whether the weld also holds the root's horizontal position to the reference's.
    /// False leaves the robot free to fall behind or aside (it holds height and
    /// orientation only): a curriculum then catches falls without carrying the robot
    /// along, which is the part of locomotion a tracker has to learn.
    pub horizontal: bool,
}

impl Default for HarnessConfig {
    fn default() -> Self {
        HarnessConfig { strength: 1.0, frequency_hz: 1.5, damping_ratio: 1.0, rotational_frequency_hz: 1.5, horizontal: true }
    }
}

/// Terminations (BeyondMimic style), thresholds as fractions of the robot's standing height.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TerminationConfig {
    /// Root position error over height (0.15 × 1.604 m = 0.24 m for ao29).
    pub root_error_per_height: f64,
    /// Height error of head, wrists or ankles against the reference posture, over height.
    pub distal_height_error_per_height: f64,
}

impl TerminationConfig {
    /// Whether the robot has failed to track the frame: its root strayed, or a distal site
    /// (head, wrists, ankles) is off the reference posture's height, by more than the
    /// thresholds times the robot's standing `height`.
    pub fn failed(&self, robot: &RobotGeometry, reference: &FrameGeometry, height: f64) -> bool {
        self.cause(robot, reference, height).is_some()
    }

    /// Which termination this frame meets, if any (see [`TerminationCause`] for the order
    /// in which an ending that meets several is named).
    pub fn cause(&self, robot: &RobotGeometry, reference: &FrameGeometry, height: f64) -> Option<TerminationCause> {
        let root_limit = self.root_error_per_height * height;
        let distal_limit = self.distal_height_error_per_height * height;
        let TerminationErrors { root: root_err, root_height: root_height_err, distal_height: distal_err } =
            TerminationErrors::of(robot, reference);
        // Written as the failure test, so a NaN error is no failure.
        let failed = root_err > root_limit || distal_err > distal_limit;
        if !failed {
            return None;
        }
        Some(if root_height_err > root_limit {
            TerminationCause::RootHeight
        } else if distal_err > distal_limit {
            TerminationCause::DistalHeight
        } else {
            TerminationCause::RootPosition
        })
    }
}

/// The errors the termination tests compare with their limits (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TerminationErrors {
    /// Root position error.
    pub root: f64,
    /// Its vertical part.
    pub root_height: f64,
    /// The largest height error of head, wrists and ankles.
    pub distal_height: f64,
}

impl TerminationErrors {
    pub fn of(robot: &RobotGeometry, reference: &FrameGeometry) -> TerminationErrors {
        TerminationErrors {
            root: crate::geometry::dist(robot.root_pos, reference.root_pos),
            root_height: (robot.root_pos[2] - reference.root_pos[2]).abs(),
            distal_height: (0..5).map(|i| (robot.distal[i][2] - reference.ref_distal[i][2]).abs()).fold(0.0, f64::max),
        }
    }
}

/// Why an episode ended early. One ending may meet several conditions; it is named by
/// the first of: the root's height alone is off by more than the root limit (the body
/// went down or up), a distal site's height is off (a hand, foot or head out of the
/// posture), the root's position is off (its height within the limit, so mostly
/// sideways). Named by the test that fired, not by a guess at the motion: a body tipping
/// over about its feet moves its root sideways before it drops, so `root_position`
/// counts the early phase of such falls together with a robot pushed or walked away from
/// the reference. The tracker task adds its root-tilt termination (training only); a
/// diverged simulation ends an episode too.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerminationCause {
    RootHeight,
    DistalHeight,
    RootPosition,
    AnchorTilt,
    Diverged,
}

impl TerminationCause {
    pub const ALL: [TerminationCause; 5] = [
        TerminationCause::RootHeight,
        TerminationCause::DistalHeight,
        TerminationCause::RootPosition,
        TerminationCause::AnchorTilt,
        TerminationCause::Diverged,
    ];
}

impl Default for TerminationConfig {
    fn default() -> Self {
        TerminationConfig { root_error_per_height: 0.15, distal_height_error_per_height: 0.15 }
    }
}

/// Seeded Gaussian noise on what the policy observes (never on the physics).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CorruptionConfig {
    pub joint_pos_rad: f64,
    pub joint_vel_rad_s: f64,
    pub ang_vel_rad_s: f64,
    pub gravity: f64,
    pub reference_pos_m: f64,
}

impl Default for CorruptionConfig {
    fn default() -> Self {
        CorruptionConfig { joint_pos_rad: 0.01, joint_vel_rad_s: 0.2, ang_vel_rad_s: 0.05, gravity: 0.02, reference_pos_m: 0.005 }
    }
}

/// r_t = Δt [ Σ_k w_k G_k ρ_k(E_k) + Σ_j λ_j c_j ],  ρ(E) = exp(−E/σ²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    pub w_root_ori: f64,
    pub sigma_root_ori_rad: f64,
    pub w_root_xy: f64,
    pub sigma_root_xy_m: f64,
    pub w_wrist_root_ori: f64,
    pub sigma_wrist_root_ori_rad: f64,
    pub w_wrist_dir: f64,
    pub sigma_wrist_dir: f64,
    pub w_thumb_tips: f64,
    pub sigma_thumb_tips_m: f64,
    pub w_interhand_tips: f64,
    pub sigma_interhand_tips_m: f64,
    pub w_inter_wrist_pos: f64,
    pub sigma_inter_wrist_pos_m: f64,
    pub w_inter_wrist_rot: f64,
    pub sigma_inter_wrist_rot_rad: f64,
    /// Costs (λ ≤ 0).
    pub l_joint_motion: f64,
    pub l_soft_limit: f64,
    /// Fraction of the joint range (from each end) where the soft-limit cost starts.
    pub soft_limit_margin: f64,
    pub l_self_collision: f64,
    pub l_residual: f64,
    pub l_lower_body: f64,
    pub l_temporal: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig {
            w_root_ori: 0.5,
            sigma_root_ori_rad: 0.1,
            w_root_xy: 0.5,
            sigma_root_xy_m: 0.05,
            w_wrist_root_ori: 0.5,
            sigma_wrist_root_ori_rad: 0.15,
            w_wrist_dir: 0.5,
            sigma_wrist_dir: 0.05,
            w_thumb_tips: 1.0,
            sigma_thumb_tips_m: 0.006,
            w_interhand_tips: 1.5,
            sigma_interhand_tips_m: 0.03,
            w_inter_wrist_pos: 1.5,
            sigma_inter_wrist_pos_m: 0.03,
            w_inter_wrist_rot: 1.0,
            sigma_inter_wrist_rot_rad: 0.2,
            l_joint_motion: -0.002,
            l_soft_limit: -0.5,
            soft_limit_margin: 0.05,
            l_self_collision: -0.2,
            l_residual: -0.05,
            l_lower_body: -0.2,
            l_temporal: -0.05,
        }
    }
}

impl PlantConfig {
    pub fn load(path: &Path) -> Result<PlantConfig, PlantConfigError> {
        let bad = |message: String| PlantConfigError { file: path.to_path_buf(), message };
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let cfg: PlantConfig = toml::from_str(&text).map_err(|e| bad(e.message().trim().to_string()))?;
        cfg.validate().map_err(|e| bad(e.to_string()))?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), InvalidSetting> {
        if self.substeps == 0 {
            return Err(InvalidSetting::new("substeps", self.substeps, "must be at least 1"));
        }
        if !(self.harness.strength >= 0.0) {
            return Err(InvalidSetting::new("harness.strength", self.harness.strength, "must be >= 0"));
        }
        for (n, x) in [("frequency_hz", self.harness.frequency_hz), ("rotational_frequency_hz", self.harness.rotational_frequency_hz)] {
            if !(x > 0.0) {
                return Err(InvalidSetting::new(format!("harness.{n}"), x, "must be positive"));
            }
        }
        for (n, x) in [
            ("root_error_per_height", self.termination.root_error_per_height),
            ("distal_height_error_per_height", self.termination.distal_height_error_per_height),
        ] {
            if !(x > 0.0) {
                return Err(InvalidSetting::new(format!("termination.{n}"), x, "must be positive"));
            }
        }
        let r = &self.randomization;
        for (n, x) in [("friction", r.friction), ("link_mass", r.link_mass), ("pd_gains", r.pd_gains)] {
            if !(0.0..0.9).contains(&x) {
                return Err(InvalidSetting::new(format!("randomization.{n}"), x, "must be in [0, 0.9)"));
            }
        }
        let w = &self.reward;
        for (n, x) in [
            ("l_joint_motion", w.l_joint_motion),
            ("l_soft_limit", w.l_soft_limit),
            ("l_self_collision", w.l_self_collision),
            ("l_residual", w.l_residual),
            ("l_lower_body", w.l_lower_body),
            ("l_temporal", w.l_temporal),
        ] {
            if x > 0.0 {
                return Err(InvalidSetting::new(format!("reward.{n}"), x, "is a cost weight and must be <= 0"));
            }
        }
        if self.max_episode_steps < 10 {
            return Err(InvalidSetting::new("max_episode_steps", self.max_episode_steps, "must be at least 10"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_config_is_the_default() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/plant.toml");
        assert_eq!(PlantConfig::load(&p).unwrap(), PlantConfig::default());
    }

    #[test]
    fn positive_cost_weight_is_refused() {
        let mut c = PlantConfig::default();
        c.reward.l_residual = 0.1;
        assert_eq!(c.validate().unwrap_err().key, "reward.l_residual");
    }
}
