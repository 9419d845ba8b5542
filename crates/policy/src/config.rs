//! The training configuration: one TOML file holds the task, the policy, every PPO
//! hyperparameter and the runner's schedule. Defaults follow rsl_rl.

use bodyhand_fileio::InvalidSetting;
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub task: TaskConfig,
    #[serde(default)]
    pub policy: PolicyConfig,
    #[serde(default)]
    pub algorithm: PpoConfig,
    #[serde(default)]
    pub runner: RunnerConfig,
}

/// Which environment to build and how many copies of it; the remaining keys belong to
/// the task and are checked by its constructor.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TaskConfig {
    pub name: String,
    pub num_envs: usize,
    #[serde(flatten)]
    pub params: toml::Table,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    pub actor_hidden_dims: Vec<usize>,
    pub critic_hidden_dims: Vec<usize>,
    /// Standard deviation of the Gaussian policy at initialization.
    pub init_noise_std: f64,
    /// Bounds on the learnable log standard deviation.
    pub log_std_min: f64,
    pub log_std_max: f64,
    /// Zero the actor's last layer so the initial mean action is exactly zero (the residual
    /// policy starts as direct composition this way).
    pub zero_init_actor_output: bool,
    /// Output heads on a shared trunk. Empty: one MLP (obs -> actor_hidden_dims -> actions).
    /// Otherwise actor_hidden_dims is the trunk (ELU after its last layer too) and each head
    /// maps the trunk features through its own hidden layers to its slice of the action,
    /// heads concatenated in order (their sizes must sum to the action dimension).
    pub actor_heads: Vec<HeadConfig>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HeadConfig {
    pub name: String,
    pub size: usize,
    #[serde(default)]
    pub hidden_dims: Vec<usize>,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            actor_hidden_dims: vec![256, 256, 256],
            critic_hidden_dims: vec![256, 256, 256],
            init_noise_std: 1.0,
            log_std_min: -5.0,
            log_std_max: 2.0,
            zero_init_actor_output: false,
            actor_heads: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// rsl_rl's rule: the learning rate is multiplied or divided by 1.5 before every
    /// minibatch step whose KL is below half or above twice `desired_kl`. With many
    /// minibatches per update it sweeps its bounds within one update (up while the
    /// first minibatches, still at KL ≈ 0, pass; down after the overshoot), so the value
    /// logged at the end of an update says little.
    Adaptive,
    /// The same rule applied once per update on the update's mean KL: the learning rate
    /// moves smoothly inside its bounds and the KL settles near the target.
    AdaptivePerUpdate,
    Fixed,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    pub clip_param: f64,
    pub gamma: f64,
    pub lam: f64,
    pub value_loss_coef: f64,
    pub use_clipped_value_loss: bool,
    pub entropy_coef: f64,
    pub num_learning_epochs: usize,
    pub num_mini_batches: usize,
    pub learning_rate: f64,
    pub schedule: LrSchedule,
    pub desired_kl: f64,
    /// The adaptive schedule keeps the learning rate inside [lr_min, lr_max].
    pub lr_min: f64,
    pub lr_max: f64,
    pub max_grad_norm: f64,
    /// Advantages normalized over the whole rollout batch (not per minibatch).
    pub normalize_advantage: bool,
    pub adam_beta1: f64,
    pub adam_beta2: f64,
    /// torch's Adam default; burn's own default (1e-5) is not used.
    pub adam_eps: f64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            clip_param: 0.2,
            gamma: 0.99,
            lam: 0.95,
            value_loss_coef: 1.0,
            use_clipped_value_loss: true,
            entropy_coef: 0.005,
            num_learning_epochs: 5,
            num_mini_batches: 4,
            learning_rate: 1e-3,
            schedule: LrSchedule::Adaptive,
            desired_kl: 0.01,
            lr_min: 1e-5,
            lr_max: 1e-2,
            max_grad_norm: 1.0,
            normalize_advantage: true,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_eps: 1e-8,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RunnerConfig {
    pub seed: u64,
    pub num_steps_per_env: usize,
    pub max_iterations: usize,
    /// A checkpoint every this many iterations (and at the end, and on SIGINT).
    pub save_interval: usize,
    pub empirical_normalization: bool,
    /// Start each environment at a random point of its first episode, so that episodes
    /// don't all end on the same step.
    pub init_at_random_ep_len: bool,
    /// The task counts as solved once the mean return of the last `return_window` episodes
    /// reaches this value.
    pub success_return: f64,
    pub return_window: usize,
    /// Stop as soon as the success return is reached.
    pub stop_when_solved: bool,
    /// A run folder whose checkpoint's networks and normalizers this run starts from
    /// (a warm start: `Runner::warm_start`); none: the configured initialization.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub init_from: Option<std::path::PathBuf>,
    /// On a warm start, restart the exploration noise at this standard deviation instead
    /// of keeping the one the other run learned (an entropy bonus can have grown it past
    /// what the task tolerates); none keeps it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warm_start_noise_std: Option<f64>,
}

impl Default for RunnerConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            num_steps_per_env: 24,
            max_iterations: 1500,
            save_interval: 50,
            empirical_normalization: true,
            init_at_random_ep_len: true,
            success_return: f64::INFINITY,
            return_window: 100,
            stop_when_solved: false,
            init_from: None,
            warm_start_noise_std: None,
        }
    }
}

