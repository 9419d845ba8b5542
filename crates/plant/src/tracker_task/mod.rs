//! The tracker training task: a whole-body tracker learned with PPO on the plant, so
//! the robot balances and steps by itself and the support harness can be annealed to
//! zero. Its `[task]` table (configs/tracker.toml) names the training corpus, the robot
//! and plant configuration, the observation's future frames, reward weights, pushes,
//! start perturbations, the harness curriculum and the start sampler.
//!
//! In: the `[task]` table. Out: a vectorized environment ([`TrackerVecEnv`]); the
//! trained actor is exported with the BeyondMimic-style metadata that
//! [`crate::control::LearnedTracker`] loads as a `BodyTracker` (`--tracker FILE`).
//! Inside: [`env`] (one episode), [`reward`] (tracking terms), [`curriculum`] (harness
//! schedule and adaptive starts), [`vec_env`] (N environments, checkpointed state).

pub mod curriculum;
pub mod env;
pub mod reward;
pub mod vec_env;

use crate::control::{TrackerObservation, TrackerTerm};
use crate::error::PlantError;
use crate::training::{default_robot, load_training_corpus};
use bodyhand_fileio::InvalidSetting;
use bodyhand_policy::config::TaskConfig;
use bodyhand_robot::Robot;
use curriculum::{HarnessCurriculum, StartSampling};
use env::{Pushes, StartPerturbation, TrackerTerminations};
use reward::TrackingRewardConfig;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
pub use vec_env::TrackerVecEnv;

pub const TASK: &str = "tracker";

fn default_future() -> Vec<usize> {
    vec![3, 6, 9]
}
fn default_observation() -> Vec<String> {
    [
        "command",
        "motion_anchor_pos_b",
        "motion_anchor_ori_b",
        "base_ang_vel",
        "projected_gravity",
        "joint_pos",
        "joint_vel",
        "actions",
        "future_command",
    ]
    .map(String::from)
    .to_vec()
}
fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerTaskConfig {
    /// Training corpus: a directory with suite.json (`bodyhand suite build`).
    pub corpus: PathBuf,
    #[serde(default = "default_robot")]
    pub robot: PathBuf,
    #[serde(default)]
    pub plant_config: Option<PathBuf>,
    #[serde(default)]
    pub gate_config: Option<PathBuf>,
    /// Actor observation terms, in order (names in `control::tracker_observation`).
    #[serde(default = "default_observation")]
    pub observation: Vec<String>,
    /// Future reference frames the `future_command` term carries (1..9; the live buffer
    /// holds nine).
    #[serde(default = "default_future")]
    pub future_offsets: Vec<usize>,
    /// Factor on the plant's domain-randomization ranges (friction, masses, PD gains).
    #[serde(default = "one")]
    pub randomization_scale: f64,
    #[serde(default)]
    pub reward: TrackingRewardConfig,
    #[serde(default)]
    pub pushes: Pushes,
    #[serde(default)]
    pub start_perturbation: StartPerturbation,
    #[serde(default)]
    pub terminations: TrackerTerminations,
    #[serde(default)]
    pub harness: HarnessCurriculum,
    #[serde(default)]
    pub start_sampling: StartSampling,
}

impl TrackerTaskConfig {
    pub fn parse(task: &TaskConfig) -> Result<TrackerTaskConfig, PlantError> {
        let cfg: TrackerTaskConfig =
            toml::Value::Table(task.params.clone()).try_into().map_err(|e| PlantError::TaskTable { task: TASK, source: Box::new(e) })?;
        cfg.validate().map_err(|source| PlantError::TaskInvalid { task: TASK, source })?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), InvalidSetting> {
        for t in &self.observation {
            TrackerTerm::parse(t).ok_or_else(|| InvalidSetting::new("observation", format!("'{t}'"), "is not a known term"))?;
        }
        if let Some(k) = self.future_offsets.iter().find(|k| !(1..crate::control::HORIZON).contains(k)) {
            return Err(InvalidSetting::new("future_offsets", k, format!("is not a frame offset in 1..{}", crate::control::HORIZON - 1)));
        }
        if !(0.0..=1.0).contains(&self.randomization_scale) {
            return Err(InvalidSetting::new("randomization_scale", self.randomization_scale, "must be in [0, 1]"));
        }
        self.pushes.validate()?;
        self.start_sampling.validate()?;
        self.terminations.validate()?;
        self.harness.validate()
    }

    /// The tracker's interface on `robot`.
    pub fn interface(&self, robot: &Robot) -> TrackerObservation {
        let terms = self.observation.iter().filter_map(|t| TrackerTerm::parse(t)).collect();
        TrackerObservation::for_training(robot, terms, self.future_offsets.clone())
    }
}

pub struct TrackerTask {
    pub env: TrackerVecEnv,
    pub setup: crate::setup::PlantSetup,
    pub task: TrackerTaskConfig,
    pub clips: usize,
    pub frames: usize,
}

/// Builds the tracker task's environments from its `[task]` table.
pub fn make_tracker_task(task: &TaskConfig) -> Result<TrackerTask, PlantError> {
    let cfg = TrackerTaskConfig::parse(task)?;
    let (setup, refs) = load_training_corpus(&cfg.robot, cfg.plant_config.as_deref(), cfg.gate_config.as_deref(), &cfg.corpus, "tracker")?;
    let frames = refs.iter().map(|r| r.frames()).sum();
    let clips = refs.len();
    let env = TrackerVecEnv::new(setup.model.clone(), refs, task.num_envs, &cfg);
    Ok(TrackerTask { env, setup, task: cfg, clips, frames })
}
