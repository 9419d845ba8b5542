//! End-to-end checks of the PPO engine on the cart-pole task: gradients against finite
//! differences, bit-exact resume, ONNX export against the training model, and learning progress.

use bodyhand_learn::actor_critic::{tensor, to_vec, ActorCritic, Mlp};
use bodyhand_learn::{Outcome, Runner, RunnerError, TrainConfig};

/// A runner on the registry's environment for `cfg`'s task (cart-pole here).
fn runner(cfg: TrainConfig) -> Result<Runner, RunnerError> {
    let env = bodyhand_tasks::make_env(&cfg.task).expect("the cart-pole task builds");
    Runner::new(cfg, env)
}

/// The run in `dir` resumed on the registry's environment.
fn resume(dir: &std::path::Path, cfg: Option<TrainConfig>) -> Result<Runner, RunnerError> {
    Runner::resume_with(dir, cfg, |c| Ok(bodyhand_tasks::make_env(&c.task)?))
}
use burn::module::Param;
use burn::nn::Linear;
use burn::tensor::{DType, Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// configs/cartpole.toml with the MJCF path made absolute and the schedule shortened.
fn cartpole_config(num_envs: usize, steps: usize, iterations: usize) -> TrainConfig {
    let path = repo().join("configs/cartpole.toml");
    let mut cfg = TrainConfig::load(&path).unwrap();
    let mjcf = repo().join("assets/tasks/cartpole/cartpole.xml");
    cfg.task.params.insert("mjcf".into(), toml::Value::String(mjcf.display().to_string()));
    cfg.task.num_envs = num_envs;
    cfg.runner.num_steps_per_env = steps;
    cfg.runner.max_iterations = iterations;
    cfg
}

// ---------------------------------------------------------------- gradients

struct Weights {
    actor: Vec<(usize, usize, Vec<f64>, Vec<f64>)>,
    critic: Vec<(usize, usize, Vec<f64>, Vec<f64>)>,
    log_std: Vec<f64>,
}

impl Weights {
    fn flat_len(&self) -> usize {
        let l = |m: &Vec<(usize, usize, Vec<f64>, Vec<f64>)>| m.iter().map(|x| x.2.len() + x.3.len()).sum::<usize>();
        l(&self.actor) + l(&self.critic) + self.log_std.len()
    }
    /// Mutable reference to flat parameter `k` (actor layers, critic layers, log std).
    fn at(&mut self, mut k: usize) -> &mut f64 {
        for m in [&mut self.actor, &mut self.critic] {
            for (_, _, w, b) in m.iter_mut() {
                if k < w.len() {
                    return &mut w[k];
                }
                k -= w.len();
                if k < b.len() {
                    return &mut b[k];
                }
                k -= b.len();
            }
        }
        &mut self.log_std[k]
    }
    fn build(&self, device: &Device) -> ActorCritic {
        let mlp = |m: &Vec<(usize, usize, Vec<f64>, Vec<f64>)>| Mlp {
            layers: m
                .iter()
                .map(|(i, o, w, b)| Linear {
                    weight: Param::from_tensor(tensor(w.clone(), [*i, *o], device, DType::F64)),
                    bias: Some(Param::from_tensor(tensor(b.clone(), [*o], device, DType::F64))),
                })
                .collect(),
        };
        ActorCritic {
            actor: mlp(&self.actor),
            actor_heads: Vec::new(),
            critic: mlp(&self.critic),
            log_std: Param::from_tensor(tensor(self.log_std.clone(), [self.log_std.len()], device, DType::F64)),
            log_std_min: -5.0,
            log_std_max: 2.0,
        }
    }
}

struct Batch {
    obs: Vec<f64>,
    critic_obs: Vec<f64>,
    actions: Vec<f64>,
    w_logp: Vec<f64>,
    w_value: Vec<f64>,
}

const ROWS: usize = 6;
const OD: usize = 4;
const CD: usize = 5;
const AD: usize = 2;

/// A smooth scalar that touches every parameter: weighted log-probabilities (actor and
/// log std), weighted values (critic) and the entropy.
fn objective(net: &ActorCritic, b: &Batch, device: &Device) -> Tensor<1> {
    let obs = tensor(b.obs.clone(), [ROWS, OD], device, DType::F64);
    let critic_obs = tensor(b.critic_obs.clone(), [ROWS, CD], device, DType::F64);
    let actions = tensor(b.actions.clone(), [ROWS, AD], device, DType::F64);
    let log_std = net.bounded_log_std();
    let logp = ActorCritic::log_prob(net.action_mean(obs), log_std.clone(), actions);
    let v = net.value(critic_obs).reshape([-1]);
    let wl = tensor(b.w_logp.clone(), [ROWS], device, DType::F64);
    let wv = tensor(b.w_value.clone(), [ROWS], device, DType::F64);
    (logp * wl).sum() + (v.clone() * v * wv).sum().mul_scalar(0.5) + ActorCritic::entropy(log_std).mul_scalar(0.3)
}

#[test]
fn actor_critic_gradients_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let device = Device::flex().autodiff();
    let cfg = bodyhand_policy::config::PolicyConfig {
        actor_hidden_dims: vec![7, 5],
        critic_hidden_dims: vec![6],
        init_noise_std: 0.7,
        ..Default::default()
    };
    let net = ActorCritic::new(OD, CD, AD, &cfg, &mut rng, &device, DType::F64);
    let mut weights = Weights { actor: net.actor.weights(), critic: net.critic.weights(), log_std: to_vec(net.log_std.val()) };
    // Move the log std off its initial value so both components differ.
    weights.log_std = vec![-0.4, 0.25];
    let mut u = |n: usize, s: f64| (0..n).map(|_| rng.gen_range(-s..s)).collect::<Vec<f64>>();
    let batch = Batch {
        obs: u(ROWS * OD, 1.5),
        critic_obs: u(ROWS * CD, 1.5),
        actions: u(ROWS * AD, 1.0),
        w_logp: u(ROWS, 1.0),
        w_value: u(ROWS, 1.0),
    };

    let net = weights.build(&device);
    let grads = objective(&net, &batch, &device).backward();
    let mut analytic = Vec::new();
    for mlp in [&net.actor, &net.critic] {
        for l in &mlp.layers {
            analytic.extend(to_vec(l.weight.val().grad(&grads).expect("weight gradient")));
            analytic.extend(to_vec(l.bias.as_ref().unwrap().val().grad(&grads).expect("bias gradient")));
        }
    }
    analytic.extend(to_vec(net.log_std.val().grad(&grads).expect("log std gradient")));
    assert_eq!(analytic.len(), weights.flat_len());

    let plain = Device::flex();
    let value_at = |w: &Weights| to_vec(objective(&w.build(&plain), &batch, &plain))[0];
    let h = 1e-6;
    let mut worst = 0.0f64;
    for k in 0..weights.flat_len() {
        let x0 = *weights.at(k);
        *weights.at(k) = x0 + h;
        let up = value_at(&weights);
        *weights.at(k) = x0 - h;
        let down = value_at(&weights);
        *weights.at(k) = x0;
        let numeric = (up - down) / (2.0 * h);
        let err = (numeric - analytic[k]).abs() / (1.0 + numeric.abs());
        worst = worst.max(err);
        assert!(err < 1e-6, "parameter {k}: backprop {} vs finite difference {numeric}", analytic[k]);
    }
    eprintln!("{} parameters, worst relative gradient error {worst:.2e}", weights.flat_len());
}

