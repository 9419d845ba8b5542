//! The reference a control tick reads: frame 0 is the one to command now, frames 1..9
//! the buffered future (50 Hz; the live buffer holds nine). Each frame carries what the
//! frozen generators and the action gate made of the human reference: the retargeted
//! posture and its velocity, the hand command q^H, the gate multipliers, and the
//! task-space reference the metrics and reward compare against.

use crate::geometry::{Mat3, V3};
use crate::reference::{FrameGeometry, PlantReference};
use bodyhand_coordination::GateMultipliers;
use bodyhand_motion::canonical::HumanFrame;

/// Frames a window holds: the current one and nine future ones.
pub const HORIZON: usize = 10;

#[derive(Debug, Clone, Copy)]
pub struct ReferenceFrame<'a> {
    pub human: &'a HumanFrame,
    /// Retargeted full posture (MuJoCo qpos of the robot, hands at their rest values).
    pub q_ref: &'a [f64],
    /// Its generalized velocity (central differences; free joint as MuJoCo stores it).
    pub qvel_ref: &'a [f64],
    /// DexPilot hand command q^H (rad), left hand first.
    pub q_hand: &'a [f64],
    pub gate: GateMultipliers,
    pub geometry: &'a FrameGeometry,
    /// β-scaled human thumb-to-finger distances, [hand][finger − 1].
    pub human_thumb_dist: &'a [[f64; 4]; 2],
}

impl ReferenceFrame<'_> {
    pub fn root_pos(&self) -> V3 {
        self.geometry.root_pos
    }
    pub fn root_rot(&self) -> &Mat3 {
        &self.geometry.root_rot
    }
}

pub trait ReferenceWindow {
    /// Frame `k` (0 = now); past the end of what is known it repeats the last frame.
    fn frame(&self, k: usize) -> ReferenceFrame<'_>;
}

/// A window into a clip's precomputed reference, frame `current` being now.
#[derive(Clone, Copy)]
pub struct ClipWindow<'a> {
    pub reference: &'a PlantReference,
    pub current: usize,
}

impl<'a> ClipWindow<'a> {
    pub fn new(reference: &'a PlantReference, current: usize) -> ClipWindow<'a> {
        ClipWindow { reference, current }
    }
}

impl ReferenceWindow for ClipWindow<'_> {
    fn frame(&self, k: usize) -> ReferenceFrame<'_> {
        let r = self.reference;
        let i = (self.current + k).min(r.frames() - 1);
        ReferenceFrame {
            human: &r.human[i],
            q_ref: &r.q_ref[i],
            qvel_ref: &r.qvel_ref[i],
            q_hand: &r.q_hand[i],
            gate: r.gate[i],
            geometry: &r.geometry[i],
            human_thumb_dist: &r.human_thumb_dist[i],
        }
    }
}
