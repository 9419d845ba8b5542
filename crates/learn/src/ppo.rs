//! The PPO update of rsl_rl: clipped surrogate, clipped value loss, entropy bonus,
//! global gradient-norm clipping, Adam, and the adaptive-KL learning rate, over
//! `epochs x minibatches` passes of one rollout.

use crate::actor_critic::{tensor_f32, ActorCritic};
use crate::storage::{Minibatch, RolloutStorage};
use bodyhand_policy::config::{LrSchedule, PpoConfig};
use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand_chacha::ChaCha8Rng;

pub struct Ppo {
    pub cfg: PpoConfig,
    /// The trained network, on the autodiff device.
    pub net: ActorCritic,
    pub optim: ModuleOptimizer,
    pub learning_rate: f64,
    device: Device,
    mb: Minibatch,
}

/// Means over the iteration's minibatches.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    pub value_loss: f64,
    pub surrogate_loss: f64,
    pub entropy: f64,
    pub kl: f64,
    /// KL of the first minibatch before any gradient step: the stored and re-evaluated
    /// policies must agree (about 0), or observations or normalizers differ.
    pub kl_first: f64,
    /// Mean KL over the last epoch's minibatches (the drift the full update causes).
    pub kl_last_epoch: f64,
    pub learning_rate: f64,
    pub grad_norm: f64,
    /// Minibatch steps dropped because their loss or gradient was not finite.
    pub skipped_steps: usize,
}

/// Bound on |log π_new − log π_old| before the ratio's exponential.
pub const MAX_LOG_RATIO: f64 = 20.0;

pub fn adam(cfg: &PpoConfig) -> ModuleOptimizer {
    AdamConfig::new().with_beta_1(cfg.adam_beta1 as f32).with_beta_2(cfg.adam_beta2 as f32).with_epsilon(cfg.adam_eps as f32).init()
}

impl Ppo {
    pub fn new(cfg: PpoConfig, net: ActorCritic, device: Device) -> Self {
        let optim = adam(&cfg);
        let learning_rate = cfg.learning_rate;
        Self { cfg, net, optim, learning_rate, device, mb: Minibatch::default() }
    }

    /// The network without autodiff, for rollouts and export.
    pub fn inference_net(&self) -> ActorCritic {
        self.net.valid()
    }

    pub fn update(&mut self, storage: &mut RolloutStorage, rng: &mut ChaCha8Rng) -> UpdateStats {
        let c = self.cfg.clone();
        let mut sums = UpdateStats::default();
        let mut count = 0usize;
        let (mut kl_first, mut kl_last_epoch) = (f64::NAN, 0.0);
        let mut skipped = 0usize;
        let (od, cd, ad) = (storage.obs_dim, storage.critic_obs_dim, storage.action_dim);
        for epoch in 0..c.num_learning_epochs {
            storage.shuffle(rng);
            for k in 0..c.num_mini_batches {
                storage.minibatch(k, c.num_mini_batches, &mut self.mb);
                let mb = &self.mb;
                let rows = mb.rows;
                let obs = tensor_f32(mb.obs.clone(), [rows, od], &self.device);
                let critic_obs = tensor_f32(mb.critic_obs.clone(), [rows, cd], &self.device);
                let actions = tensor_f32(mb.actions.clone(), [rows, ad], &self.device);
                let old_log_probs = tensor_f32(mb.log_probs.clone(), [rows], &self.device);
                let advantages = tensor_f32(mb.advantages.clone(), [rows], &self.device);
                let returns = tensor_f32(mb.returns.clone(), [rows], &self.device);
                let old_values = tensor_f32(mb.values.clone(), [rows], &self.device);

                let mean = self.net.action_mean(obs);
                let log_std = self.net.bounded_log_std();

                // The KL of this minibatch under the current policy steers the step size
                // before the step is taken, as in rsl_rl; it is logged under either schedule.
                let mu = f32_vec(mean.clone().inner());
                let sigma: Vec<f32> = f32_vec(log_std.clone().inner()).into_iter().map(f32::exp).collect();
                let kl = mean_kl(&mb.mu, &mb.sigma, &mu, &sigma, ad);
                if count == 0 {
                    kl_first = kl;
                }
                if epoch + 1 == c.num_learning_epochs {
                    kl_last_epoch += kl / c.num_mini_batches as f64;
                }
                if c.schedule == LrSchedule::Adaptive {
                    self.learning_rate = adapt(self.learning_rate, kl, &c);
                }

                let log_probs = ActorCritic::log_prob(mean, log_std.clone(), actions);
                // Bounded so one sample far off the new policy cannot overflow exp() into
                // inf·0 = NaN; the clipped surrogate ignores such ratios anyway.
                let ratio = (log_probs - old_log_probs).clamp(-MAX_LOG_RATIO, MAX_LOG_RATIO).exp();
                let surrogate = advantages.clone().neg().mul(ratio.clone());
                let surrogate_clipped = advantages.neg().mul(ratio.clamp(1.0 - c.clip_param, 1.0 + c.clip_param));
                let surrogate_loss = surrogate.max_pair(surrogate_clipped).mean();

                let values = self.net.value(critic_obs).reshape([-1]);
                let value_loss = if c.use_clipped_value_loss {
                    let clipped = old_values.clone() + (values.clone() - old_values).clamp(-c.clip_param, c.clip_param);
                    let a = (values - returns.clone()).square();
                    let b = (clipped - returns).square();
                    a.max_pair(b).mean()
                } else {
                    (returns - values).square().mean()
                };
                let entropy = ActorCritic::entropy(log_std);

                let loss =
                    surrogate_loss.clone() + value_loss.clone().mul_scalar(c.value_loss_coef) - entropy.clone().mul_scalar(c.entropy_coef);
                let loss_value = scalar(loss.clone());
                let grads = loss.backward();
                let mut grads = GradientsParams::from_grads(grads, &self.net);
                let grad_norm = clip_grad_norm(&self.net, &mut grads, c.max_grad_norm);
                if !(loss_value.is_finite() && grad_norm.is_finite()) {
                    // A non-finite step would poison every parameter for good: drop it
                    // and count it (the run log shows `skipped_steps`).
                    skipped += 1;
                    count += 1;
                    continue;
                }
                self.net = self.optim.step(self.learning_rate, self.net.clone(), grads);

                sums.value_loss += scalar(value_loss);
                sums.surrogate_loss += scalar(surrogate_loss);
                sums.entropy += scalar(entropy);
                sums.kl += kl;
                sums.grad_norm += grad_norm;
                count += 1;
            }
        }
        let n = (count - skipped).max(1) as f64;
        if c.schedule == LrSchedule::AdaptivePerUpdate {
            self.learning_rate = adapt(self.learning_rate, sums.kl / n, &c);
        }
        UpdateStats {
            skipped_steps: skipped,
            value_loss: sums.value_loss / n,
            surrogate_loss: sums.surrogate_loss / n,
            entropy: sums.entropy / n,
            kl: sums.kl / n,
            kl_first,
            kl_last_epoch,
            grad_norm: sums.grad_norm / n,
            learning_rate: self.learning_rate,
        }
    }
}

