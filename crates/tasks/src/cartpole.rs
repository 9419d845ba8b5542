//! Cart-pole on MuJoCo (assets/tasks/cartpole/cartpole.xml), the engine's validation
//! task. `swingup`: the pole starts hanging down and must be swung up and balanced with
//! the cart near the centre, for 10 s at 50 Hz (500 steps, no early termination). The
//! reward is dm_control's smooth cart-pole reward, in [0, 1] per step:
//! upright (cos θ + 1)/2 × centred (1 + g(x/2))/2 × small control (4 + max(0, 1 − u²))/5
//! × small velocity (1 + g(θ̇/5))/2, with g(d) = exp(−½ (d·√(2 ln 10))²), i.e. g(1) = 0.1.
//! `balance`: the pole starts near upright and the episode fails when |θ| > 1 rad.
//! Actor observation: cart position, cos θ, sin θ, cart velocity, θ̇. The critic also
//! sees the previous action and the elapsed fraction of the episode.

use bodyhand_policy::env::{layout, Env, EnvSpec, StateError, StepBuffers};
use bodyhand_robot::mj::MjtState;
use bodyhand_robot::mj::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::Deserialize;
use std::path::PathBuf;
use std::sync::Arc;

/// Why a cart-pole could not be built from its `[task]` table; each names the model file
/// or the setting.
#[derive(Debug, thiserror::Error)]
pub enum CartPoleError {
    #[error("{mjcf}")]
    Model { mjcf: PathBuf, source: bodyhand_robot::mj::MjModelError },
    #[error("{mjcf}: a cart-pole needs 2 joints (slider, hinge) and 1 actuator, found nq={nq} nu={nu}")]
    Shape { mjcf: PathBuf, nq: i64, nu: i64 },
    #[error("{mjcf}: control_dt {control_dt} is not a whole multiple of the physics timestep {timestep}")]
    Substeps { mjcf: PathBuf, control_dt: f64, timestep: f64 },
    #[error("task.episode_s must be positive, got {0}")]
    EpisodeLength(f64),
}

const OBS_DIM: usize = 5;
const CRITIC_OBS_DIM: usize = 7;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    Swingup,
    Balance,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CartPoleConfig {
    pub mjcf: PathBuf,
    pub mode: Mode,
    #[serde(default = "default_episode_s")]
    pub episode_s: f64,
    #[serde(default = "default_control_dt")]
    pub control_dt: f64,
}

fn default_episode_s() -> f64 {
    10.0
}
fn default_control_dt() -> f64 {
    0.02
}

struct Instance {
    data: MjData<Arc<MjModel>>,
    steps: usize,
    prev_action: f32,
    rng: ChaCha8Rng,
}

pub struct CartPole {
    spec: EnvSpec,
    mode: Mode,
    substeps: usize,
    instances: Vec<Instance>,
    state_size: usize,
}

const STATE_SPEC: u32 = MjtState::mjSTATE_INTEGRATION as u32;

impl CartPole {
    pub fn new(cfg: &CartPoleConfig, num_envs: usize) -> Result<Self, CartPoleError> {
        let model = MjModel::from_xml(&cfg.mjcf).map_err(|source| CartPoleError::Model { mjcf: cfg.mjcf.clone(), source })?;
        let f = model.ffi();
        if f.nq != 2 || f.nv != 2 || f.nu != 1 {
            return Err(CartPoleError::Shape { mjcf: cfg.mjcf.clone(), nq: f.nq, nu: f.nu });
        }
        let timestep = f.opt.timestep;
        let ratio = cfg.control_dt / timestep;
        let substeps = ratio.round() as usize;
        if substeps == 0 || (ratio - substeps as f64).abs() > 1e-6 {
            return Err(CartPoleError::Substeps { mjcf: cfg.mjcf.clone(), control_dt: cfg.control_dt, timestep });
        }
        if !(cfg.episode_s > 0.0 && cfg.episode_s.is_finite()) {
            return Err(CartPoleError::EpisodeLength(cfg.episode_s));
        }
        let max_episode_steps = (cfg.episode_s / cfg.control_dt).round() as usize;
        let model = Arc::new(model);
        let state_size = model.state_size(STATE_SPEC);
        let spec = EnvSpec {
            task: "cartpole".into(),
            num_envs,
            obs_dim: OBS_DIM,
            critic_obs_dim: CRITIC_OBS_DIM,
            action_dim: 1,
            obs_layout: layout(&[("cart_pos", 1), ("pole_cos", 1), ("pole_sin", 1), ("cart_vel", 1), ("pole_ang_vel", 1)]),
            critic_obs_layout: layout(&[
                ("cart_pos", 1),
                ("pole_cos", 1),
                ("pole_sin", 1),
                ("cart_vel", 1),
                ("pole_ang_vel", 1),
                ("prev_action", 1),
                ("episode_fraction", 1),
            ]),
            action_names: vec!["slider".into()],
            action_scale: vec![1.0],
            default_action: vec![0.0],
            dt: cfg.control_dt,
            max_episode_steps,
        };
        let instances = (0..num_envs)
            .map(|_| Instance { data: MjData::new(model.clone()), steps: 0, prev_action: 0.0, rng: ChaCha8Rng::seed_from_u64(0) })
            .collect();
        Ok(Self { spec, mode: cfg.mode, substeps, instances, state_size })
    }
}