/// Why a training config could not be used; each names the file. An underlying error
/// is the `source` (printed after the path in the error chain, not twice).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}")]
    Parse { path: String, source: toml::de::Error },
    #[error("{path}: {msg}")]
    Invalid { path: String, msg: String },
}

/// Reads a config file as a TOML table with its `base` chain resolved: a file may name
/// another (`base = "residual.toml"`, relative to itself) and give only what differs —
/// tables merge key by key, every other value (arrays of tables included) replaces.
/// A chain may be as long as a curriculum needs; one that comes back to a file already in
/// it is refused, naming that file.
fn load_table(path: &Path, chain: &mut Vec<std::path::PathBuf>) -> Result<toml::Table, ConfigError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: p.clone(), source })?;
    // Canonical, so `a/../b.toml` and `b.toml` are one file; the read above has shown it exists.
    let identity = path.canonicalize().map_err(|source| ConfigError::Read { path: p.clone(), source })?;
    if let Some(first) = chain.iter().position(|f| *f == identity) {
        let names: Vec<String> = chain[first..].iter().chain([&identity]).map(|f| f.display().to_string()).collect();
        return Err(ConfigError::Invalid { path: p, msg: format!("base files form a cycle: {}", names.join(" -> ")) });
    }
    chain.push(identity);
    let mut table: toml::Table = toml::from_str(&text).map_err(|source| ConfigError::Parse { path: p.clone(), source })?;
    let Some(base) = table.remove("base") else { return Ok(table) };
    let base = base
        .as_str()
        .ok_or_else(|| ConfigError::Invalid { path: p.clone(), msg: "base must be the path of another config file".into() })?;
    let mut merged = load_table(&path.parent().unwrap_or(Path::new(".")).join(base), chain)?;
    overlay(&mut merged, table);
    Ok(merged)
}

