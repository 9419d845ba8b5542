//! The task registry: a task name and its `[task]` table in, a batched [`Env`] out.
//! New environments (the teleop plant) are added here.

pub mod cartpole;

use crate::config::TaskConfig;
use crate::env::Env;
use anyhow::{bail, Context, Result};

/// Names `make_env` accepts.
pub const TASKS: &[&str] = &["cartpole"];

pub fn make_env(task: &TaskConfig) -> Result<Box<dyn Env>> {
    let params = toml::Value::Table(task.params.clone());
    match task.name.as_str() {
        "cartpole" => {
            let cfg: cartpole::CartPoleConfig = params.try_into().context("[task] table of cartpole")?;
            Ok(Box::new(cartpole::CartPole::new(&cfg, task.num_envs)?))
        }
        other => bail!("unknown task '{other}' (known: {})", TASKS.join(", ")),
    }
}
