//! The on-policy runner: collects rollouts from the batched environment (stepped in
//! parallel by the environment itself) with batched policy inference, runs the PPO update,
//! logs every iteration (CSV + PNG curves + progress bar), writes atomic checkpoints every
//! `save_interval` iterations, at the end and when asked to stop (SIGINT), resumes from one
//! bit-for-bit, and exports the final actor as ONNX with its metadata JSON.
//! In: a [`TrainConfig`]. Out, under the run directory: `log.csv`, `curves.png`,
//! `checkpoint.ckpt`, `policy.onnx`, `policy.json`, `config.toml`.

use crate::actor_critic::{tensor_f32, ActorCritic};
use crate::curves::{self, IterationLog};
use crate::export;
use crate::normalizer::Normalizer;
use crate::ppo::{Ppo, UpdateStats};
use crate::storage::RolloutStorage;
use bodyhand_policy::checkpoint::{self, RunConfigError};
use bodyhand_policy::config::ConfigError;
use bodyhand_policy::config::TrainConfig;
use bodyhand_policy::env::{Env, EnvSpec, StateError, StepBuffers};
use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, DType, Device};
use indicatif::ProgressBar;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Why a run could not start, save, export or resume. Each variant is one line naming
/// the run's file (the checkpoint's path for a resume) and the problem; an underlying
/// error is its `source`.
#[derive(Debug, thiserror::Error)]
pub enum RunnerError {
    /// The config fails validation or does not fit the task.
    #[error("config: {0}")]
    Config(String),
    /// The caller's environment constructor failed (tasks defined in other crates).
    #[error(transparent)]
    MakeEnv(Box<dyn std::error::Error + Send + Sync>),
    #[error("creating {}", dir.display())]
    CreateDir { dir: PathBuf, source: std::io::Error },
    #[error("cleaning {}", dir.display())]
    Clean { dir: PathBuf, source: std::io::Error },
    #[error("writing {}", file.display())]
    Write { file: PathBuf, source: std::io::Error },
    #[error("serializing the config")]
    SerializeConfig(#[source] toml::ser::Error),
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// burn could not turn the network or optimizer into bytes.
    #[error("{0}")]
    Record(String),
    #[error(transparent)]
    Checkpoint(#[from] checkpoint::CheckpointError),
    #[error(transparent)]
    Curves(#[from] curves::CurvesError),
    #[error(transparent)]
    CheckpointConfig(#[from] ConfigError),
    #[error("{file}: the given config differs from the checkpoint's in more than max_iterations, save_interval and stop_when_solved")]
    ConfigChanged { file: String },
    #[error("{file}: network record: {message}")]
    NetworkRecord { file: String, message: String },
    #[error("{file}: optimizer record: {message}")]
    OptimizerRecord { file: String, message: String },
    #[error("{file}: environment state")]
    EnvState { file: String, source: StateError },
    #[error("{file}: runner state")]
    RunnerState { file: String, source: serde_json::Error },
    #[error("{file}: runner state does not match {num_envs} environments of this task")]
    RunnerStateSize { file: String, num_envs: usize },
    #[error("{file}: runner.init_from: {problem}")]
    WarmStart { file: String, problem: String },
    #[error("{file}: normalizer of size {saved} in the checkpoint, {expected} expected")]
    NormalizerSize { file: String, saved: usize, expected: usize },
    #[error("{file}: bad RNG seed")]
    RngSeed { file: String, source: std::array::TryFromSliceError },
    #[error("{file}: bad RNG position")]
    RngPosition { file: String, source: std::num::ParseIntError },
    #[error(transparent)]
    RunConfig(#[from] RunConfigError),
}

type Result<T, E = RunnerError> = std::result::Result<T, E>;
use std::time::Instant;

const LN_2PI: f64 = 1.837_877_066_409_345_5;
pub use bodyhand_policy::checkpoint::CHECKPOINT_FILE;

/// When the success return was first reached.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Solved {
    pub iteration: usize,
    pub env_steps: u64,
}

pub struct Runner {
    pub cfg: TrainConfig,
    env: Box<dyn Env>,
    pub spec: EnvSpec,
    pub ppo: Ppo,
    pub obs_norm: Normalizer,
    pub critic_norm: Normalizer,
    storage: RolloutStorage,
    step_out: StepBuffers,
    /// Current normalized observations (the policy's next input).
    norm_obs: Vec<f32>,
    norm_critic_obs: Vec<f32>,
    actions: Vec<f32>,
    rng: ChaCha8Rng,
    pub iteration: usize,
    pub env_steps: u64,
    ep_return: Vec<f64>,
    ep_len: Vec<u64>,
    recent: VecDeque<(f64, f64)>,
    pub episodes: u64,
    pub log: Vec<IterationLog>,
    pub solved: Option<Solved>,
    infer_device: Device,
}

/// How a call to [`Runner::train`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Finished,
    Solved,
    Interrupted,
}

/// The runner's own state in a checkpoint. Floats travel as their bit patterns so that a
/// resumed run continues exactly.
#[derive(Serialize, Deserialize)]
struct RunnerState {
    iteration: usize,
    env_steps: u64,
    episodes: u64,
    learning_rate: u64,
    obs_norm: NormState,
    critic_norm: NormState,
    norm_obs: Vec<u32>,
    norm_critic_obs: Vec<u32>,
    rng_seed: Vec<u8>,
    rng_stream: u64,
    rng_word_pos: String,
    ep_return: Vec<u64>,
    ep_len: Vec<u64>,
    recent: Vec<(u64, u64)>,
    solved: Option<Solved>,
    log: Vec<IterationLog>,
}

#[derive(Serialize, Deserialize)]
struct NormState {
    mean: Vec<u64>,
    var: Vec<u64>,
    count: u64,
    enabled: bool,
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}
fn unbits(v: &[u64]) -> Vec<f64> {
    v.iter().map(|&b| f64::from_bits(b)).collect()
}

impl NormState {
    fn of(n: &Normalizer) -> Self {
        Self { mean: bits(&n.mean), var: bits(&n.var), count: n.count, enabled: n.enabled }
    }
    /// `file` names the checkpoint in the error.
    fn restore(&self, n: &mut Normalizer, file: &str) -> Result<()> {
        if self.mean.len() != n.dim() || self.var.len() != n.dim() {
            return Err(RunnerError::NormalizerSize { file: file.to_string(), saved: self.mean.len(), expected: n.dim() });
        }
        n.mean = unbits(&self.mean);
        n.var = unbits(&self.var);
        n.count = self.count;
        n.enabled = self.enabled;
        Ok(())
    }
}

impl Runner {
    /// [`Runner::with_env`], warm-started when the config says `runner.init_from`.
    pub fn new(cfg: TrainConfig, env: Box<dyn Env>) -> Result<Self> {
        let mut r = Self::with_env(cfg, env)?;
        r.warm_start()?;
        Ok(r)
    }

    /// A runner over an environment built by the caller (tasks defined in other crates).
    pub fn with_env(cfg: TrainConfig, mut env: Box<dyn Env>) -> Result<Self> {
        cfg.validate().map_err(|e| RunnerError::Config(e.to_string()))?;
        let spec = env.spec().clone();
        if !cfg.policy.actor_heads.is_empty() {
            let total: usize = cfg.policy.actor_heads.iter().map(|h| h.size).sum();
            if total != spec.action_dim {
                return Err(RunnerError::Config(format!(
                    "policy.actor_heads sizes sum to {total}, the task's action has {} components",
                    spec.action_dim
                )));
            }
        }
        let seed = cfg.runner.seed;
        let mut init_rng = ChaCha8Rng::seed_from_u64(seed);
        init_rng.set_stream(1);
        let device = Device::flex().autodiff();
        let net = ActorCritic::new(spec.obs_dim, spec.critic_obs_dim, spec.action_dim, &cfg.policy, &mut init_rng, &device, DType::F32);
        let ppo = Ppo::new(cfg.algorithm.clone(), net, device);
        let n = spec.num_envs;
        let norm_enabled = cfg.runner.empirical_normalization;
        let mut step_out = StepBuffers::new(&spec);
        env.reset(seed, cfg.runner.init_at_random_ep_len, &mut step_out);
        let mut runner = Self {
            storage: RolloutStorage::new(n, cfg.runner.num_steps_per_env, spec.obs_dim, spec.critic_obs_dim, spec.action_dim),
            obs_norm: Normalizer::new(spec.obs_dim, norm_enabled),
            critic_norm: Normalizer::new(spec.critic_obs_dim, norm_enabled),
            norm_obs: vec![0.0; n * spec.obs_dim],
            norm_critic_obs: vec![0.0; n * spec.critic_obs_dim],
            actions: vec![0.0; n * spec.action_dim],
            rng: ChaCha8Rng::seed_from_u64(seed),
            iteration: 0,
            env_steps: 0,
            ep_return: vec![0.0; n],
            ep_len: vec![0; n],
            recent: VecDeque::with_capacity(cfg.runner.return_window),
            episodes: 0,
            log: Vec::new(),
            solved: None,
            infer_device: Device::flex(),
            step_out,
            env,
            spec,
            ppo,
            cfg,
        };
        runner.normalize_current();
        Ok(runner)
    }

    fn normalize_current(&mut self) {
        self.obs_norm.update(&self.step_out.obs);
        self.critic_norm.update(&self.step_out.critic_obs);
        self.obs_norm.apply(&self.step_out.obs, &mut self.norm_obs);
        self.critic_norm.apply(&self.step_out.critic_obs, &mut self.norm_critic_obs);
    }

    pub fn mean_recent_return(&self) -> f64 {
        if self.recent.is_empty() {
            return f64::NAN;
        }
        self.recent.iter().map(|r| r.0).sum::<f64>() / self.recent.len() as f64
    }

    fn mean_recent_length(&self) -> f64 {
        if self.recent.is_empty() {
            return f64::NAN;
        }
        self.recent.iter().map(|r| r.1).sum::<f64>() / self.recent.len() as f64
    }

    /// One iteration: a rollout of `num_steps_per_env` steps, then the PPO update.
    pub fn iterate(&mut self) -> IterationLog {
        let t0 = Instant::now();
        let (n, od, cd, ad) = (self.spec.num_envs, self.spec.obs_dim, self.spec.critic_obs_dim, self.spec.action_dim);
        let gamma = self.cfg.algorithm.gamma;
        let window = self.cfg.runner.return_window;
        let net = self.ppo.inference_net();
        let sigma: Vec<f64> = net.std();
        let log_norm: f64 = sigma.iter().map(|s| s.ln()).sum::<f64>() + 0.5 * ad as f64 * LN_2PI;
        self.storage.clear();
        let mut nonfinite = 0usize;
        self.env.set_progress(self.iteration as f64 / self.cfg.runner.max_iterations.max(1) as f64);
        for _ in 0..self.cfg.runner.num_steps_per_env {
            let mean = f32s(net.action_mean(tensor_f32(self.norm_obs.clone(), [n, od], &self.infer_device)));
            let values = f32s(net.value(tensor_f32(self.norm_critic_obs.clone(), [n, cd], &self.infer_device)));
            let slot = self.storage.slot();
            slot.obs.copy_from_slice(&self.norm_obs);
            slot.critic_obs.copy_from_slice(&self.norm_critic_obs);
            slot.values.copy_from_slice(&values);
            slot.mu.copy_from_slice(&mean);
            for e in 0..n {
                let mut sq = 0.0f64;
                for j in 0..ad {
                    let z: f64 = self.rng.sample(StandardNormal);
                    let i = e * ad + j;
                    let a = mean[i] as f64 + sigma[j] * z;
                    self.actions[i] = a as f32;
                    slot.sigma[i] = sigma[j] as f32;
                    let zz = (self.actions[i] as f64 - mean[i] as f64) / sigma[j];
                    sq += zz * zz;
                }
                slot.log_probs[e] = (-0.5 * sq - log_norm) as f32;
            }
            slot.actions.copy_from_slice(&self.actions);

            self.env.step(&self.actions, &mut self.step_out);
            nonfinite += sanitize(&mut self.step_out.obs) + sanitize(&mut self.step_out.critic_obs) + sanitize(&mut self.step_out.rewards);

            let slot = self.storage.slot();
            for e in 0..n {
                let r = self.step_out.rewards[e] as f64;
                self.ep_return[e] += r;
                self.ep_len[e] += 1;
                let timeout = if self.step_out.timeouts[e] { 1.0 } else { 0.0 };
                slot.rewards[e] = (r + gamma * values[e] as f64 * timeout) as f32;
                slot.dones[e] = self.step_out.dones[e];
                if self.step_out.dones[e] {
                    if self.recent.len() == window {
                        self.recent.pop_front();
                    }
                    self.recent.push_back((self.ep_return[e], self.ep_len[e] as f64));
                    self.episodes += 1;
                    self.ep_return[e] = 0.0;
                    self.ep_len[e] = 0;
                }
            }
            self.storage.advance();
            self.normalize_current();
        }
        let last_values = f32s(net.value(tensor_f32(self.norm_critic_obs.clone(), [n, cd], &self.infer_device)));
        let a = &self.cfg.algorithm;
        let scales = self.storage.compute_returns(&last_values, a.gamma, a.lam, a.normalize_advantage);
        let collection_s = t0.elapsed().as_secs_f64();
        let mut env_info: std::collections::BTreeMap<String, f64> = self.env.iteration_info().into_iter().collect();
        env_info.insert("ppo_advantage_std".into(), scales.advantage_std);
        env_info.insert("ppo_return_mean".into(), scales.return_mean);
        env_info.insert("ppo_return_std".into(), scales.return_std);
        env_info.insert("ppo_value_mean".into(), scales.value_mean);
        env_info.insert("nonfinite_env_values".into(), nonfinite as f64);

        let t1 = Instant::now();
        let stats: UpdateStats = self.ppo.update(&mut self.storage, &mut self.rng);
        let update_ms = t1.elapsed().as_secs_f64() * 1e3;
        env_info.insert("ppo_skipped_steps".into(), stats.skipped_steps as f64);

        let steps = (n * self.cfg.runner.num_steps_per_env) as u64;
        self.env_steps += steps;
        self.iteration += 1;
        let mean_return = self.mean_recent_return();
        if self.solved.is_none() && self.recent.len() == window && mean_return >= self.cfg.runner.success_return {
            self.solved = Some(Solved { iteration: self.iteration, env_steps: self.env_steps });
        }
        let std_now = self.ppo.net.std();
        let row = IterationLog {
            iteration: self.iteration,
            env_steps: self.env_steps,
            mean_return,
            mean_episode_length: self.mean_recent_length(),
            episodes: self.episodes,
            kl: stats.kl,
            kl_first: stats.kl_first,
            kl_last_epoch: stats.kl_last_epoch,
            learning_rate: stats.learning_rate,
            value_loss: stats.value_loss,
            surrogate_loss: stats.surrogate_loss,
            entropy: stats.entropy,
            action_std: std_now.iter().sum::<f64>() / std_now.len() as f64,
            grad_norm: stats.grad_norm,
            env_steps_per_s: steps as f64 / collection_s,
            collection_s,
            update_ms,
            env: env_info,
        };
        self.log.push(row.clone());
        row
    }

    /// Trains until `runner.max_iterations` (or the success return with
    /// `stop_when_solved`, or `stop` being raised), checkpointing into `out`.
    pub fn train(&mut self, out: &Path, stop: &AtomicBool, progress: Option<&ProgressBar>) -> Result<Outcome> {
        std::fs::create_dir_all(out).map_err(|source| RunnerError::CreateDir { dir: out.to_path_buf(), source })?;
        // A run killed while writing leaves its temporaries behind; this run owns the folder.
        bodyhand_fileio::remove_stale_temporaries(out).map_err(|source| RunnerError::Clean { dir: out.to_path_buf(), source })?;
        let config_file = out.join("config.toml");
        bodyhand_fileio::write_atomic(&config_file, self.config_toml()?.as_bytes())
            .map_err(|source| RunnerError::Write { file: config_file.clone(), source })?;
        let max = self.cfg.runner.max_iterations;
        if let Some(pb) = progress {
            pb.set_length(max as u64);
            pb.set_position(self.iteration as u64);
        }
        let outcome = loop {
            if stop.load(Ordering::SeqCst) {
                break Outcome::Interrupted;
            }
            if self.iteration >= max {
                break Outcome::Finished;
            }
            if self.cfg.runner.stop_when_solved && self.solved.is_some() {
                break Outcome::Solved;
            }
            let row = self.iterate();
            if let Some(pb) = progress {
                pb.set_position(self.iteration as u64);
                pb.set_message(format!("return {:.1}", row.mean_return));
            }
            if self.iteration.is_multiple_of(self.cfg.runner.save_interval) {
                self.save(out)?;
            }
        };
        self.save(out)?;
        self.export(out)?;
        Ok(outcome)
    }

    fn config_toml(&self) -> Result<String> {
        toml::to_string_pretty(&self.cfg).map_err(RunnerError::SerializeConfig)
    }

    /// Checkpoint, CSV log and curves.
    pub fn save(&self, out: &Path) -> Result<()> {
        let model = self.ppo.net.clone().into_record().into_bytes().map_err(|e| RunnerError::Record(e.to_string()))?;
        let optim = self.ppo.optim.into_bytes().map_err(|e| RunnerError::Record(e.to_string()))?;
        let state = RunnerState {
            iteration: self.iteration,
            env_steps: self.env_steps,
            episodes: self.episodes,
            learning_rate: self.ppo.learning_rate.to_bits(),
            obs_norm: NormState::of(&self.obs_norm),
            critic_norm: NormState::of(&self.critic_norm),
            norm_obs: self.norm_obs.iter().map(|x| x.to_bits()).collect(),
            norm_critic_obs: self.norm_critic_obs.iter().map(|x| x.to_bits()).collect(),
            rng_seed: self.rng.get_seed().to_vec(),
            rng_stream: self.rng.get_stream(),
            rng_word_pos: self.rng.get_word_pos().to_string(),
            ep_return: bits(&self.ep_return),
            ep_len: self.ep_len.clone(),
            recent: self.recent.iter().map(|r| (r.0.to_bits(), r.1.to_bits())).collect(),
            solved: self.solved,
            log: self.log.clone(),
        };
        let state = serde_json::to_vec(&state)?;
        let meta = serde_json::to_vec_pretty(&serde_json::json!({
            "task": self.spec.task,
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "mean_return": finite(self.mean_recent_return()),
        }))?;
        let config = self.config_toml()?;
        let env_state = self.env.save_state();
        checkpoint::write(
            &out.join(CHECKPOINT_FILE),
            &[
                ("meta.json", &meta),
                ("config.toml", config.as_bytes()),
                ("model.bpk", &model),
                ("optimizer.bpk", &optim),
                ("env.bin", &env_state),
                ("runner.json", &state),
            ],
        )?;
        curves::write_csv(&out.join("log.csv"), &self.log)?;
        let title = format!("PPO {} (seed {})", self.spec.task, self.cfg.runner.seed);
        let groups = self.env.plot_groups();
        curves::plot(&out.join("curves.png"), &title, &curves::run_panels_with(&self.log, self.cfg.runner.success_return, &groups))?;
        Ok(())
    }

    /// Resumes the run whose checkpoint is `dir/checkpoint.ckpt`, on an environment built
    /// by `make_env` from the run's config (a task registry's constructor). With `config`,
    /// the run continues under it; it may change only the runner's schedule
    /// (max_iterations, save_interval, stop_when_solved). The constructor's error is
    /// returned as [`RunnerError::MakeEnv`], worded as it is.
    pub fn resume_with(
        dir: &Path,
        config: Option<TrainConfig>,
        make_env: impl FnOnce(&TrainConfig) -> Result<Box<dyn Env>, Box<dyn std::error::Error + Send + Sync>>,
    ) -> Result<Self> {
        let path = dir.join(CHECKPOINT_FILE);
        let s = checkpoint::Sections::read(&path)?;
        let p = s.path().to_string();
        let saved = checkpoint_config(dir)?;
        let cfg = match config {
            None => saved,
            Some(new) => {
                let mut same = new.clone();
                same.runner.max_iterations = saved.runner.max_iterations;
                same.runner.save_interval = saved.runner.save_interval;
                same.runner.stop_when_solved = saved.runner.stop_when_solved;
                if same != saved {
                    return Err(RunnerError::ConfigChanged { file: p });
                }
                new
            }
        };
        let env = make_env(&cfg).map_err(RunnerError::MakeEnv)?;
        let mut r = Runner::with_env(cfg, env)?;
        r.ppo.net = load_network(r.ppo.net.clone(), &s, &p)?;
        let optim = std::mem::replace(&mut r.ppo.optim, crate::ppo::adam(&r.cfg.algorithm));
        r.ppo.optim = optim
            .from_bytes(Bytes::from_bytes_vec(s.get("optimizer.bpk")?.to_vec()))
            .map_err(|e| RunnerError::OptimizerRecord { file: p.clone(), message: e.to_string() })?;
        r.env.load_state(s.get("env.bin")?).map_err(|source| RunnerError::EnvState { file: p.clone(), source })?;
        let st: RunnerState =
            serde_json::from_slice(s.get("runner.json")?).map_err(|source| RunnerError::RunnerState { file: p.clone(), source })?;
        if st.norm_obs.len() != r.norm_obs.len()
            || st.norm_critic_obs.len() != r.norm_critic_obs.len()
            || st.ep_return.len() != r.ep_return.len()
        {
            return Err(RunnerError::RunnerStateSize { file: p, num_envs: r.spec.num_envs });
        }
        r.iteration = st.iteration;
        r.env_steps = st.env_steps;
        r.episodes = st.episodes;
        r.ppo.learning_rate = f64::from_bits(st.learning_rate);
        st.obs_norm.restore(&mut r.obs_norm, &p)?;
        st.critic_norm.restore(&mut r.critic_norm, &p)?;
        r.norm_obs = st.norm_obs.iter().map(|&b| f32::from_bits(b)).collect();
        r.norm_critic_obs = st.norm_critic_obs.iter().map(|&b| f32::from_bits(b)).collect();
        let seed: [u8; 32] = st.rng_seed.as_slice().try_into().map_err(|source| RunnerError::RngSeed { file: p.clone(), source })?;
        r.rng = ChaCha8Rng::from_seed(seed);
        r.rng.set_stream(st.rng_stream);
        r.rng.set_word_pos(st.rng_word_pos.parse().map_err(|source| RunnerError::RngPosition { file: p.clone(), source })?);
        r.ep_return = unbits(&st.ep_return);
        r.ep_len = st.ep_len;
        r.recent = st.recent.iter().map(|&(a, b)| (f64::from_bits(a), f64::from_bits(b))).collect();
        r.solved = st.solved;
        r.log = st.log;
        Ok(r)
    }

    /// A warm start (`runner.init_from`): the networks (actor, critic, action noise) and
    /// the observation normalizers of another run's checkpoint, with this run's fresh
    /// optimizer, environments, counters and learning rate. The other run must be of the
    /// same task with the same policy architecture. A no-op without `init_from`; a
    /// resumed run has its own networks and does not call it.
    pub fn warm_start(&mut self) -> Result<()> {
        let Some(dir) = self.cfg.runner.init_from.clone() else { return Ok(()) };
        let path = dir.join(CHECKPOINT_FILE);
        let s = checkpoint::Sections::read(&path)?;
        let p = s.path().to_string();
        let theirs = checkpoint_config(&dir)?;
        let problem = |problem: String| RunnerError::WarmStart { file: p.clone(), problem };
        if theirs.task.name != self.cfg.task.name {
            return Err(problem(format!("a run of task {}, this is {}", theirs.task.name, self.cfg.task.name)));
        }
        if theirs.policy != self.cfg.policy {
            return Err(problem("its [policy] (network sizes, heads, noise bounds) differs from this config's".into()));
        }
        // Their observation layouts (from the policy metadata exported with their
        // checkpoint); a run of this config's task may add observation terms, which
        // start with zero weights (see `ActorCritic::with_inputs`).
        let (obs_rows, critic_rows) = match exported_layouts(&dir)? {
            Some((o, c)) => (
                bodyhand_policy::env::input_rows(&o, &self.spec.obs_layout).map_err(problem)?,
                bodyhand_policy::env::input_rows(&c, &self.spec.critic_obs_layout).map_err(problem)?,
            ),
            None => ((0..self.spec.obs_dim).map(Some).collect(), (0..self.spec.critic_obs_dim).map(Some).collect()),
        };
        let same = |rows: &[Option<usize>]| rows.iter().enumerate().all(|(i, r)| *r == Some(i));
        let (their_obs, their_critic) = (obs_rows.iter().flatten().count(), critic_rows.iter().flatten().count());
        let st: RunnerState =
            serde_json::from_slice(s.get("runner.json")?).map_err(|source| RunnerError::RunnerState { file: p.clone(), source })?;
        if same(&obs_rows) && same(&critic_rows) && their_obs == self.spec.obs_dim && their_critic == self.spec.critic_obs_dim {
            self.ppo.net = load_network(self.ppo.net.clone(), &s, &p)?;
            st.obs_norm.restore(&mut self.obs_norm, &p)?;
            st.critic_norm.restore(&mut self.critic_norm, &p)?;
        } else {
            let device = self.ppo.net.log_std.val().device();
            let mut rng = ChaCha8Rng::seed_from_u64(0);
            let shape = ActorCritic::new(their_obs, their_critic, self.spec.action_dim, &self.cfg.policy, &mut rng, &device, DType::F32);
            self.ppo.net = load_network(shape, &s, &p)?.with_inputs(&obs_rows, &critic_rows);
            let (mut o, mut c) = (Normalizer::new(their_obs, true), Normalizer::new(their_critic, true));
            st.obs_norm.restore(&mut o, &p)?;
            st.critic_norm.restore(&mut c, &p)?;
            self.obs_norm = o.with_inputs(&obs_rows, &self.step_out.obs);
            self.critic_norm = c.with_inputs(&critic_rows, &self.step_out.critic_obs);
        }
        if let Some(std) = self.cfg.runner.warm_start_noise_std {
            self.ppo.net.reset_noise_std(std);
        }
        self.obs_norm.apply(&self.step_out.obs, &mut self.norm_obs);
        self.critic_norm.apply(&self.step_out.critic_obs, &mut self.norm_critic_obs);
        Ok(())
    }

    /// Metadata shipped with the exported policy.
    pub fn policy_metadata(&self) -> serde_json::Value {
        let (scale, offset) = self.obs_norm.affine();
        serde_json::json!({
            "format": "bodyhand policy 1",
            "task": self.spec.task,
            "onnx": {"input": "obs", "output": "actions", "opset": bodyhand_policy::onnx::OPSET,
                     "normalization": "folded into the first layer: feed raw observations"},
            "obs_dim": self.spec.obs_dim,
            "action_dim": self.spec.action_dim,
            "observation_layout": self.spec.obs_layout,
            "critic_observation_layout": self.spec.critic_obs_layout,
            "action_names": self.spec.action_names,
            "joint_names": self.spec.action_names,
            "action_scale": self.spec.action_scale,
            "default_pose": self.spec.default_action,
            "command": "default_pose + action_scale * actions",
            "control_dt": self.spec.dt,
            "obs_normalization": {"mean": offset, "scale": scale, "eps": crate::normalizer::NORM_EPS},
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "seed": self.cfg.runner.seed,
            "mean_return": finite(self.mean_recent_return()),
        })
    }

    /// Writes `policy.onnx` and `policy.json` into `out`.
    pub fn export(&self, out: &Path) -> Result<(PathBuf, PathBuf)> {
        let meta = self.policy_metadata();
        let meta_text = serde_json::to_string(&meta)?;
        let net = self.ppo.inference_net();
        let bytes = export::export_actor(&net, &self.obs_norm, &self.spec, &meta_text, &self.env.onnx_metadata());
        let (op, jp) = (out.join("policy.onnx"), out.join("policy.json"));
        bodyhand_fileio::write_atomic(&op, &bytes).map_err(|source| RunnerError::Write { file: op.clone(), source })?;
        bodyhand_fileio::write_json_atomic(&jp, &meta).map_err(|source| RunnerError::Write { file: jp.clone(), source })?;
        Ok((op, jp))
    }

    /// The deterministic actor on raw observations (`rows x obs_dim`), normalization frozen.
    pub fn act_deterministic(&self, raw_obs: &[f32]) -> Vec<f32> {
        let rows = raw_obs.len() / self.spec.obs_dim;
        let mut normed = vec![0.0; raw_obs.len()];
        self.obs_norm.apply(raw_obs, &mut normed);
        let net = self.ppo.inference_net();
        f32s(net.action_mean(tensor_f32(normed, [rows, self.spec.obs_dim], &self.infer_device)))
    }

    /// All trainable parameters, flattened in module order (for comparisons).
    pub fn flat_parameters(&self) -> Vec<f64> {
        let net = self.ppo.inference_net();
        let mut v = Vec::new();
        for mlp in std::iter::once(&net.actor).chain(&net.actor_heads).chain([&net.critic]) {
            for (_, _, w, b) in mlp.weights() {
                v.extend(w);
                v.extend(b);
            }
        }
        v.extend(crate::actor_critic::to_vec(net.log_std.val()));
        v
    }
}

/// Replaces non-finite environment outputs by 0 (one NaN would poison the normalizer
/// and the network for good) and returns how many there were, for the run log.
fn sanitize(values: &mut [f32]) -> usize {
    let mut n = 0;
    for v in values.iter_mut().filter(|v| !v.is_finite()) {
        *v = 0.0;
        n += 1;
    }
    n
}

/// The config stored in the checkpoint of the run in `dir`.
/// `net` with the weights of a checkpoint's `model.bpk` (`file` names it in errors); the
/// shapes must match.
fn load_network(net: ActorCritic, s: &checkpoint::Sections, file: &str) -> Result<ActorCritic> {
    let bad = |e: &dyn std::fmt::Display| RunnerError::NetworkRecord { file: file.to_string(), message: e.to_string() };
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(s.get("model.bpk")?.to_vec())).map_err(|e| bad(&e))?;
    net.try_load_record(record).map_err(|e| bad(&e))
}

/// The actor and critic observation layouts of the policy a run exported (`policy.json`
/// in its folder), None when it exported none.
fn exported_layouts(dir: &Path) -> Result<Option<(Vec<bodyhand_policy::env::Segment>, Vec<bodyhand_policy::env::Segment>)>> {
    let path = dir.join("policy.json");
    let Ok(text) = std::fs::read(&path) else { return Ok(None) };
    let bad = |problem: String| RunnerError::WarmStart { file: path.display().to_string(), problem };
    let meta: serde_json::Value = serde_json::from_slice(&text).map_err(|e| bad(e.to_string()))?;
    let layout = |key: &str| -> Result<Vec<bodyhand_policy::env::Segment>> {
        serde_json::from_value(meta[key].clone()).map_err(|e| bad(format!("{key}: {e}")))
    };
    Ok(Some((layout("observation_layout")?, layout("critic_observation_layout")?)))
}

/// The training configuration a run folder's checkpoint was written with.
pub fn checkpoint_config(dir: &Path) -> Result<TrainConfig> {
    Ok(checkpoint::run_config(dir)?)
}

fn finite(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

fn f32s<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().expect("float tensor")
}