fn overlay(base: &mut toml::Table, top: toml::Table) {
    for (k, v) in top {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(t)) => overlay(b, t),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

impl TrainConfig {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let p = path.display().to_string();
        let table = load_table(path, &mut Vec::new())?;
        let cfg: TrainConfig = toml::Value::Table(table).try_into().map_err(|source| ConfigError::Parse { path: p.clone(), source })?;
        cfg.validate().map_err(|e| ConfigError::Invalid { path: p, msg: e.to_string() })?;
        Ok(cfg)
    }

    /// Parses and validates; `origin` names the source in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let cfg: TrainConfig = toml::from_str(text).map_err(|source| ConfigError::Parse { path: origin.to_string(), source })?;
        cfg.validate().map_err(|e| ConfigError::Invalid { path: origin.to_string(), msg: e.to_string() })?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let a = &self.algorithm;
        let r = &self.runner;
        let p = &self.policy;
        let finite_pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(InvalidSetting::new(name, v, "must be a positive number"))
            }
        };
        if self.task.num_envs == 0 {
            return Err(InvalidSetting::new("task.num_envs", self.task.num_envs, "must be at least 1"));
        }
        finite_pos("algorithm.clip_param", a.clip_param)?;
        finite_pos("algorithm.learning_rate", a.learning_rate)?;
        finite_pos("algorithm.desired_kl", a.desired_kl)?;
        finite_pos("algorithm.max_grad_norm", a.max_grad_norm)?;
        finite_pos("algorithm.adam_eps", a.adam_eps)?;
        finite_pos("algorithm.lr_min", a.lr_min)?;
        finite_pos("algorithm.lr_max", a.lr_max)?;
        finite_pos("policy.init_noise_std", p.init_noise_std)?;
        if let Some(std) = r.warm_start_noise_std {
            finite_pos("runner.warm_start_noise_std", std)?;
            if r.init_from.is_none() {
                return Err(InvalidSetting::new(
                    "runner.warm_start_noise_std",
                    std,
                    "needs runner.init_from (it only applies to a warm start)",
                ));
            }
            if !(std.ln() >= p.log_std_min && std.ln() <= p.log_std_max) {
                return Err(InvalidSetting::new(
                    "runner.warm_start_noise_std",
                    std,
                    format!("its log must lie inside [log_std_min, log_std_max] = [{}, {}]", p.log_std_min, p.log_std_max),
                ));
            }
        }
        if a.lr_min > a.lr_max {
            return Err(InvalidSetting::new("algorithm.lr_min", a.lr_min, format!("must not exceed algorithm.lr_max = {}", a.lr_max)));
        }
        for (name, v) in [("gamma", a.gamma), ("lam", a.lam)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(InvalidSetting::new(format!("algorithm.{name}"), v, "must lie in [0, 1]"));
            }
        }
        for (name, v) in [("adam_beta1", a.adam_beta1), ("adam_beta2", a.adam_beta2)] {
            if !(0.0..1.0).contains(&v) {
                return Err(InvalidSetting::new(format!("algorithm.{name}"), v, "must lie in [0, 1)"));
            }
        }
        for (name, v) in [("value_loss_coef", a.value_loss_coef), ("entropy_coef", a.entropy_coef)] {
            if !(v >= 0.0) {
                return Err(InvalidSetting::new(format!("algorithm.{name}"), v, "must be non-negative"));
            }
        }
        for (name, v) in [("num_learning_epochs", a.num_learning_epochs), ("num_mini_batches", a.num_mini_batches)] {
            if v == 0 {
                return Err(InvalidSetting::new(format!("algorithm.{name}"), v, "must be at least 1"));
            }
        }
        let batch = self.task.num_envs * r.num_steps_per_env;
        if r.num_steps_per_env == 0 || batch < a.num_mini_batches {
            return Err(InvalidSetting::new(
                "runner.num_steps_per_env",
                r.num_steps_per_env,
                format!("with {} envs cannot be split into {} minibatches", self.task.num_envs, a.num_mini_batches),
            ));
        }
        for (name, v) in [("save_interval", r.save_interval), ("return_window", r.return_window)] {
            if v == 0 {
                return Err(InvalidSetting::new(format!("runner.{name}"), v, "must be at least 1"));
            }
        }
        let log_std0 = p.init_noise_std.ln();
        if !(p.log_std_min < p.log_std_max && log_std0 >= p.log_std_min && log_std0 <= p.log_std_max) {
            return Err(InvalidSetting::new(
                "log(policy.init_noise_std)",
                format!("{log_std0:.3}"),
                format!("must lie inside [log_std_min, log_std_max] = [{}, {}]", p.log_std_min, p.log_std_max),
            ));
        }
        if p.actor_hidden_dims.contains(&0)
            || p.critic_hidden_dims.contains(&0)
            || p.actor_heads.iter().any(|h| h.size == 0 || h.hidden_dims.contains(&0))
        {
            return Err(InvalidSetting::new("policy hidden layer and head sizes", "0", "must be positive"));
        }
        if !p.actor_heads.is_empty() && p.actor_hidden_dims.is_empty() {
            return Err(InvalidSetting::new(
                "policy.actor_hidden_dims",
                "[]",
                "must not be empty when policy.actor_heads are set (the heads need a trunk)",
            ));
        }
        if r.success_return.is_nan() {
            return Err(InvalidSetting::new("runner.success_return", "NaN", "must be a number"));
        }
        Ok(())
    }
}
