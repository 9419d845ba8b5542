//! The robot profile file format (TOML). See `assets/robots/ao29/ao29.toml` for a
//! documented example.

use serde::Deserialize;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotProfile {
    pub robot: RobotSection,
    #[serde(default)]
    pub pd: Option<PdSpec>,
    #[serde(rename = "group")]
    pub groups: Vec<GroupSpec>,
    #[serde(rename = "effector", default)]
    pub effectors: Vec<EffectorSpec>,
    #[serde(default)]
    pub hands: Option<HandsSection>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    pub name: String,
    /// MJCF path, relative to the profile file.
    pub mjcf: String,
    /// The floating-base body.
    pub root_body: String,
    /// Keyframe holding the default (home) pose.
    pub default_keyframe: String,
}

/// Gain rule for position actuators: Kp = armature·ω², Kd = 2ζ·armature·ω, ω = 2π·f.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdSpec {
    pub natural_frequency_hz: f64,
    pub damping_ratio: f64,
    /// Rewrite the MJCF's actuator gains from the rule at load time (for MJCFs whose
    /// gains follow another convention). When false the loader only checks them.
    #[serde(default)]
    pub apply: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GroupKind {
    /// Part of the 29-D (robot-dependent) body command a^B.
    Body,
    /// Part of the hand command q^H.
    Hand,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroupSpec {
    pub name: String,
    pub kind: GroupKind,
    pub joints: Vec<String>,
    /// Residual bound s^R for the group's channels (normalized action units for body
    /// groups, radians for hand groups); 0 disables the residual there.
    #[serde(default)]
    pub residual_bound: f64,
    /// Which action-gate multiplier scales this group's residual: "locomotion" (m^L)
    /// or "manipulation" (m^M).
    #[serde(default = "default_gate")]
    pub gate: String,
}

fn default_gate() -> String {
    "manipulation".into()
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EffectorSpec {
    /// Role name: root, head, left_wrist, right_wrist, left_ankle, right_ankle.
    pub name: String,
    pub site: String,
    /// Canonical human joint this effector corresponds to (SMPL name).
    pub human_joint: String,
    #[serde(default = "one")]
    pub position_weight: f64,
    #[serde(default)]
    pub orientation_weight: f64,
    /// The effector carries ground contact (an ankle, a foot): its calibrated target is
    /// anchored to the human joint's world horizontal position, scaled like the root,
    /// so a planted human foot stays planted on the robot.
    #[serde(default)]
    pub ground_contact: bool,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandsSection {
    pub left: HandSpec,
    pub right: HandSpec,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandSpec {
    /// The hand's joint group (kind = "hand").
    pub group: String,
    /// Site whose frame is the palm frame: x palm normal, z wrist→middle finger.
    pub palm_site: String,
    pub wrist_site: String,
    /// Fingertip sites in the order thumb, index, middle, ring, little.
    pub tips: Vec<String>,
}
