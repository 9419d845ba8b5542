//! [`Controller`]: one 50 Hz control tick, the type evaluation, training and the live
//! loop all drive. `prepare` runs the frozen generators' side for the frame to command
//! (action gate, body tracker, hand command from the window), `write_observation` gives
//! the residual its input, `merge` applies the residual heads and yields the joint
//! targets; `tick` does all three with a [`ResidualPolicy`].
//!
//! Allocation-free per tick: every buffer is sized in `new`.

use crate::config::CorruptionConfig;
use crate::control::observation::{actor_layout, dim, write_actor_observation, Corruption, NominalCommands, ObsWriter};
use crate::control::state::RobotState;
use crate::control::tracker::{BodyTracker, TrackerInfo};
use crate::control::window::ReferenceWindow;
use bodyhand_coordination::{merge_commands, GateMultipliers, MergeLayout};
use bodyhand_policy::env::StateError;
use bodyhand_policy::inference::{ActorScratch, DeployedActor};
use bodyhand_robot::Robot;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

pub struct Controller {
    robot: Arc<Robot>,
    layout: MergeLayout,
    tracker: Box<dyn BodyTracker>,
    /// Fixed action-gate multipliers (the Constant Action Gate condition).
    pub gate_override: Option<GateMultipliers>,
    nb: usize,
    /// Nominal commands of the prepared frame.
    a_body: Vec<f64>,
    q_hand: Vec<f64>,
    gate: GateMultipliers,
    /// Raw residual heads of the last merge (0 when none were given).
    u: Vec<f64>,
    /// Merged commands of the last tick: ã^B (normalized) then q̃^H (rad).
    merged: Vec<f64>,
    /// Applied residual (merged − nominal) of the last and the previous tick.
    applied: Vec<f64>,
    prev_applied: Vec<f64>,
    /// Joint position targets of the last tick: body (q0 + ã^B ⊙ scale), then hand.
    targets: Vec<f64>,
}

impl Controller {
    pub fn new(robot: Arc<Robot>, layout: MergeLayout, tracker: Box<dyn BodyTracker>) -> Controller {
        let (nb, nh) = (robot.body_joints.len(), robot.hand_joints.len());
        debug_assert_eq!(layout.body_bound.len(), nb);
        debug_assert_eq!(layout.hand_bound.len(), nh);
        let n = nb + nh;
        Controller {
            robot,
            layout,
            tracker,
            gate_override: None,
            nb,
            a_body: vec![0.0; nb],
            q_hand: vec![0.0; nh],
            gate: GateMultipliers { manip: 0.5, loco: 0.5 },
            u: vec![0.0; n],
            merged: vec![0.0; n],
            applied: vec![0.0; n],
            prev_applied: vec![0.0; n],
            targets: vec![0.0; n],
        }
    }

    pub fn robot(&self) -> &Arc<Robot> {
        &self.robot
    }
    pub fn layout(&self) -> &MergeLayout {
        &self.layout
    }
    pub fn tracker(&self) -> &TrackerInfo {
        self.tracker.info()
    }
    /// Residual channels: body joints then hand joints.
    pub fn residual_dim(&self) -> usize {
        self.merged.len()
    }
    pub fn observation_dim(&self) -> usize {
        dim(&actor_layout(self.nb, self.q_hand.len()))
    }

    /// Starts an episode in `state` at `window.frame(0)`: the tracker forgets its history
    /// and the "previous" commands are that frame's nominal ones (nothing applied yet).
    pub fn reset(&mut self, state: &RobotState, window: &dyn ReferenceWindow) {
        self.tracker.reset(state);
        self.merged.fill(0.0);
        self.prepare(state, window);
        let nb = self.nb;
        self.merged[..nb].copy_from_slice(&self.a_body);
        self.merged[nb..].copy_from_slice(&self.q_hand);
        self.u.fill(0.0);
        self.applied.fill(0.0);
        self.prev_applied.fill(0.0);
        self.write_targets();
    }

    /// The nominal commands for commanding `window.frame(0)` from `state`: action gate,
    /// body tracker (fed the last merged body action), hand command.
    pub fn prepare(&mut self, state: &RobotState, window: &dyn ReferenceWindow) {
        let f = window.frame(0);
        self.gate = self.gate_override.unwrap_or(f.gate);
        self.q_hand.copy_from_slice(f.q_hand);
        let (prev, _) = self.merged.split_at(self.nb);
        self.tracker.act(state, window, prev, &mut self.a_body);
    }

