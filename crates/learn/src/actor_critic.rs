//! The actor-critic network (burn module): an ELU MLP actor (optionally a shared trunk
//! with several output heads, concatenated) giving the mean of a Gaussian policy with a learnable, state-independent, bounded log standard deviation,
//! and an ELU MLP critic with its own input (the privileged observation).
//! In: normalized actor / critic observations (`rows x dim` tensors). Out: action means,
//! log-probabilities, entropy, values.

use bodyhand_policy::config::PolicyConfig;
use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{DType, Device, Tensor, TensorData};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

const LN_2PI: f64 = 1.837_877_066_409_345_5;

#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
}

impl Mlp {
    /// `dims` = [input, hidden..., output]. Weights and biases follow torch's default
    /// Linear initialization, U(-1/sqrt(fan_in), 1/sqrt(fan_in)), drawn from `rng`.
    fn new(dims: &[usize], zero_last: bool, rng: &mut ChaCha8Rng, device: &Device, dtype: DType) -> Self {
        let n = dims.len() - 1;
        let layers = (0..n)
            .map(|i| {
                let (din, dout) = (dims[i], dims[i + 1]);
                let bound = 1.0 / (din as f64).sqrt();
                let zero = zero_last && i == n - 1;
                let mut draw =
                    |len: usize| -> Vec<f64> { (0..len).map(|_| if zero { 0.0 } else { rng.gen_range(-bound..bound) }).collect() };
                let w = draw(din * dout);
                let b = draw(dout);
                Linear {
                    weight: Param::from_tensor(tensor(w, [din, dout], device, dtype)),
                    bias: Some(Param::from_tensor(tensor(b, [dout], device, dtype))),
                }
            })
            .collect();
        Mlp { layers }
    }

    pub fn parameter_count(&self) -> usize {
        self.layers
            .iter()
            .map(|l| {
                let [i, o] = l.weight.val().dims();
                i * o + o
            })
            .sum()
    }

    pub fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
            if i < last {
                x = elu(x);
            }
        }
        x
    }

    /// Each layer's weight (`in x out`, row-major) and bias, as f64.
    pub fn weights(&self) -> Vec<(usize, usize, Vec<f64>, Vec<f64>)> {
        self.layers
            .iter()
            .map(|l| {
                let [din, dout] = l.weight.val().dims();
                let w = to_vec(l.weight.val());
                let b = l.bias.as_ref().map(|b| to_vec(b.val())).unwrap_or_else(|| vec![0.0; dout]);
                (din, dout, w, b)
            })
            .collect()
    }
}

#[derive(Module, Debug)]
pub struct ActorCritic {
    /// The whole actor, or the shared trunk when `actor_heads` is not empty.
    pub actor: Mlp,
    pub actor_heads: Vec<Mlp>,
    pub critic: Mlp,
    pub log_std: Param<Tensor<1>>,
    pub log_std_min: f64,
    pub log_std_max: f64,
}

impl ActorCritic {
    pub fn new(
        obs_dim: usize,
        critic_obs_dim: usize,
        action_dim: usize,
        cfg: &PolicyConfig,
        rng: &mut ChaCha8Rng,
        device: &Device,
        dtype: DType,
    ) -> Self {
        let dims = |input: usize, hidden: &[usize], out: usize| {
            let mut d = vec![input];
            d.extend_from_slice(hidden);
            d.push(out);
            d
        };
        let (actor, actor_heads) = if cfg.actor_heads.is_empty() {
            (Mlp::new(&dims(obs_dim, &cfg.actor_hidden_dims, action_dim), cfg.zero_init_actor_output, rng, device, dtype), Vec::new())
        } else {
            let mut trunk = vec![obs_dim];
            trunk.extend_from_slice(&cfg.actor_hidden_dims);
            let width = *trunk.last().unwrap();
            let trunk = Mlp::new(&trunk, false, rng, device, dtype);
            let heads = cfg
                .actor_heads
                .iter()
                .map(|h| Mlp::new(&dims(width, &h.hidden_dims, h.size), cfg.zero_init_actor_output, rng, device, dtype))
                .collect();
            (trunk, heads)
        };
        let critic = Mlp::new(&dims(critic_obs_dim, &cfg.critic_hidden_dims, 1), false, rng, device, dtype);
        let log_std = Param::from_tensor(tensor(vec![cfg.init_noise_std.ln(); action_dim], [action_dim], device, dtype));
        ActorCritic { actor, actor_heads, critic, log_std, log_std_min: cfg.log_std_min, log_std_max: cfg.log_std_max }
    }

    /// This network with its actor's and critic's inputs rearranged: input `i` of the
    /// result takes the first-layer weights of input `actor_rows[i]` (`critic_rows[i]`) of
    /// this one, or zeros where that is None, so the new inputs start without any effect
    /// and the function of the old ones is kept. Every other parameter is copied.
    pub fn with_inputs(&self, actor_rows: &[Option<usize>], critic_rows: &[Option<usize>]) -> ActorCritic {
        fn remap(mlp: &Mlp, rows: &[Option<usize>]) -> Mlp {
            let mut layers = mlp.layers.clone();
            let first = &mlp.layers[0];
            let w = first.weight.val();
            let [_, dout] = w.dims();
            let (device, dtype) = (w.device(), w.dtype());
            let old = to_vec(w);
            let mut new = vec![0.0; rows.len() * dout];
            for (i, r) in rows.iter().enumerate() {
                if let Some(j) = *r {
                    new[i * dout..(i + 1) * dout].copy_from_slice(&old[j * dout..(j + 1) * dout]);
                }
            }
            layers[0] = Linear { weight: Param::from_tensor(tensor(new, [rows.len(), dout], &device, dtype)), bias: first.bias.clone() };
            Mlp { layers }
        }
        ActorCritic {
            actor: remap(&self.actor, actor_rows),
            actor_heads: self.actor_heads.clone(),
            critic: remap(&self.critic, critic_rows),
            log_std: self.log_std.clone(),
            log_std_min: self.log_std_min,
            log_std_max: self.log_std_max,
        }
    }