/// The adaptive-KL step: ÷1.5 above twice the target, ×1.5 below half of it, within
/// the bounds.
fn adapt(lr: f64, kl: f64, c: &PpoConfig) -> f64 {
    if kl > 2.0 * c.desired_kl {
        (lr / 1.5).max(c.lr_min)
    } else if kl < 0.5 * c.desired_kl && kl > 0.0 {
        (lr * 1.5).min(c.lr_max)
    } else {
        lr
    }
}

/// Mean over rows of KL(old || new) for diagonal Gaussians (rsl_rl's formula, including its
/// 1e-5 inside the logarithm). `sigma_new` is per component (state-independent).
pub fn mean_kl(mu_old: &[f32], sigma_old: &[f32], mu_new: &[f32], sigma_new: &[f32], action_dim: usize) -> f64 {
    let rows = mu_old.len() / action_dim;
    let mut total = 0.0f64;
    for r in 0..rows {
        for j in 0..action_dim {
            let i = r * action_dim + j;
            let (so, sn) = (sigma_old[i] as f64, sigma_new[j] as f64);
            let dm = mu_old[i] as f64 - mu_new[i] as f64;
            total += (sn / so + 1e-5).ln() + (so * so + dm * dm) / (2.0 * sn * sn) - 0.5;
        }
    }
    total / rows as f64
}

/// Scales all gradients together so their global L2 norm is at most `max_norm` (torch's
/// clip_grad_norm_). Returns the norm before clipping.
pub fn clip_grad_norm<M: Module>(module: &M, grads: &mut GradientsParams, max_norm: f64) -> f64 {
    struct Norm<'a> {
        grads: &'a GradientsParams,
        sumsq: f64,
    }
    impl ModuleVisitor for Norm<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.get::<D>(param.id) {
                self.sumsq += scalar(g.square().sum());
            }
        }
    }
    struct Scale<'a> {
        grads: &'a mut GradientsParams,
        factor: f64,
    }
    impl ModuleVisitor for Scale<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.remove::<D>(param.id) {
                self.grads.register(param.id, g.mul_scalar(self.factor));
            }
        }
    }
    let mut norm = Norm { grads, sumsq: 0.0 };
    module.visit(&mut norm);
    let total = norm.sumsq.sqrt();
    let coef = max_norm / (total + 1e-6);
    if coef < 1.0 {
        module.visit(&mut Scale { grads, factor: coef });
    }
    total
}

fn scalar(t: Tensor<1>) -> f64 {
    t.inner().into_scalar::<f64>()
}

fn f32_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().expect("float tensor")
}