    /// The residual's actor observation for the prepared frame.
    pub fn write_observation(
        &self,
        state: &RobotState,
        window: &dyn ReferenceWindow,
        corruption: Option<(&mut ChaCha8Rng, CorruptionConfig)>,
        out: &mut [f32],
    ) {
        let mut noise = corruption.map(|(rng, cfg)| Corruption { rng, cfg });
        let nominal = NominalCommands { a_body: &self.a_body, q_hand: &self.q_hand, gate: self.gate, prev_merged: &self.merged };
        let mut w = ObsWriter::new(out);
        write_actor_observation(&mut w, &self.robot, state, window, &nominal, &mut noise);
        debug_assert_eq!(w.written(), self.observation_dim());
    }

    /// Merges the prepared nominal commands with the raw residual heads `u` (body then
    /// hand; None: zero heads, the same path) at residual authority α ∈ [0, 1], and
    /// returns the joint position targets (body then hand, rad).
    pub fn merge(&mut self, u: Option<&[f32]>, authority: f64) -> &[f64] {
        std::mem::swap(&mut self.applied, &mut self.prev_applied);
        match u {
            Some(u) => {
                for (d, s) in self.u.iter_mut().zip(u) {
                    *d = *s as f64;
                }
            }
            None => self.u.fill(0.0),
        }
        let nb = self.nb;
        let (body, hand) = self.merged.split_at_mut(nb);
        let (ub, uh) = self.u.split_at(nb);
        merge_commands(&self.layout, self.gate, authority.clamp(0.0, 1.0), &self.a_body, &self.q_hand, ub, uh, body, hand);
        for i in 0..nb {
            self.applied[i] = self.merged[i] - self.a_body[i];
        }
        for (i, q) in self.q_hand.iter().enumerate() {
            self.applied[nb + i] = self.merged[nb + i] - q;
        }
        self.write_targets();
        &self.targets
    }

    fn write_targets(&mut self) {
        let nb = self.nb;
        for ((t, a), j) in self.targets.iter_mut().zip(&self.merged[..nb]).zip(&self.robot.body_joints) {
            *t = j.default_pos + a * j.action_scale;
        }
        self.targets[nb..].copy_from_slice(&self.merged[nb..]);
    }

    /// One whole tick: prepare, the residual policy's heads (when there is one and the
    /// authority is not zero), merge. Returns the joint position targets.
    pub fn tick(
        &mut self,
        state: &RobotState,
        window: &dyn ReferenceWindow,
        policy: Option<&mut ResidualPolicy>,
        authority: f64,
    ) -> &[f64] {
        self.prepare(state, window);
        match policy {
            Some(p) if authority > 0.0 => {
                self.write_observation(state, window, None, &mut p.obs);
                p.actor.forward(&p.obs, &mut p.scratch, &mut p.u);
                self.merge(Some(&p.u), authority)
            }
            _ => self.merge(None, authority),
        }
    }

    pub fn gate(&self) -> GateMultipliers {
        self.gate
    }
    /// The tracker's a^B of the prepared frame.
    pub fn tracker_action(&self) -> &[f64] {
        &self.a_body
    }
    pub fn hand_command(&self) -> &[f64] {
        &self.q_hand
    }
    pub fn merged(&self) -> &[f64] {
        &self.merged
    }
    pub fn targets(&self) -> &[f64] {
        &self.targets
    }
    pub fn body_targets(&self) -> &[f64] {
        &self.targets[..self.nb]
    }
    pub fn hand_targets(&self) -> &[f64] {
        &self.targets[self.nb..]
    }
    pub fn residual_heads(&self) -> &[f64] {
        &self.u
    }
    pub fn applied(&self) -> &[f64] {
        &self.applied
    }
    pub fn prev_applied(&self) -> &[f64] {
        &self.prev_applied
    }
}

