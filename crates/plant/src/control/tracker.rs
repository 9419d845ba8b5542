//! The body tracker seam: whatever turns (robot state, reference window, previous
//! action) into the normalized body action a^B, q*_B = q0 + a^B ⊙ action_scale (the
//! profile's default pose and action scales). The residual coordinates its output; it is
//! frozen while the residual trains.
//!
//! Implementations: [`ReferenceTracker`] (a^B = the retargeted posture itself, the
//! nominal body a support harness keeps upright) and the learned tracker loaded from an
//! ONNX file (`learned`). The support harness is a plant aid, not part of any tracker.

use crate::control::state::RobotState;
use crate::control::window::ReferenceWindow;
use bodyhand_policy::env::StateError;
use bodyhand_robot::{JointInfo, Robot};
use serde::Serialize;
use std::path::PathBuf;

/// What a tracker is, for reports (`eval --json`, `teleop --json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackerInfo {
    pub name: String,
    /// The file it was loaded from (none for the reference tracker).
    pub source: Option<PathBuf>,
}

pub trait BodyTracker: Send + Sync {
    fn info(&self) -> &TrackerInfo;

    /// Starts an episode from `state` (the tracker forgets its history).
    fn reset(&mut self, state: &RobotState);

    /// The normalized body action for commanding `window.frame(0)`, profile body-joint
    /// order; `prev_action` is the previous tick's applied (merged) body action.
    fn act(&mut self, state: &RobotState, window: &dyn ReferenceWindow, prev_action: &[f64], out: &mut [f64]);

    /// An independent copy (one per parallel environment).
    fn boxed_clone(&self) -> Box<dyn BodyTracker>;

    /// The tracker's history between ticks, for checkpoints (empty when stateless).
    fn save_state(&self) -> Vec<f64> {
        Vec::new()
    }

    /// Restores what [`BodyTracker::save_state`] returned.
    fn load_state(&mut self, state: &[f64]) -> Result<(), StateError> {
        if state.is_empty() {
            Ok(())
        } else {
            Err(StateError::Mismatch(format!("tracker '{}' keeps no state, {} values given", self.info().name, state.len())))
        }
    }
}

/// a^B = (q_ref − q0) / action_scale: PD targets at the retargeted joint positions.
#[derive(Clone)]
pub struct ReferenceTracker {
    info: TrackerInfo,
    joints: Vec<JointInfo>,
}

impl ReferenceTracker {
    pub fn new(robot: &Robot) -> ReferenceTracker {
        ReferenceTracker { info: TrackerInfo { name: "reference".into(), source: None }, joints: robot.body_joints.clone() }
    }

    /// The reference tracker's action for one retargeted posture.
    pub fn action(joints: &[JointInfo], q_ref: &[f64], out: &mut [f64]) {
        for (a, j) in out.iter_mut().zip(joints) {
            *a = (q_ref[j.qpos_adr] - j.default_pos) / j.action_scale;
        }
    }
}

impl BodyTracker for ReferenceTracker {
    fn info(&self) -> &TrackerInfo {
        &self.info
    }
    fn reset(&mut self, _state: &RobotState) {}
    fn act(&mut self, _state: &RobotState, window: &dyn ReferenceWindow, _prev_action: &[f64], out: &mut [f64]) {
        Self::action(&self.joints, window.frame(0).q_ref, out);
    }
    fn boxed_clone(&self) -> Box<dyn BodyTracker> {
        Box::new(self.clone())
    }
}

/// The tracker a `--tracker` flag names: `reference`, or the path of a learned
/// tracker's ONNX file.
pub fn load(spec: &str, robot: &Robot) -> Result<Box<dyn BodyTracker>, crate::error::PlantError> {
    if spec == "reference" {
        return Ok(Box::new(ReferenceTracker::new(robot)));
    }
    let path = std::path::Path::new(spec);
    if !path.is_file() {
        return Err(crate::error::PlantError::TrackerSpec { spec: spec.to_string() });
    }
    Ok(Box::new(crate::control::learned_tracker::LearnedTracker::load(path, robot)?))
}
