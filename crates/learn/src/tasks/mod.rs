//! The task registry: a task name and its `[task]` table in, a batched [`Env`] out.
//! New environments (the teleop plant) are added here.

pub mod cartpole;

use crate::config::TaskConfig;
use crate::env::Env;

/// Names `make_env` accepts.
pub const TASKS: &[&str] = &["cartpole"];

/// Why [`make_env`] could not build the task a config names.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error("unknown task '{name}' (known: {})", TASKS.join(", "))]
    Unknown { name: String },
    #[error("[task] table of cartpole")]
    CartPoleTable(#[source] Box<toml::de::Error>),
    #[error(transparent)]
    CartPole(#[from] cartpole::CartPoleError),
}

pub fn make_env(task: &TaskConfig) -> Result<Box<dyn Env>, TaskError> {
    let params = toml::Value::Table(task.params.clone());
    match task.name.as_str() {
        "cartpole" => {
            let cfg: cartpole::CartPoleConfig = params.try_into().map_err(|e| TaskError::CartPoleTable(Box::new(e)))?;
            Ok(Box::new(cartpole::CartPole::new(&cfg, task.num_envs)?))
        }
        other => Err(TaskError::Unknown { name: other.to_string() }),
    }
}