/// The gate multipliers as `[m^M, m^L]` in checkpoints, as they were written before the
/// state named them, so older checkpoints still load.
mod gate_as_pair {
    use bodyhand_coordination::GateMultipliers;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(g: &GateMultipliers, s: S) -> Result<S::Ok, S::Error> {
        [g.manip, g.loco].serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<GateMultipliers, D::Error> {
        let [manip, loco] = <[f64; 2]>::deserialize(d)?;
        Ok(GateMultipliers { manip, loco })
    }
}

/// A controller's state between ticks (checkpoints of training environments).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ControllerState {
    pub a_body: Vec<f64>,
    pub q_hand: Vec<f64>,
    #[serde(with = "gate_as_pair")]
    pub gate: GateMultipliers,
    pub u: Vec<f64>,
    pub merged: Vec<f64>,
    pub applied: Vec<f64>,
    pub prev_applied: Vec<f64>,
    pub targets: Vec<f64>,
    pub tracker: Vec<f64>,
}

impl Controller {
    pub fn save(&self) -> ControllerState {
        ControllerState {
            a_body: self.a_body.clone(),
            q_hand: self.q_hand.clone(),
            gate: self.gate,
            u: self.u.clone(),
            merged: self.merged.clone(),
            applied: self.applied.clone(),
            prev_applied: self.prev_applied.clone(),
            targets: self.targets.clone(),
            tracker: self.tracker.save_state(),
        }
    }

    /// Restores a state saved by [`Controller::save`] on a controller of the same robot.
    pub fn restore(&mut self, s: &ControllerState) -> Result<(), StateError> {
        let n = self.merged.len();
        if s.a_body.len() != self.nb
            || s.q_hand.len() != n - self.nb
            || [&s.u, &s.merged, &s.applied, &s.prev_applied, &s.targets].iter().any(|v| v.len() != n)
        {
            return Err(StateError::Mismatch("controller state does not match this robot".into()));
        }
        self.a_body.copy_from_slice(&s.a_body);
        self.q_hand.copy_from_slice(&s.q_hand);
        self.gate = s.gate;
        self.u.copy_from_slice(&s.u);
        self.merged.copy_from_slice(&s.merged);
        self.applied.copy_from_slice(&s.applied);
        self.prev_applied.copy_from_slice(&s.prev_applied);
        self.targets.copy_from_slice(&s.targets);
        self.tracker.load_state(&s.tracker)
    }
}

impl Clone for Controller {
    fn clone(&self) -> Controller {
        Controller {
            robot: self.robot.clone(),
            layout: self.layout.clone(),
            tracker: self.tracker.boxed_clone(),
            gate_override: self.gate_override,
            nb: self.nb,
            a_body: self.a_body.clone(),
            q_hand: self.q_hand.clone(),
            gate: self.gate,
            u: self.u.clone(),
            merged: self.merged.clone(),
            applied: self.applied.clone(),
            prev_applied: self.prev_applied.clone(),
            targets: self.targets.clone(),
        }
    }
}

/// A residual policy whose network sizes do not fit the controller it should drive.
#[derive(Debug, thiserror::Error)]
#[error("the policy has {inputs} inputs / {outputs} outputs, this robot's residual needs {needs_inputs} / {needs_outputs}")]
pub struct PolicySizeError {
    pub inputs: usize,
    pub outputs: usize,
    pub needs_inputs: usize,
    pub needs_outputs: usize,
}

/// An exported residual actor with its per-thread buffers (deterministic raw heads u).
pub struct ResidualPolicy {
    pub actor: Arc<DeployedActor>,
    scratch: ActorScratch,
    obs: Vec<f32>,
    u: Vec<f32>,
}

impl ResidualPolicy {
    pub fn new(actor: Arc<DeployedActor>) -> ResidualPolicy {
        let scratch = actor.scratch();
        ResidualPolicy { obs: vec![0.0; actor.obs_dim], u: vec![0.0; actor.action_dim], scratch, actor }
    }

    /// Whether the actor fits `controller`'s observation and residual sizes; the error
    /// names the first mismatch.
    pub fn check(&self, controller: &Controller) -> Result<(), PolicySizeError> {
        let (o, a) = (controller.observation_dim(), controller.residual_dim());
        if self.actor.obs_dim != o || self.actor.action_dim != a {
            return Err(PolicySizeError { inputs: self.actor.obs_dim, outputs: self.actor.action_dim, needs_inputs: o, needs_outputs: a });
        }
        Ok(())
    }
}
