//! A learned whole-body tracker loaded from an ONNX file, run per tick by the
//! project's allocation-free inference (`bodyhand_policy::inference::DeployedActor`).
//!
//! The file declares its interface in its `metadata_props` (BeyondMimic's style; the
//! keys and observation terms are listed in [`tracker_observation`]). Robot body joints
//! the policy does not drive follow the reference.
//!
//! [`tracker_observation`]: crate::control::tracker_observation

use crate::control::state::RobotState;
use crate::control::tracker::{BodyTracker, TrackerInfo};
use crate::control::tracker_observation::{InterfaceProblem, TrackerInterfaceError, TrackerObservation};
use crate::control::window::ReferenceWindow;
use crate::error::PlantError;
use bodyhand_policy::env::StateError;
use bodyhand_policy::inference::{ActorScratch, DeployedActor};
use bodyhand_robot::Robot;
use std::path::Path;
use std::sync::Arc;

pub struct LearnedTracker {
    info: TrackerInfo,
    actor: Arc<DeployedActor>,
    scratch: ActorScratch,
    obs: Vec<f32>,
    act: Vec<f32>,
    interface: TrackerObservation,
    /// The robot's body joints (profile order): default, scale, qpos address.
    body: Vec<(f64, f64, usize)>,
    /// The previous tick's action offsets (q_ref or q0 per policy joint).
    last_offset: Vec<f64>,
    last_raw: Vec<f32>,
}

impl LearnedTracker {
    pub fn load(path: &Path, robot: &Robot) -> Result<LearnedTracker, PlantError> {
        let actor = DeployedActor::load(path)?;
        let meta = actor.metadata_props().to_vec();
        Ok(Self::new(actor, &meta, path, robot)?)
    }

    /// The tracker of `actor`, declared by its ONNX `metadata_props` (`meta`); `path`
    /// names it in errors and reports.
    pub fn new(
        actor: DeployedActor,
        meta: &[(String, String)],
        path: &Path,
        robot: &Robot,
    ) -> Result<LearnedTracker, TrackerInterfaceError> {
        let interface = TrackerObservation::from_metadata(meta, path, robot)?;
        let n = interface.joints.len();
        let total = interface.dim();
        if total != actor.obs_dim {
            return Err(InterfaceProblem::ObservationSize { terms: total, network: actor.obs_dim }.of(path));
        }
        if actor.action_dim != n {
            return Err(InterfaceProblem::ActionSize { outputs: actor.action_dim, joints: n }.of(path));
        }
        let body = robot.body_joints.iter().map(|j| (j.default_pos, j.action_scale, j.qpos_adr)).collect();
        let scratch = actor.scratch();
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "learned".into());
        let last_offset = interface.joints.iter().map(|j| j.default).collect();
        Ok(LearnedTracker {
            info: TrackerInfo { name, source: Some(path.to_path_buf()) },
            obs: vec![0.0; actor.obs_dim],
            act: vec![0.0; n],
            actor: Arc::new(actor),
            scratch,
            interface,
            body,
            last_offset,
            last_raw: vec![0.0; n],
        })
    }

    pub fn interface(&self) -> &TrackerObservation {
        &self.interface
    }
}

impl BodyTracker for LearnedTracker {
    fn info(&self) -> &TrackerInfo {
        &self.info
    }

    fn reset(&mut self, _state: &RobotState) {
        self.last_raw.fill(0.0);
        for (o, j) in self.last_offset.iter_mut().zip(&self.interface.joints) {
            *o = j.default;
        }
    }

    fn act(&mut self, state: &RobotState, window: &dyn ReferenceWindow, prev_action: &[f64], out: &mut [f64]) {
        // The previous action in the policy's units: what was actually applied (the
        // residual included), relative to last tick's offsets.
        for (k, j) in self.interface.joints.iter().enumerate() {
            let (d, s, _) = self.body[j.body];
            let q = d + prev_action[j.body] * s;
            self.last_raw[k] = ((q - self.last_offset[k]) / j.scale) as f32;
        }
        self.interface.write(state, window, &self.last_raw, &mut self.obs);
        self.actor.forward(&self.obs, &mut self.scratch, &mut self.act);
        let f0 = window.frame(0);
        // Joints the policy does not drive follow the reference.
        for (a, &(d, s, adr)) in out.iter_mut().zip(&self.body) {
            *a = (f0.q_ref[adr] - d) / s;
        }
        for (k, j) in self.interface.joints.iter().enumerate() {
            let offset = self.interface.offset(j, &f0);
            self.last_offset[k] = offset;
            let q = offset + j.scale * self.act[k] as f64;
            let (d, s, _) = self.body[j.body];
            out[j.body] = (q - d) / s;
        }
    }

    /// Last tick's action offsets, then the previous action in the policy's units.
    fn save_state(&self) -> Vec<f64> {
        self.last_offset.iter().copied().chain(self.last_raw.iter().map(|a| *a as f64)).collect()
    }

    fn load_state(&mut self, state: &[f64]) -> Result<(), StateError> {
        let n = self.last_raw.len();
        if state.len() != 2 * n {
            return Err(StateError::Mismatch(format!("tracker '{}': {} state values, {} expected", self.info.name, state.len(), 2 * n)));
        }
        self.last_offset.copy_from_slice(&state[..n]);
        for (r, s) in self.last_raw.iter_mut().zip(&state[n..]) {
            *r = *s as f32;
        }
        Ok(())
    }

    /// A copy with its own inference buffers (one per parallel environment).
    fn boxed_clone(&self) -> Box<dyn BodyTracker> {
        Box::new(LearnedTracker {
            info: self.info.clone(),
            actor: self.actor.clone(),
            scratch: self.actor.scratch(),
            obs: self.obs.clone(),
            act: self.act.clone(),
            interface: self.interface.clone(),
            body: self.body.clone(),
            last_offset: self.last_offset.clone(),
            last_raw: self.last_raw.clone(),
        })
    }
}
