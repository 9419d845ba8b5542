//! The canonical human clip: the lingua franca every input format is converted to
//! and every later stage reads (design.md §3.1).
//!
//! Conventions (design.md §2): metres, world Z-up, X forward, Y left, quaternions (w,x,y,z).
//! Joint orientations are world rotations of frames attached to each segment, chosen so
//! that every body joint's orientation is the identity in the canonical rest pose: a
//! T-pose (arms straight out along ±Y, palms down, thumbs forward) facing +X, standing
//! on z = 0. Hand keypoints are world positions.

use serde::{Deserialize, Serialize};

/// Indices into [`BODY_JOINTS`] of the joints the loaders measure the subject with.
pub mod joint {
    pub const PELVIS: usize = 0;
    pub const L_HIP: usize = 1;
    pub const R_HIP: usize = 2;
    pub const L_KNEE: usize = 4;
    pub const R_KNEE: usize = 5;
    pub const L_ANKLE: usize = 7;
    pub const R_ANKLE: usize = 8;
    pub const HEAD: usize = 15;
    pub const L_WRIST: usize = 20;
    pub const R_WRIST: usize = 21;
}

/// The head joint's height over the soles as a share of standing height (the head joint
/// sits at the skull base; the rest is the head above it): a subject's height from a
/// skeleton without a head-top joint is its head joint's height divided by this.
pub const HEAD_JOINT_HEIGHT_SHARE: f64 = 0.93;

/// The 22 SMPL body joints, in SMPL order.
pub const BODY_JOINTS: [&str; 22] = [
    "pelvis",
    "l_hip",
    "r_hip",
    "spine1",
    "l_knee",
    "r_knee",
    "spine2",
    "l_ankle",
    "r_ankle",
    "spine3",
    "l_foot",
    "r_foot",
    "neck",
    "l_collar",
    "r_collar",
    "head",
    "l_shoulder",
    "r_shoulder",
    "l_elbow",
    "r_elbow",
    "l_wrist",
    "r_wrist",
];
/// Parent of each body joint (SMPL kinematic tree); the pelvis has none.
pub const BODY_PARENTS: [Option<usize>; 22] = [
    None,
    Some(0),
    Some(0),
    Some(0),
    Some(1),
    Some(2),
    Some(3),
    Some(4),
    Some(5),
    Some(6),
    Some(7),
    Some(8),
    Some(9),
    Some(9),
    Some(9),
    Some(12),
    Some(13),
    Some(14),
    Some(16),
    Some(17),
    Some(18),
    Some(19),
];
/// Bilateral counterpart of each body joint (for mirroring).
pub const BODY_MIRROR: [usize; 22] = [0, 2, 1, 3, 5, 4, 6, 8, 7, 9, 11, 10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20];

/// The 21 hand keypoints in MANO/MediaPipe order; the 4th of each finger is the tip.
pub const HAND_KEYPOINTS: [&str; 21] = [
    "wrist", "thumb1", "thumb2", "thumb3", "thumb4", "index1", "index2", "index3", "index4", "middle1", "middle2", "middle3", "middle4",
    "ring1", "ring2", "ring3", "ring4", "little1", "little2", "little3", "little4",
];
/// Keypoint indices of the five fingertips: thumb, index, middle, ring, little.
pub const FINGERTIPS: [usize; 5] = [4, 8, 12, 16, 20];

/// Index of a body joint by canonical name.
pub fn body_joint_index(name: &str) -> Option<usize> {
    BODY_JOINTS.iter().position(|j| *j == name)
}

/// One hand: 21 world keypoints and the wrist's world orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HandFrame {
    pub keypoints: [[f64; 3]; 21],
    pub wrist_quat: [f64; 4],
}

/// One time sample of the human.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HumanFrame {
    /// World positions of the 22 body joints.
    pub body_pos: [[f64; 3]; 22],
    /// World orientations (w,x,y,z) of the 22 body joints; identity in the rest T-pose.
    pub body_quat: [[f64; 4]; 22],
    /// Left hand, then right hand.
    pub hands: [HandFrame; 2],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipFlags {
    /// The source had no finger joints at all: both hands are a neutral open hand.
    pub no_fingers_in_source: bool,
    /// The clip is a left/right mirror of another clip (named in `mirror_of`).
    pub mirrored: bool,
    /// Per finger (left thumb, index, middle, ring, little, then the right hand): whether
    /// its keypoints came from the source; a finger that did not is the neutral hand's.
    #[serde(default = "all_fingers")]
    pub finger_mask: [bool; 10],
}

fn all_fingers() -> [bool; 10] {
    [true; 10]
}

impl Default for ClipFlags {
    fn default() -> ClipFlags {
        ClipFlags { no_fingers_in_source: false, mirrored: false, finger_mask: all_fingers() }
    }
}

/// A canonical human clip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HumanClip {
    pub name: String,
    pub fps: f64,
    pub frames: Vec<HumanFrame>,
    /// Subject standing height (m).
    pub subject_height: f64,
    /// Source file the clip came from.
    pub source: String,
    /// The rig mapping (or body model) used to convert it.
    pub mapping: String,
    /// Motion regime label when known (low-activity, locomotion, manipulation,
    /// close-bimanual, gate-transition).
    pub regime: Option<String>,
    pub flags: ClipFlags,
    /// Name of the clip this one mirrors, if any.
    pub mirror_of: Option<String>,
}

impl HumanClip {
    pub fn duration(&self) -> f64 {
        if self.frames.is_empty() {
            0.0
        } else {
            (self.frames.len() - 1) as f64 / self.fps
        }
    }
}
