//! bodyhand-tasks: the task registry. In: a training configuration's `[task]` table
//! (`name`, `num_envs` and the task's own keys). Out: the task, built and checked, and
//! from it the batched [`Env`] the learner trains against. One registry serves
//! `bodyhand train`, `bench ppo` and the Python package's `envs.make`.
//!
//! - `cartpole` ([`cartpole`]): the learner's validation task, on MuJoCo.
//! - `residual`: the gated residual body–hand task (`bodyhand_plant::training`).
//! - `tracker`: the learned body tracker's task (`bodyhand_plant::tracker_task`).

pub mod cartpole;

use bodyhand_plant::tracker_task::TrackerTask;
use bodyhand_plant::training::ResidualTask;
use bodyhand_policy::config::TaskConfig;
use bodyhand_policy::env::Env;

/// Names [`make_task`] accepts.
pub const TASKS: &[&str] = &["cartpole", bodyhand_plant::training::TASK, bodyhand_plant::tracker_task::TASK];

/// Why [`make_task`] could not build the task a config names.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error("unknown task '{name}' (known: {})", TASKS.join(", "))]
    Unknown { name: String },
    #[error("[task] table of cartpole")]
    CartPoleTable(#[source] Box<toml::de::Error>),
    #[error(transparent)]
    CartPole(#[from] cartpole::CartPoleError),
    #[error(transparent)]
    Plant(#[from] bodyhand_plant::PlantError),
}

/// A built task: its environment, with what the task knows about itself beside it (the
/// residual task's corpus and constant gates, the tracker task's corpus and setup) for
/// the caller that writes a run folder.
pub enum Task {
    CartPole(Box<cartpole::CartPole>),
    Residual(Box<ResidualTask>),
    Tracker(Box<TrackerTask>),
}

impl Task {
    /// The batched environment the learner steps.
    pub fn into_env(self) -> Box<dyn Env> {
        match self {
            Task::CartPole(e) => e,
            Task::Residual(t) => Box::new(t.env),
            Task::Tracker(t) => Box::new(t.env),
        }
    }
}

/// The task `task.name` names, built from its table.
pub fn make_task(task: &TaskConfig) -> Result<Task, TaskError> {
    match task.name.as_str() {
        "cartpole" => {
            let params = toml::Value::Table(task.params.clone());
            let cfg: cartpole::CartPoleConfig = params.try_into().map_err(|e| TaskError::CartPoleTable(Box::new(e)))?;
            Ok(Task::CartPole(Box::new(cartpole::CartPole::new(&cfg, task.num_envs)?)))
        }
        bodyhand_plant::training::TASK => Ok(Task::Residual(Box::new(bodyhand_plant::training::make_residual_task(task)?))),
        bodyhand_plant::tracker_task::TASK => Ok(Task::Tracker(Box::new(bodyhand_plant::tracker_task::make_tracker_task(task)?))),
        other => Err(TaskError::Unknown { name: other.to_string() }),
    }
}

/// [`make_task`]'s environment.
pub fn make_env(task: &TaskConfig) -> Result<Box<dyn Env>, TaskError> {
    Ok(make_task(task)?.into_env())
}
