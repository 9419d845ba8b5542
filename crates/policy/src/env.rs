//! The environment interface the runner trains against: a batch of `num_envs` copies
//! stepped together. Actor and critic observations are separate (an asymmetric critic
//! is the normal case, not an add-on). Environments reset themselves when an episode
//! ends, so the observation returned for a finished environment is its next episode's first.

use serde::{Deserialize, Serialize};

/// Why [`Env::load_state`] refused saved bytes: they are of another environment, or
/// they do not decode. The runner prefixes the checkpoint's path.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    /// The state does not fit this environment (sizes, robot, corpus) or is cut short.
    #[error("{0}")]
    Mismatch(String),
    /// The state is not the JSON the environment writes.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// MuJoCo refused the saved physics state.
    #[error("restoring MuJoCo state")]
    Physics(#[source] bodyhand_robot::mj::MjDataError),
}

/// A named, contiguous slice of an observation or action vector.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Segment {
    pub name: String,
    pub offset: usize,
    pub len: usize,
}

/// For each input of layout `to`, the input of layout `from` that carries the same value
/// (same segment name, same position in it), or None for a segment `from` lacks. Every
/// segment of `from` must appear in `to` with its length: an error names the first one
/// that does not.
pub fn input_rows(from: &[Segment], to: &[Segment]) -> Result<Vec<Option<usize>>, String> {
    for f in from {
        match to.iter().find(|t| t.name == f.name) {
            None => return Err(format!("observation term '{}' of the checkpoint is not in this run's", f.name)),
            Some(t) if t.len != f.len => {
                return Err(format!("observation term '{}' has {} values in the checkpoint, {} in this run", f.name, f.len, t.len))
            }
            Some(_) => {}
        }
    }
    let mut rows = Vec::new();
    for t in to {
        let f = from.iter().find(|f| f.name == t.name);
        rows.extend((0..t.len).map(|k| f.map(|f| f.offset + k)));
    }
    Ok(rows)
}

/// Builds a layout from `(name, len)` pairs, offsets accumulated in order.
pub fn layout(parts: &[(&str, usize)]) -> Vec<Segment> {
    let mut offset = 0;
    parts
        .iter()
        .map(|&(name, len)| {
            let s = Segment { name: name.to_string(), offset, len };
            offset += len;
            s
        })
        .collect()
}

/// What a policy needs to know about an environment, and what ships with an exported policy.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EnvSpec {
    pub task: String,
    pub num_envs: usize,
    pub obs_dim: usize,
    pub critic_obs_dim: usize,
    pub action_dim: usize,
    pub obs_layout: Vec<Segment>,
    pub critic_obs_layout: Vec<Segment>,
    /// One name per action component (joint or actuator names).
    pub action_names: Vec<String>,
    /// Command = default_action + action_scale * action.
    pub action_scale: Vec<f64>,
    pub default_action: Vec<f64>,
    /// Control period (s).
    pub dt: f64,
    /// Episode length limit (steps); reaching it is a timeout, not a failure.
    pub max_episode_steps: usize,
}

/// Per-step outputs, one row per environment, written by the environment into buffers the
/// runner owns (allocated once).
#[derive(Debug, Clone)]
pub struct StepBuffers {
    pub obs: Vec<f32>,
    pub critic_obs: Vec<f32>,
    pub rewards: Vec<f32>,
    /// The episode ended this step (terminated or timed out).
    pub dones: Vec<bool>,
    /// The episode ended because of the time limit; the runner bootstraps its value.
    pub timeouts: Vec<bool>,
}

impl StepBuffers {
    pub fn new(spec: &EnvSpec) -> Self {
        let n = spec.num_envs;
        Self {
            obs: vec![0.0; n * spec.obs_dim],
            critic_obs: vec![0.0; n * spec.critic_obs_dim],
            rewards: vec![0.0; n],
            dones: vec![false; n],
            timeouts: vec![false; n],
        }
    }
}

pub trait Env: Send {
    fn spec(&self) -> &EnvSpec;

    /// Starts every environment afresh from `seed` and writes the first observations.
    /// With `random_episode_start`, each environment's step counter starts at a random point
    /// of its first episode.
    fn reset(&mut self, seed: u64, random_episode_start: bool, out: &mut StepBuffers);

    /// Applies `actions` (`num_envs x action_dim`, row-major) and writes the outcome.
    fn step(&mut self, actions: &[f32], out: &mut StepBuffers);

    /// Everything needed to continue bit-for-bit later (physics state, counters, RNG).
    fn save_state(&self) -> Vec<u8>;

    /// Training progress in [0, 1] (iteration / max_iterations), before each rollout:
    /// environments with a curriculum move it here.
    fn set_progress(&mut self, _fraction: f64) {}

    /// Figures to log for the rollout just collected (e.g. mean reward terms); called once
    /// per iteration, after the rollout.
    fn iteration_info(&mut self) -> Vec<(String, f64)> {
        Vec::new()
    }

    /// Extra panels of the run's curves: a title and the `iteration_info` keys drawn in
    /// it (e.g. a curriculum's schedule next to what drives it).
    fn plot_groups(&self) -> Vec<(String, Vec<String>)> {
        Vec::new()
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError>;

    /// Key/value pairs the exported ONNX file carries in its `metadata_props` next to
    /// bodyhand's own (e.g. a tracker's joint names, gains and observation terms).
    fn onnx_metadata(&self) -> Vec<(String, String)> {
        Vec::new()
    }
}