    /// Sets every action component's noise standard deviation to `std` (a new parameter:
    /// the optimizer has no state for it yet).
    pub fn reset_noise_std(&mut self, std: f64) {
        let old = self.log_std.val();
        let n = old.dims()[0];
        self.log_std = Param::from_tensor(tensor(vec![std.ln(); n], [n], &old.device(), old.dtype()));
    }

    pub fn action_dim(&self) -> usize {
        self.log_std.val().dims()[0]
    }

    /// Deterministic action (the Gaussian mean), `rows x action_dim`.
    pub fn action_mean(&self, obs: Tensor<2>) -> Tensor<2> {
        if self.actor_heads.is_empty() {
            return self.actor.forward(obs);
        }
        let h = elu(self.actor.forward(obs));
        Tensor::cat(self.actor_heads.iter().map(|m| m.forward(h.clone())).collect(), 1)
    }

    /// Trainable parameters of the actor (trunk and heads; the log std excluded).
    pub fn actor_parameter_count(&self) -> usize {
        self.actor.parameter_count() + self.actor_heads.iter().map(Mlp::parameter_count).sum::<usize>()
    }

    /// State value, `rows x 1`.
    pub fn value(&self, critic_obs: Tensor<2>) -> Tensor<2> {
        self.critic.forward(critic_obs)
    }

    /// The bounded log standard deviation, `action_dim`.
    pub fn bounded_log_std(&self) -> Tensor<1> {
        self.log_std.val().clamp(self.log_std_min, self.log_std_max)
    }

    /// Current standard deviations as plain numbers.
    pub fn std(&self) -> Vec<f64> {
        to_vec(self.bounded_log_std()).into_iter().map(f64::exp).collect()
    }

    /// log N(actions | mean, diag(exp(log_std))^2), summed over action components: `rows`.
    pub fn log_prob(mean: Tensor<2>, log_std: Tensor<1>, actions: Tensor<2>) -> Tensor<1> {
        let log_std = log_std.unsqueeze_dim::<2>(0);
        let z = (actions - mean).div(log_std.clone().exp());
        let per_dim = z.square().mul_scalar(-0.5).sub(log_std).sub_scalar(0.5 * LN_2PI);
        per_dim.sum_dim(1).reshape([-1])
    }

    /// Entropy of the (state-independent) Gaussian, a 1-element tensor.
    pub fn entropy(log_std: Tensor<1>) -> Tensor<1> {
        let a = log_std.dims()[0] as f64;
        log_std.sum().add_scalar(0.5 * a * (1.0 + LN_2PI))
    }
}

/// A float tensor of the given shape and dtype from f64 values.
pub fn tensor<const D: usize>(values: Vec<f64>, shape: [usize; D], device: &Device, dtype: DType) -> Tensor<D> {
    Tensor::from_data(TensorData::new(values, shape), (device, dtype))
}

/// A float tensor from f32 values (kept f32).
pub fn tensor_f32<const D: usize>(values: Vec<f32>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(values, shape), (device, DType::F32))
}

/// A tensor's values as f64, whatever its float dtype.
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.into_data().convert::<f64>().try_to_vec::<f64>().expect("float tensor converts to f64")
}

/// ELU (alpha 1) with the exponential taken of min(x, 0). burn's `activation::elu`
/// evaluates exp(x) on every element and selects by mask, so a pre-activation above ~88
/// overflows exp and its masked-out gradient becomes 0 * inf = NaN (PPO then dropped
/// those minibatch steps: 1,266 in the first 180 iterations of a tracker run at learning
/// rate 3e-3, 119 in 160 at 1e-3). Same selection, same values.
pub fn elu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let negative = x.clone().lower_equal_scalar(0);
    let scaled = x.clone().clamp_max(0.0).exp().sub_scalar(1.0);
    x.mask_where(negative, scaled)
}

#[cfg(test)]
mod elu_gradient {
    use super::*;
    use burn::tensor::{Device, TensorData};

    #[test]
    fn same_values_as_burns_elu_and_finite_gradients_at_large_inputs() {
        let device = Device::flex().autodiff();
        let xs = vec![-120.0f32, -30.0, -1.5, -1e-3, 0.0, 1e-3, 2.0, 87.0, 95.0, 300.0];
        let x = Tensor::<1>::from_data(TensorData::new(xs.clone(), [xs.len()]), &device).require_grad();
        let ours = elu(x.clone());
        let theirs = burn::tensor::activation::elu(x.clone(), 1.0);
        let (a, b) = (ours.clone().into_data().try_to_vec::<f32>().unwrap(), theirs.clone().into_data().try_to_vec::<f32>().unwrap());
        assert_eq!(a, b, "the same forward values");
        let g = ours.sum().backward();
        let grad = x.grad(&g).unwrap().into_data().try_to_vec::<f32>().unwrap();
        assert!(grad.iter().all(|v| v.is_finite()), "{grad:?}");
        assert_eq!(&grad[6..], &[1.0; 4], "slope 1 above 0");
        assert!((grad[2] - (-1.5f32).exp()).abs() < 1e-6);
        // burn's own elu: the masked exp branch overflows above ~88 and poisons the gradient.
        let g = theirs.sum().backward();
        let grad = x.grad(&g).unwrap().into_data().try_to_vec::<f32>().unwrap();
        assert!(grad[8].is_nan() && grad[9].is_nan(), "{grad:?}");
    }
}