impl Instance {
    fn start_episode(&mut self, mode: Mode) {
        self.data.reset();
        let mut n = || -> f64 { self.rng.sample(StandardNormal) };
        let (x, theta, xd, thd) = match mode {
            Mode::Swingup => (0.01 * n(), std::f64::consts::PI + 0.01 * n(), 0.01 * n(), 0.01 * n()),
            Mode::Balance => (0.01 * n(), 0.05 * n(), 0.01 * n(), 0.01 * n()),
        };
        self.data.qpos_mut().copy_from_slice(&[x, theta]);
        self.data.qvel_mut().copy_from_slice(&[xd, thd]);
        self.data.ctrl_mut()[0] = 0.0;
        self.data.forward();
        self.steps = 0;
        self.prev_action = 0.0;
    }

    fn observe(&self, max_steps: usize, obs: &mut [f32], critic_obs: &mut [f32]) {
        let q = self.data.qpos();
        let v = self.data.qvel();
        let o = [q[0], q[1].cos(), q[1].sin(), v[0], v[1]];
        for (dst, src) in obs.iter_mut().zip(o) {
            *dst = src as f32;
        }
        critic_obs[..OBS_DIM].copy_from_slice(obs);
        critic_obs[5] = self.prev_action;
        critic_obs[6] = self.steps as f32 / max_steps as f32;
    }
}

/// dm_control's gaussian tolerance with bounds (0, 0): 1 at 0, 0.1 at |x| = margin.
fn tolerance(x: f64, margin: f64) -> f64 {
    let scale = (-2.0 * 0.1f64.ln()).sqrt();
    let d = x / margin * scale;
    (-0.5 * d * d).exp()
}

fn reward(x: f64, theta: f64, theta_dot: f64, u: f64) -> f64 {
    let upright = (theta.cos() + 1.0) / 2.0;
    let centered = (1.0 + tolerance(x, 2.0)) / 2.0;
    let small_control = (4.0 + (1.0 - u * u).max(0.0)) / 5.0;
    let small_velocity = (1.0 + tolerance(theta_dot, 5.0)) / 2.0;
    upright * centered * small_control * small_velocity
}

