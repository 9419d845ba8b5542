//! Rollout storage: one iteration's transitions (`num_steps x num_envs` rows), the
//! generalized advantage estimate (GAE) over them, and shuffled minibatches for PPO.
//! All buffers are allocated once.

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

#[derive(Debug, Clone)]
pub struct RolloutStorage {
    pub num_envs: usize,
    pub num_steps: usize,
    pub obs_dim: usize,
    pub critic_obs_dim: usize,
    pub action_dim: usize,
    /// Normalized actor observations, `[step][env][obs_dim]`.
    pub obs: Vec<f32>,
    pub critic_obs: Vec<f32>,
    pub actions: Vec<f32>,
    /// Rewards with the timeout bootstrap already added.
    pub rewards: Vec<f32>,
    pub dones: Vec<bool>,
    pub values: Vec<f32>,
    pub log_probs: Vec<f32>,
    /// The policy's mean and standard deviation when the action was drawn (for the KL).
    pub mu: Vec<f32>,
    pub sigma: Vec<f32>,
    pub returns: Vec<f32>,
    pub advantages: Vec<f32>,
    pub step: usize,
    order: Vec<usize>,
}

/// A minibatch gathered into contiguous rows.
#[derive(Debug, Clone, Default)]
pub struct Minibatch {
    pub rows: usize,
    pub obs: Vec<f32>,
    pub critic_obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub values: Vec<f32>,
    pub returns: Vec<f32>,
    pub advantages: Vec<f32>,
    pub log_probs: Vec<f32>,
    pub mu: Vec<f32>,
    pub sigma: Vec<f32>,
}

impl RolloutStorage {
    pub fn new(num_envs: usize, num_steps: usize, obs_dim: usize, critic_obs_dim: usize, action_dim: usize) -> Self {
        let rows = num_envs * num_steps;
        Self {
            num_envs,
            num_steps,
            obs_dim,
            critic_obs_dim,
            action_dim,
            obs: vec![0.0; rows * obs_dim],
            critic_obs: vec![0.0; rows * critic_obs_dim],
            actions: vec![0.0; rows * action_dim],
            rewards: vec![0.0; rows],
            dones: vec![false; rows],
            values: vec![0.0; rows],
            log_probs: vec![0.0; rows],
            mu: vec![0.0; rows * action_dim],
            sigma: vec![0.0; rows * action_dim],
            returns: vec![0.0; rows],
            advantages: vec![0.0; rows],
            step: 0,
            order: (0..rows).collect(),
        }
    }

    pub fn rows(&self) -> usize {
        self.num_envs * self.num_steps
    }

    /// Mutable views of the current step's rows, to be filled by the runner; call
    /// [`advance`](Self::advance) afterwards.
    pub fn slot(&mut self) -> Slot<'_> {
        assert!(self.step < self.num_steps, "rollout storage is full");
        let (n, t) = (self.num_envs, self.step);
        let r = |dim: usize| t * n * dim..(t + 1) * n * dim;
        Slot {
            obs: &mut self.obs[r(self.obs_dim)],
            critic_obs: &mut self.critic_obs[r(self.critic_obs_dim)],
            actions: &mut self.actions[r(self.action_dim)],
            rewards: &mut self.rewards[r(1)],
            dones: &mut self.dones[r(1)],
            values: &mut self.values[r(1)],
            log_probs: &mut self.log_probs[r(1)],
            mu: &mut self.mu[r(self.action_dim)],
            sigma: &mut self.sigma[r(self.action_dim)],
        }
    }

    pub fn advance(&mut self) {
        self.step += 1;
    }

    pub fn clear(&mut self) {
        self.step = 0;
    }

    /// GAE(gamma, lambda) returns and advantages, bootstrapped from `last_values` (the
    /// critic's values of the observations after the last step). With `normalize`, the
    /// advantages are standardized over the whole batch.
    /// GAE returns and advantages (normalized with `normalize`); returns the scales
    /// before normalization, which the run log keeps.
    pub fn compute_returns(&mut self, last_values: &[f32], gamma: f64, lam: f64, normalize: bool) -> ReturnScales {
        let n = self.num_envs;
        for e in 0..n {
            let mut advantage = 0.0f64;
            for t in (0..self.num_steps).rev() {
                let i = t * n + e;
                let next_value = if t + 1 == self.num_steps { last_values[e] } else { self.values[i + n] } as f64;
                let not_terminal = if self.dones[i] { 0.0 } else { 1.0 };
                let value = self.values[i] as f64;
                let delta = self.rewards[i] as f64 + not_terminal * gamma * next_value - value;
                advantage = delta + not_terminal * gamma * lam * advantage;
                self.returns[i] = (advantage + value) as f32;
                self.advantages[i] = (advantage + value - self.values[i] as f64) as f32;
            }
        }
        let (mean, std) = mean_std(&self.advantages);
        let (return_mean, return_std) = mean_std(&self.returns);
        let (value_mean, _) = mean_std(&self.values);
        if normalize {
            for a in &mut self.advantages {
                *a = ((*a as f64 - mean) / (std + 1e-8)) as f32;
            }
        }
        ReturnScales { advantage_mean: mean, advantage_std: std, return_mean, return_std, value_mean }
    }

    /// A fresh random order of all rows for one learning epoch.
    pub fn shuffle(&mut self, rng: &mut ChaCha8Rng) {
        self.order.clear();
        self.order.extend(0..self.rows());
        self.order.shuffle(rng);
    }

    /// Gathers minibatch `k` of `count` (after [`shuffle`](Self::shuffle)) into `mb`.
    pub fn minibatch(&self, k: usize, count: usize, mb: &mut Minibatch) {
        let size = self.rows() / count;
        let idx = &self.order[k * size..(k + 1) * size];
        mb.rows = size;
        gather(&self.obs, self.obs_dim, idx, &mut mb.obs);
        gather(&self.critic_obs, self.critic_obs_dim, idx, &mut mb.critic_obs);
        gather(&self.actions, self.action_dim, idx, &mut mb.actions);
        gather(&self.values, 1, idx, &mut mb.values);
        gather(&self.returns, 1, idx, &mut mb.returns);
        gather(&self.advantages, 1, idx, &mut mb.advantages);
        gather(&self.log_probs, 1, idx, &mut mb.log_probs);
        gather(&self.mu, self.action_dim, idx, &mut mb.mu);
        gather(&self.sigma, self.action_dim, idx, &mut mb.sigma);
    }
}