// ---------------------------------------------------------------- resume

#[test]
fn interrupted_and_resumed_run_equals_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let never = AtomicBool::new(false);
    let total = 6;
    let mut cfg = cartpole_config(16, 16, total);
    cfg.runner.save_interval = 2;

    let mut whole = runner(cfg.clone()).unwrap();
    assert_eq!(whole.train(&dir.path().join("whole"), &never, None).unwrap(), Outcome::Finished);

    // The first part stops at iteration 3 the way Ctrl-C stops it: stop flag raised,
    // checkpoint written, process gone.
    let part_dir = dir.path().join("part");
    {
        let mut first = runner(cfg.clone()).unwrap();
        for _ in 0..3 {
            first.iterate();
        }
        let stop = AtomicBool::new(true);
        assert_eq!(first.train(&part_dir, &stop, None).unwrap(), Outcome::Interrupted);
        assert_eq!(first.iteration, 3);
    }
    let mut resumed = resume(&part_dir, None).unwrap();
    assert_eq!(resumed.iteration, 3);
    assert_eq!(resumed.train(&part_dir, &never, None).unwrap(), Outcome::Finished);
    assert_eq!(resumed.iteration, total);

    let a = whole.flat_parameters();
    let b = resumed.flat_parameters();
    assert_eq!(a.len(), b.len());
    let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(worst <= 1e-6, "weights differ by {worst:e}");
    assert_eq!(whole.obs_norm, resumed.obs_norm);
    assert_eq!(whole.ppo.learning_rate, resumed.ppo.learning_rate);
    let ret = |r: &Runner| r.log.iter().map(|l| (l.env_steps, l.mean_return.to_bits(), l.kl.to_bits())).collect::<Vec<_>>();
    assert_eq!(ret(&whole), ret(&resumed));
    // And training actually changed the weights.
    let init = runner(cfg).unwrap().flat_parameters();
    let moved = a.iter().zip(&init).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(moved > 1e-3, "weights barely moved ({moved:e})");
    eprintln!("resume: worst weight difference {worst:e}, weights moved by up to {moved:.3}");

    // A checkpoint from another config is refused with a clear error.
    let mut other = cartpole_config(8, 16, total);
    other.runner.save_interval = 2;
    let err = resume(&part_dir, Some(other)).err().expect("mismatched config must fail");
    assert!(format!("{err:#}").contains("differs"), "{err:#}");
}

