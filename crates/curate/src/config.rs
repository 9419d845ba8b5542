//! Curation thresholds. Every field has a documented default (the `Default` impls and
//! configs/curate.toml hold the same values); a TOML may override any subset.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A curation config that cannot be used: the file and the problem, on one line.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct CurateConfigError {
    pub file: PathBuf,
    pub message: String,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CurateConfig {
    pub geometric: GeometricConfig,
    pub repair: RepairConfig,
    pub align: AlignConfig,
    pub quality: QualityConfig,
    pub robot: RobotParts,
    pub selection: crate::select::SelectConfig,
}

/// Robot parts curation measures. Empty lists mean "from the robot profile": the feet
/// are the bodies of its ground-contact effectors, and the excluded self-collision
/// pairs its `[contacts] exclude_pairs`. Soles and self-contacts are measured from
/// collision geoms only (contype or conaffinity nonzero), never visual meshes.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotParts {
    /// Foot bodies (their subtrees' collision geoms are the soles); empty: the profile's
    /// ground-contact effectors.
    pub foot_bodies: Vec<String>,
    /// Body pairs whose contacts are not self-collisions, added to the profile's.
    pub exclude_pairs: Vec<[String; 2]>,
}

/// Stage 1: frame-wise post-IK target errors. An effector whose name contains
/// "root" / "head" / "wrist" / "ankle" gets that class's limit, any other `other_pos_m`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeometricConfig {
    /// Pelvis position error limit (m).
    pub root_pos_m: f64,
    pub head_pos_m: f64,
    pub wrist_pos_m: f64,
    pub ankle_pos_m: f64,
    pub other_pos_m: f64,
    /// Orientation error limit for every effector (rad).
    pub ori_rad: f64,
    /// A clip is rejected when more than this fraction of its frames exceed a limit.
    pub max_bad_fraction: f64,
}

impl Default for GeometricConfig {
    fn default() -> Self {
        GeometricConfig {
            root_pos_m: 0.05,
            head_pos_m: 0.10,
            wrist_pos_m: 0.08,
            ankle_pos_m: 0.06,
            other_pos_m: 0.10,
            ori_rad: 0.6,
            max_bad_fraction: 0.05,
        }
    }
}

/// Stage 2: transient IK repair (design.md §7.3: 3° per frame at 120 Hz).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RepairConfig {
    /// Per-frame joint change that counts as an event at `reference_fps` (deg).
    pub step_deg: f64,
    /// The fps `step_deg` is stated at; at fps f the threshold is step_deg * reference_fps / f.
    pub reference_fps: f64,
    /// Events closer than this (s) form one window.
    pub merge_gap_s: f64,
    /// Longest repairable window (s); longer ones are hard events.
    pub max_window_s: f64,
    /// Most joints a repairable window may touch (all on one kinematic chain).
    pub max_joints: usize,
    /// Clean frames added on each side of a window before interpolating.
    pub pad_frames: usize,
    /// A change above the threshold is an event only when it is also more than this
    /// many times the median change of that joint over the surrounding window: a spike
    /// or step discontinuity, not sustained fast motion.
    pub spike_ratio: f64,
    /// Half-width (s) of the window the local median change is taken over.
    pub spike_window_s: f64,
}

impl Default for RepairConfig {
    fn default() -> Self {
        RepairConfig {
            step_deg: 3.0,
            reference_fps: 120.0,
            merge_gap_s: 0.1,
            max_window_s: 0.3,
            max_joints: 2,
            pad_frames: 1,
            spike_ratio: 3.0,
            spike_window_s: 0.05,
        }
    }
}

/// Stage 3: foot-height alignment from double-support frames.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlignConfig {
    /// A foot is a support candidate below this speed (m/s, 3-D, sole centre).
    pub support_speed_mps: f64,
    /// ... and within this band above the clip's support minimum (m).
    pub support_band_m: f64,
    /// The support minimum is this percentile of the slow feet's sole heights, so a
    /// few slow frames at the bottom of a dip do not define the floor.
    pub support_min_percentile: f64,
    /// Fewest double-support frames (s) for a reliable estimate.
    pub min_support_s: f64,
    /// Reject when the sole is deeper than this below the floor after the shift (m).
    pub max_penetration_m: f64,
}

impl Default for AlignConfig {
    fn default() -> Self {
        AlignConfig {
            support_speed_mps: 0.15,
            support_band_m: 0.03,
            support_min_percentile: 10.0,
            min_support_s: 0.1,
            max_penetration_m: 0.020,
        }
    }
}

/// Stage 4: quality screening. Each metric is divided by its limit; the clip score
/// is the weighted mean of these ratios and the clip is rejected above `max_score`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QualityConfig {
    /// A sole lower than this (m) is in contact.
    pub contact_height_m: f64,
    /// Limit on the 90th percentile of the contact foot's horizontal speed (m/s).
    pub slide_mps: f64,
    /// Limit on the 99th percentile of body joint speed (rad/s).
    pub joint_velocity_rps: f64,
    /// Penetration between two robot geoms that counts as a self-collision (m). The
    /// profile's `[contacts] self_collision_depth_m` replaces it when set (see
    /// [`CurateConfig::for_robot`]).
    pub collision_depth_m: f64,
    /// Limit on the fraction of frames with a self-collision.
    pub collision_fraction: f64,
    /// Limit on the 99th percentile of body joint jerk (rad/s^3), from finite differences.
    pub jerk_rps3: f64,
    /// Jerk is differentiated at about this rate (third differences over fps/rate frames):
    /// at the full 120 Hz, sub-milliradian IK noise alone reads as thousands of rad/s^3
    /// (noise grows with fps^3), while motion dynamics live well below 10 Hz.
    pub jerk_rate_hz: f64,
    pub weight_slide: f64,
    pub weight_velocity: f64,
    pub weight_collision: f64,
    pub weight_jerk: f64,
    pub max_score: f64,
}

impl Default for QualityConfig {
    fn default() -> Self {
        QualityConfig {
            contact_height_m: 0.02,
            slide_mps: 0.25,
            joint_velocity_rps: 12.0,
            collision_depth_m: 0.01,
            collision_fraction: 0.02,
            jerk_rps3: 3000.0,
            jerk_rate_hz: 30.0,
            weight_slide: 1.0,
            weight_velocity: 1.0,
            weight_collision: 1.0,
            weight_jerk: 1.0,
            max_score: 1.0,
        }
    }
}

impl CurateConfig {
    /// This config with the robot profile's self-collision depth applied (when the
    /// profile sets one).
    pub fn for_robot(mut self, robot: &bodyhand_robot::Robot) -> CurateConfig {
        if let Some(d) = robot.contacts.self_collision_depth_m {
            self.quality.collision_depth_m = d;
        }
        self
    }

    pub fn load(path: &Path) -> Result<CurateConfig, CurateConfigError> {
        let bad = |message: String| CurateConfigError { file: path.to_path_buf(), message };
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read curation config: {e}")))?;
        toml::from_str(&text).map_err(|e| bad(format!("invalid curation config: {}", e.message().trim())))
    }
}
