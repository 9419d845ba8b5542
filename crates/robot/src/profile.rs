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
    /// Self-collision and contact settings read by curation and lint.
    #[serde(default)]
    pub contacts: ContactsSpec,
}

/// Self-collision settings for this robot (curation, `suite build`, `robot lint`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactsSpec {
    /// Penetration between two robot collision geoms that counts as a self-collision (m);
    /// the curation config's value applies when absent.
    #[serde(default)]
    pub self_collision_depth_m: Option<f64>,
    /// Body pairs whose contacts are not self-collisions (e.g. a hand resting on a hip
    /// in the robot's design), by body name.
    #[serde(default)]
    pub exclude_pairs: Vec<[String; 2]>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    pub name: String,
    /// MJCF path, relative to the profile file.
    pub mjcf: String,
    /// The floating-base body.
    pub root_body: String,
    /// Keyframe holding the default (home) pose. Without one (and without
    /// `default_pose`) the home pose is the model's reference pose `qpos0`.
    #[serde(default)]
    pub default_keyframe: Option<String>,
    /// MJCF holding `default_keyframe` when it is not the robot's own file: usually the
    /// scene that includes the robot (relative to the profile). Its keyframe is mapped
    /// onto the robot's joints by name.
    #[serde(default)]
    pub keyframe_file: Option<String>,
    /// Home-pose joint angles (rad or m) by joint name; they override the keyframe's.
    #[serde(default)]
    pub default_pose: std::collections::BTreeMap<String, f64>,
    /// Home-pose height of the root body (m); overrides the keyframe's.
    #[serde(default)]
    pub default_root_height: Option<f64>,
}

/// A frame on the robot: a site of the MJCF, or a body with an offset (position in the
/// body frame, m, and optionally an orientation quaternion w,x,y,z). A body frame is
/// realized as a site added to the model at load time, so every consumer sees a site id.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum FrameSpec {
    Site(String),
    Body {
        body: String,
        #[serde(default)]
        offset: [f64; 3],
        #[serde(default = "identity_quat")]
        quat: [f64; 4],
    },
}

fn identity_quat() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

/// What the loader does with the MJCF's position-actuator gains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GainPolicy {
    /// The MJCF's gains must follow the rule (natural frequency, damping ratio, armature).
    Check,
    /// The rule's gains replace the MJCF's.
    Apply,
    /// The MJCF's gains are used as they are (no rule is needed).
    Keep,
}

/// Gain rule for position actuators: Kp = armature·ω², Kd = 2ζ·armature·ω, ω = 2π·f,
/// and what to do with it (`policy`). Whatever the policy, the action scale is
/// 0.25·effort_limit/Kp with the Kp in use.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdSpec {
    #[serde(default)]
    pub natural_frequency_hz: Option<f64>,
    #[serde(default)]
    pub damping_ratio: Option<f64>,
    /// `check` (the default), `apply` or `keep`.
    #[serde(default)]
    pub policy: Option<GainPolicy>,
    /// Older spelling of `policy = "apply"` (true) / `"check"` (false).
    #[serde(default)]
    pub apply: Option<bool>,
}

impl PdSpec {
    pub fn policy(&self) -> GainPolicy {
        match (self.policy, self.apply) {
            (Some(p), _) => p,
            (None, Some(true)) => GainPolicy::Apply,
            _ => GainPolicy::Check,
        }
    }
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
    /// Fastest the live safety filter lets these joints' commands move (rad/s); absent:
    /// the teleop configuration's `safety.default_rate_rad_per_s`.
    #[serde(default)]
    pub max_rate_rad_per_s: Option<f64>,
}

fn default_gate() -> String {
    "manipulation".into()
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EffectorSpec {
    /// Role name: root, head, left_wrist, right_wrist, left_ankle, right_ankle.
    pub name: String,
    /// The effector frame: `site = "name"`, or `site = { body = "name", offset = [x, y, z] }`.
    pub site: FrameSpec,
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
    /// Hand-retargeting config (relative to the profile); `hands.toml` next to the
    /// profile when absent.
    #[serde(default)]
    pub config: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandSpec {
    /// The hand's joint group (kind = "hand").
    pub group: String,
    /// Frame that is the palm frame: x palm normal, z wrist→middle finger. It may sit on
    /// another body than the wrist frame when the two bodies are welded (no joint between).
    pub palm_site: FrameSpec,
    pub wrist_site: FrameSpec,
    /// Fingertip frames, in the order of `fingers`.
    pub tips: Vec<FrameSpec>,
    /// Which fingers the tips are (3 to 5 of thumb, index, middle, ring, little, thumb
    /// first); may be left out for a five-finger hand.
    #[serde(default)]
    pub fingers: Option<Vec<String>>,
}