/// A warm start takes another run's networks and normalizers and nothing else: at its
/// first step it acts exactly as that run's final policy, then trains with its own
/// optimizer, counters and environments; a run with another architecture is refused.
#[test]
fn warm_start_continues_from_another_runs_networks() {
    let dir = tempfile::tempdir().unwrap();
    let never = AtomicBool::new(false);
    let mut cfg = cartpole_config(16, 16, 4);
    cfg.runner.save_interval = 2;
    let mut first = runner(cfg.clone()).unwrap();
    first.train(&dir.path().join("first"), &never, None).unwrap();

    let mut next_cfg = cfg.clone();
    next_cfg.runner.init_from = Some(dir.path().join("first"));
    next_cfg.runner.seed = 99;
    next_cfg.algorithm.learning_rate *= 0.5;
    let mut next = runner(next_cfg.clone()).unwrap();
    assert_eq!(next.iteration, 0);
    assert_eq!(next.env_steps, 0);
    assert_eq!(next.flat_parameters(), first.flat_parameters());
    assert_eq!(
        (&next.obs_norm.mean, &next.obs_norm.var, next.obs_norm.count),
        (&first.obs_norm.mean, &first.obs_norm.var, first.obs_norm.count)
    );
    assert_eq!(next.ppo.learning_rate, next_cfg.algorithm.learning_rate);
    let obs: Vec<f32> = (0..next.spec.obs_dim).map(|k| 0.1 * k as f32 - 0.2).collect();
    assert_eq!(next.act_deterministic(&obs), first.act_deterministic(&obs));
    let cold = runner(cfg.clone()).unwrap();
    assert_ne!(cold.flat_parameters(), first.flat_parameters(), "the warm start is not the initialization");
    next.train(&dir.path().join("next"), &never, None).unwrap();
    assert_ne!(next.flat_parameters(), first.flat_parameters(), "it trains on");
    // Resuming the warm-started run needs its own checkpoint only.
    std::fs::remove_dir_all(dir.path().join("first")).unwrap();
    let resumed = resume(&dir.path().join("next"), None).unwrap();
    assert_eq!(resumed.flat_parameters(), next.flat_parameters());

    // With a noise restart the actor's weights are the other run's and every action's
    // noise is the configured one; that needs a warm start and a std inside the bounds.
    let mut quiet = cfg.clone();
    quiet.runner.init_from = Some(dir.path().join("next"));
    quiet.runner.warm_start_noise_std = Some(0.2);
    let quiet = runner(quiet).unwrap();
    assert_eq!(quiet.act_deterministic(&obs), resumed.act_deterministic(&obs));
    let stds = quiet.ppo.net.std();
    assert!(stds.iter().all(|s| (s - 0.2).abs() < 1e-6), "{stds:?}");
    assert!(resumed.ppo.net.std().iter().all(|s| (s - 0.2).abs() > 1e-3), "the run it came from had another noise");
    let mut cold_quiet = cfg.clone();
    cold_quiet.runner.warm_start_noise_std = Some(0.2);
    assert!(cold_quiet.validate().unwrap_err().to_string().contains("runner.init_from"));
    let mut too_loud = quiet.cfg.clone();
    too_loud.runner.warm_start_noise_std = Some(100.0);
    assert!(too_loud.validate().unwrap_err().to_string().contains("log_std_max"));

    let mut other = cfg.clone();
    other.policy.actor_hidden_dims = vec![8];
    other.runner.init_from = Some(dir.path().join("next"));
    let err = runner(other).err().expect("another architecture must be refused");
    assert!(format!("{err:#}").contains("[policy]"), "{err:#}");
}

