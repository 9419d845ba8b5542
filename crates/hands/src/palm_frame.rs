//! The human palm frame, built from the hand keypoints alone.
//!
//! Input formats disagree on what a "wrist orientation" means (BVH rigs, MANO, MediaPipe
//! each attach the wrist frame differently), and a wrong wrist convention silently
//! rotates every retargeted vector. So, as dex-retargeting does for MediaPipe, the frame
//! comes from four keypoints (MANO/MediaPipe indices):
//!
//! - origin: the wrist (0);
//! - z: wrist (0) → middle-finger MCP (9), normalized;
//! - y: the knuckle line little MCP (17) → index MCP (5) for the right hand, index →
//!   little for the left hand, made orthogonal to z; it points toward the thumb on the
//!   right hand and away from it on the left, as the robot's palm sites do;
//! - x = y × z: the palm normal, pointing out of the palm (the side the fingers curl to).
//!
//! This is the robot's palm-frame convention (design.md §4.4: x palm normal, z wrist→middle
//! finger), so a vector expressed in this frame can be compared with the same vector
//! expressed in the robot's palm site frame. `HandFrame::wrist_quat` is not used.

use crate::kinematics::{cross, dot, mat_t_vec, norm, sub};

/// Keypoints this module reads (MANO/MediaPipe order).
const WRIST: usize = 0;
const INDEX_MCP: usize = 5;
const MIDDLE_MCP: usize = 9;
const LITTLE_MCP: usize = 17;

/// Smallest wrist→middle-MCP and knuckle-line lengths accepted as a real hand (m).
const MIN_PALM_LENGTH: f64 = 0.02;
const MIN_PALM_WIDTH: f64 = 0.01;
/// Keypoints farther than this from the wrist cannot belong to a human hand (m).
const MAX_REACH: f64 = 0.40;

/// Why a frame's keypoints cannot be retargeted; the retargeter then holds its output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Degenerate {
    /// A keypoint coordinate is NaN or infinite.
    NonFinite,
    /// Wrist, middle MCP and knuckle line too short or collinear (e.g. all zero).
    CollapsedPalm,
    /// A keypoint lies implausibly far from the wrist.
    OutOfReach,
}

impl std::fmt::Display for Degenerate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Degenerate::NonFinite => "non-finite keypoint",
            Degenerate::CollapsedPalm => "collapsed palm (wrist, middle MCP and knuckle line degenerate)",
            Degenerate::OutOfReach => "keypoint farther than 0.4 m from the wrist",
        })
    }
}

/// A rigid frame in the world: columns of `rot` are the frame's x, y, z axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PalmFrame {
    pub origin: [f64; 3],
    pub rot: [[f64; 3]; 3],
}

impl PalmFrame {
    /// A world point expressed in this frame.
    pub fn to_local(&self, p: [f64; 3]) -> [f64; 3] {
        mat_t_vec(&self.rot, sub(p, self.origin))
    }
}

/// Builds the palm frame of a left (`right = false`) or right hand from its 21 world
/// keypoints, after checking they describe a plausible hand.
pub fn human_palm_frame(keypoints: &[[f64; 3]; 21], right: bool) -> Result<PalmFrame, Degenerate> {
    if keypoints.iter().flatten().any(|v| !v.is_finite()) {
        return Err(Degenerate::NonFinite);
    }
    let wrist = keypoints[WRIST];
    if keypoints.iter().any(|p| norm(sub(*p, wrist)) > MAX_REACH) {
        return Err(Degenerate::OutOfReach);
    }
    let along = sub(keypoints[MIDDLE_MCP], wrist);
    let length = norm(along);
    if length < MIN_PALM_LENGTH {
        return Err(Degenerate::CollapsedPalm);
    }
    let z = [along[0] / length, along[1] / length, along[2] / length];
    let knuckles = if right { sub(keypoints[INDEX_MCP], keypoints[LITTLE_MCP]) } else { sub(keypoints[LITTLE_MCP], keypoints[INDEX_MCP]) };
    let k = dot(knuckles, z);
    let across = [knuckles[0] - k * z[0], knuckles[1] - k * z[1], knuckles[2] - k * z[2]];
    let width = norm(across);
    if width < MIN_PALM_WIDTH {
        return Err(Degenerate::CollapsedPalm);
    }
    let y = [across[0] / width, across[1] / width, across[2] / width];
    let x = cross(y, z);
    Ok(PalmFrame { origin: wrist, rot: [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]] })
}