impl Env for CartPole {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64, random_episode_start: bool, out: &mut StepBuffers) {
        let (mode, max_steps) = (self.mode, self.spec.max_episode_steps);
        for (i, inst) in self.instances.iter_mut().enumerate() {
            inst.rng = ChaCha8Rng::seed_from_u64(seed);
            inst.rng.set_stream(i as u64);
            inst.start_episode(mode);
            if random_episode_start {
                inst.steps = inst.rng.gen_range(0..max_steps);
            }
        }
        for ((inst, o), co) in
            self.instances.iter().zip(out.obs.chunks_exact_mut(OBS_DIM)).zip(out.critic_obs.chunks_exact_mut(CRITIC_OBS_DIM))
        {
            inst.observe(max_steps, o, co);
        }
        out.rewards.iter_mut().for_each(|r| *r = 0.0);
        out.dones.iter_mut().for_each(|d| *d = false);
        out.timeouts.iter_mut().for_each(|t| *t = false);
    }

    fn step(&mut self, actions: &[f32], out: &mut StepBuffers) {
        let (mode, max_steps, substeps) = (self.mode, self.spec.max_episode_steps, self.substeps);
        self.instances
            .par_iter_mut()
            .zip(actions.par_chunks(1))
            .zip(out.obs.par_chunks_mut(OBS_DIM))
            .zip(out.critic_obs.par_chunks_mut(CRITIC_OBS_DIM))
            .zip(out.rewards.par_iter_mut())
            .zip(out.dones.par_iter_mut())
            .zip(out.timeouts.par_iter_mut())
            .with_min_len(16)
            .for_each(|((((((inst, a), obs), critic_obs), r), done), timeout)| {
                let u = (a[0] as f64).clamp(-1.0, 1.0);
                inst.data.ctrl_mut()[0] = u;
                for _ in 0..substeps {
                    inst.data.step();
                }
                inst.steps += 1;
                inst.prev_action = u as f32;
                let (x, th) = (inst.data.qpos()[0], inst.data.qpos()[1]);
                let thd = inst.data.qvel()[1];
                *r = reward(x, th, thd, u) as f32;
                let failed = mode == Mode::Balance && th.cos() < 1.0f64.cos();
                let bad = !(x.is_finite() && th.is_finite() && thd.is_finite());
                *timeout = !failed && !bad && inst.steps >= max_steps;
                *done = failed || bad || *timeout;
                if bad {
                    *r = 0.0;
                }
                if *done {
                    inst.start_episode(mode);
                }
                inst.observe(max_steps, obs, critic_obs);
            });
    }

    fn save_state(&self) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(&(self.instances.len() as u64).to_le_bytes());
        for inst in &self.instances {
            for v in inst.data.state(STATE_SPEC).iter() {
                b.extend_from_slice(&v.to_le_bytes());
            }
            b.extend_from_slice(&(inst.steps as u64).to_le_bytes());
            b.extend_from_slice(&inst.prev_action.to_le_bytes());
            b.extend_from_slice(&inst.rng.get_seed());
            b.extend_from_slice(&inst.rng.get_stream().to_le_bytes());
            b.extend_from_slice(&inst.rng.get_word_pos().to_le_bytes());
        }
        b
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        let mut r = bytes;
        let mut take = |n: usize| -> Result<&[u8], StateError> {
            if r.len() < n {
                return Err(StateError::Mismatch("cart-pole state is truncated".into()));
            }
            let (h, t) = r.split_at(n);
            r = t;
            Ok(h)
        };
        // `take(N)` returns exactly N bytes, so the array conversions cannot fail.
        let n = u64::from_le_bytes(take(8)?.try_into().expect("8 bytes")) as usize;
        if n != self.instances.len() {
            return Err(StateError::Mismatch(format!("cart-pole state holds {n} environments, this run has {}", self.instances.len())));
        }
        let mut state = vec![0.0f64; self.state_size];
        for inst in &mut self.instances {
            for v in state.iter_mut() {
                *v = f64::from_le_bytes(take(8)?.try_into().expect("8 bytes"));
            }
            inst.data.set_state(&state, STATE_SPEC).map_err(StateError::Physics)?;
            inst.data.forward();
            inst.steps = u64::from_le_bytes(take(8)?.try_into().expect("8 bytes")) as usize;
            inst.prev_action = f32::from_le_bytes(take(4)?.try_into().expect("4 bytes"));
            let seed: [u8; 32] = take(32)?.try_into().expect("32 bytes");
            let stream = u64::from_le_bytes(take(8)?.try_into().expect("8 bytes"));
            let word_pos = u128::from_le_bytes(take(16)?.try_into().expect("16 bytes"));
            inst.rng = ChaCha8Rng::from_seed(seed);
            inst.rng.set_stream(stream);
            inst.rng.set_word_pos(word_pos);
        }
        if !r.is_empty() {
            return Err(StateError::Mismatch(format!("cart-pole state has {} trailing bytes", r.len())));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reward_is_one_only_upright_centred_and_still() {
        assert!((reward(0.0, 0.0, 0.0, 0.0) - 1.0).abs() < 1e-12);
        assert!(reward(0.0, std::f64::consts::PI, 0.0, 0.0) < 1e-12);
        let r = reward(2.0, 0.0, 5.0, 1.0);
        assert!((r - 0.55 * 0.8 * 0.55).abs() < 1e-9, "{r}");
    }
}