// ---------------------------------------------------------------- ONNX

#[test]
fn exported_onnx_matches_the_rust_actor_in_the_deployment_evaluator() {
    // The training model against its export run by the evaluator the 50 Hz loop uses;
    // the evaluator itself is checked against ONNX Runtime by python/tests/test_onnx.py.
    use bodyhand_policy::inference::DeployedActor;
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = cartpole_config(16, 16, 2);
    cfg.policy.actor_hidden_dims = vec![32, 16];
    let mut runner = runner(cfg).unwrap();
    runner.train(dir.path(), &AtomicBool::new(false), None).unwrap();
    assert!(runner.obs_norm.count > 0, "normalization statistics must be non-trivial");

    let onnx_path = dir.path().join("policy.onnx");
    let meta: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.path().join("policy.json")).unwrap()).unwrap();
    assert_eq!(meta["obs_dim"], 5);
    assert_eq!(meta["action_names"][0], "slider");
    assert_eq!(meta["observation_layout"][1]["name"], "pole_cos");

    let rows = 100;
    let od = runner.spec.obs_dim;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let scale = [1.8f32, 1.0, 1.0, 3.0, 8.0];
    let obs: Vec<f32> = (0..rows * od).map(|i| rng.gen_range(-1.0f32..1.0) * scale[i % od]).collect();
    let rust = runner.act_deterministic(&obs);

    let actor = DeployedActor::load(&onnx_path).unwrap();
    let mut scratch = actor.scratch();
    let mut out = vec![0.0f32; actor.action_dim];
    let mut onnx_actions = Vec::with_capacity(rust.len());
    for row in obs.chunks_exact(od) {
        actor.forward(row, &mut scratch, &mut out);
        onnx_actions.extend_from_slice(&out);
    }
    assert_eq!(onnx_actions.len(), rust.len());
    let worst = onnx_actions.iter().zip(&rust).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    let spread = rust.iter().map(|a| a.abs()).fold(0.0f32, f32::max);
    assert!(spread > 1e-3, "actions are all ~0; the comparison would be vacuous");
    assert!(worst <= 1e-5, "the exported ONNX and the Rust actor differ by {worst:e}");
    eprintln!("onnx: {rows} observations, worst difference {worst:e} (actions up to {spread:.3})");
}

// ---------------------------------------------------------------- learning

/// Swing-up from hanging down: with 64 envs x 32 steps, 40 iterations (82k env steps)
/// must lift the mean episode return by at least 60 (of 500) over the first
/// episodes' mean.
#[test]
fn cartpole_return_rises_with_training() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = cartpole_config(64, 32, 40);
    let mut runner = runner(cfg).unwrap();
    runner.train(dir.path(), &AtomicBool::new(false), None).unwrap();
    let first = runner.log.iter().find(|l| l.mean_return.is_finite()).unwrap().mean_return;
    let last = runner.log.last().unwrap().mean_return;
    eprintln!("learning: mean return {first:.1} -> {last:.1} over {} env steps", runner.env_steps);
    assert!(last >= first + 60.0, "mean return rose only from {first:.1} to {last:.1}");
    assert!(dir.path().join("curves.png").exists() && dir.path().join("log.csv").exists());
}