pub struct Slot<'a> {
    pub obs: &'a mut [f32],
    pub critic_obs: &'a mut [f32],
    pub actions: &'a mut [f32],
    pub rewards: &'a mut [f32],
    pub dones: &'a mut [bool],
    pub values: &'a mut [f32],
    pub log_probs: &'a mut [f32],
    pub mu: &'a mut [f32],
    pub sigma: &'a mut [f32],
}

fn gather(src: &[f32], dim: usize, idx: &[usize], dst: &mut Vec<f32>) {
    dst.clear();
    for &i in idx {
        dst.extend_from_slice(&src[i * dim..(i + 1) * dim]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_matches_hand_computation_with_episode_end() {
        // One env, three steps, the episode ends after step 1.
        let mut s = RolloutStorage::new(1, 3, 1, 1, 1);
        s.rewards.copy_from_slice(&[1.0, 2.0, 3.0]);
        s.values.copy_from_slice(&[0.5, 0.25, 1.0]);
        s.dones.copy_from_slice(&[false, true, false]);
        let (g, l) = (0.9, 0.8);
        s.compute_returns(&[2.0], g, l, false);
        let d2 = 3.0 + g * 2.0 - 1.0;
        let a2 = d2;
        let d1 = 2.0 - 0.25; // terminal: no bootstrap
        let a1 = d1;
        let d0 = 1.0 + g * 0.25 - 0.5;
        let a0 = d0 + g * l * a1;
        for (got, want) in s.advantages.iter().zip([a0, a1, a2]) {
            assert!((*got as f64 - want).abs() < 1e-6, "{got} vs {want}");
        }
        assert!((s.returns[0] as f64 - (a0 + 0.5)).abs() < 1e-6);
    }

    #[test]
    fn minibatches_partition_the_rollout() {
        let mut s = RolloutStorage::new(4, 3, 2, 1, 1);
        for (i, v) in s.values.iter_mut().enumerate() {
            *v = i as f32;
        }
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        s.shuffle(&mut rng);
        let mut seen = Vec::new();
        let mut mb = Minibatch::default();
        for k in 0..3 {
            s.minibatch(k, 3, &mut mb);
            assert_eq!(mb.rows, 4);
            assert_eq!(mb.obs.len(), 8);
            seen.extend(mb.values.iter().map(|&v| v as usize));
        }
        seen.sort();
        assert_eq!(seen, (0..12).collect::<Vec<_>>());
    }
}

/// Scales of one rollout's targets before advantage normalization.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReturnScales {
    pub advantage_mean: f64,
    pub advantage_std: f64,
    pub return_mean: f64,
    pub return_std: f64,
    pub value_mean: f64,
}

/// Mean and unbiased standard deviation (as torch.std).
fn mean_std(x: &[f32]) -> (f64, f64) {
    let rows = x.len() as f64;
    let mean = x.iter().map(|&a| a as f64).sum::<f64>() / rows.max(1.0);
    let var = x.iter().map(|&a| (a as f64 - mean).powi(2)).sum::<f64>() / (rows - 1.0).max(1.0);
    (mean, var.sqrt())
}
