//! The tracker task (design.md §9.6): the untrained policy is the reference tracker, the
//! exported actor acts through `LearnedTracker` exactly as it trained, and a resumed run
//! continues the uninterrupted one bit for bit.

use crate::common;

use bodyhand_learn::{Runner, TrainConfig};
use bodyhand_motion::synth::Regime;
use bodyhand_plant::control::{BodyTracker, ClipWindow, LearnedTracker, ReferenceWindow};
use bodyhand_plant::tracker_task::{TrackerTaskConfig, TrackerVecEnv};
use bodyhand_plant::{PlantReference, PlantSetup};
use bodyhand_policy::{Env, StepBuffers};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// configs/tracker.toml at test scale: two environments, short rollouts.
fn config(num_envs: usize, iterations: usize) -> TrainConfig {
    let mut cfg = TrainConfig::load(&common::root().join("configs/tracker.toml")).unwrap();
    cfg.task.num_envs = num_envs;
    cfg.runner.num_steps_per_env = 8;
    cfg.runner.max_iterations = iterations;
    cfg.runner.save_interval = 1000;
    cfg.policy.actor_hidden_dims = vec![32, 32];
    cfg.policy.critic_hidden_dims = vec![32, 32];
    cfg
}

fn references(setup: &PlantSetup) -> Vec<Arc<PlantReference>> {
    vec![common::reference(setup, Regime::Locomotion, 6.0, 71), common::reference(setup, Regime::Manipulation, 6.0, 72)]
}

fn env(setup: &PlantSetup, refs: &[Arc<PlantReference>], cfg: &TrainConfig) -> Box<dyn Env> {
    let task = TrackerTaskConfig::parse(&cfg.task).unwrap();
    Box::new(TrackerVecEnv::new(setup.model.clone(), refs.to_vec(), cfg.task.num_envs, &task))
}

#[test]
fn untrained_tracker_commands_the_reference_posture() {
    let setup = common::setup();
    let refs = references(&setup);
    let cfg = config(2, 1);
    let task = TrackerTaskConfig::parse(&cfg.task).unwrap();
    let mut venv = TrackerVecEnv::new(setup.model.clone(), refs.clone(), 2, &task);
    let mut buf = StepBuffers::new(venv.spec());
    venv.reset(3, false, &mut buf);
    let runner = Runner::with_env(cfg, env(&setup, &refs, &config(2, 1))).unwrap();
    let a = runner.act_deterministic(&buf.obs);
    assert!(a.iter().all(|x| *x == 0.0), "zero-initialized output layer");
    // Zero actions are targets at the reference: q* = q_ref + s ⊙ 0.
    let e = venv.envs().next().unwrap();
    let f = ClipWindow::new(&e.plant.reference, e.plant.t + 1);
    for j in &e.interface.joints {
        assert_eq!(e.interface.target(j, &f.frame(0), 0.0), f.frame(0).q_ref[j.qpos_adr]);
    }
}

#[test]
fn exported_tracker_acts_as_it_trained() {
    let setup = common::setup();
    let refs = references(&setup);
    let cfg = config(2, 2);
    let mut runner = Runner::with_env(cfg.clone(), env(&setup, &refs, &cfg)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    runner.train(dir.path(), &AtomicBool::new(false), None).unwrap();
    let robot = &setup.model.robot;
    let mut tracker = LearnedTracker::load(&dir.path().join("policy.onnx"), robot).unwrap();
    assert_eq!(tracker.interface().dim(), runner.spec.obs_dim);

    // A few steps of a fresh environment under the trained policy; at each, the deployed
    // tracker (its own observation from the robot state and the window) must give the
    // targets the training-side actor gives on the environment's observation.
    let task = TrackerTaskConfig::parse(&cfg.task).unwrap();
    let mut venv = TrackerVecEnv::new(setup.model.clone(), refs.clone(), 1, &task);
    let mut buf = StepBuffers::new(venv.spec());
    venv.reset(5, false, &mut buf);
    let nb = robot.body_joints.len();
    let mut out = vec![0.0; nb];
    let mut prev_applied = vec![0.0; nb];
    let mut worst = 0.0f64;
    let mut moved = 0.0f64;
    {
        let e = venv.envs().next().unwrap();
        tracker.reset(&e.plant.state);
    }
    for step in 0..20 {
        let a = runner.act_deterministic(&buf.obs);
        let e = venv.envs().next().unwrap();
        let window = ClipWindow::new(&e.plant.reference, e.plant.t + 1);
        tracker.act(&e.plant.state, &window, &prev_applied, &mut out);
        let f0 = window.frame(0);
        for (k, j) in e.interface.joints.iter().enumerate() {
            let trained = e.interface.target(j, &f0, a[k] as f64);
            let deployed = robot.body_joints[j.body].default_pos + out[j.body] * robot.body_joints[j.body].action_scale;
            worst = worst.max((trained - deployed).abs());
            moved = moved.max((trained - f0.q_ref[j.qpos_adr]).abs());
        }
        prev_applied.copy_from_slice(&out);
        venv.step(&a, &mut buf);
        if buf.dones[0] {
            assert!(step > 0);
            break;
        }
    }
    eprintln!("deployed vs trained targets: max |Δ| {worst:.2e} rad; policy moved targets up to {moved:.3} rad off the reference");
    assert!(moved > 1e-4, "two PPO iterations move the policy off the reference");
    assert!(worst < 1e-5, "max target difference {worst} rad");
}

#[test]
fn resumed_tracker_training_continues_bit_for_bit() {
    let setup = common::setup();
    let refs = references(&setup);
    let cfg = config(3, 4);
    let dir = tempfile::tempdir().unwrap();
    let stop = AtomicBool::new(false);

    let mut whole = Runner::with_env(cfg.clone(), env(&setup, &refs, &cfg)).unwrap();
    whole.train(&dir.path().join("whole"), &stop, None).unwrap();

    let mut half_cfg = cfg.clone();
    half_cfg.runner.max_iterations = 2;
    let mut first = Runner::with_env(half_cfg, env(&setup, &refs, &cfg)).unwrap();
    let part = dir.path().join("part");
    first.train(&part, &stop, None).unwrap();
    drop(first);
    let mut resumed = Runner::resume_with(&part, Some(cfg.clone()), |c| Ok(env(&setup, &refs, c))).unwrap();
    assert_eq!(resumed.iteration, 2);
    resumed.train(&part, &stop, None).unwrap();

    assert_eq!(resumed.env_steps, whole.env_steps);
    let (a, b) = (whole.flat_parameters(), resumed.flat_parameters());
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "parameters differ after resume");
    for (x, y) in whole.log.iter().zip(&resumed.log) {
        assert_eq!(x.mean_return.to_bits(), y.mean_return.to_bits(), "iteration {}", x.iteration);
        assert_eq!(x.env.get("harness_max"), y.env.get("harness_max"));
        assert_eq!(
            x.env.get("reward_total").map(|v| v.to_bits()),
            y.env.get("reward_total").map(|v| v.to_bits()),
            "iteration {}",
            x.iteration
        );
    }
}

/// A warm start into a run whose actor sees one more term (`base_lin_vel`) keeps the
/// policy: the new inputs' first-layer weights start at zero and every other weight and
/// normalizer statistic is carried over, so it acts as the run it came from; a run that
/// drops a term of the checkpoint is refused, naming it.
#[test]
fn warm_start_adds_an_observation_term_without_changing_the_policy() {
    let setup = common::setup();
    let refs = references(&setup);
    let cfg = config(2, 2);
    let dir = tempfile::tempdir().unwrap();
    let stop = AtomicBool::new(false);
    let mut first = Runner::with_env(cfg.clone(), env(&setup, &refs, &cfg)).unwrap();
    first.train(&dir.path().join("first"), &stop, None).unwrap();

    let terms: Vec<String> = TrackerTaskConfig::parse(&cfg.task).unwrap().observation;
    let mut wider = cfg.clone();
    let mut with_vel = terms.clone();
    with_vel.insert(3, "base_lin_vel".into());
    wider.task.params.insert("observation".into(), toml::Value::Array(with_vel.iter().cloned().map(toml::Value::String).collect()));
    wider.runner.init_from = Some(dir.path().join("first"));
    let mut next = Runner::with_env(wider.clone(), env(&setup, &refs, &wider)).unwrap();
    next.warm_start().unwrap();
    assert_eq!(next.spec.obs_dim, first.spec.obs_dim + 3);
    let seg = next.spec.obs_layout.iter().find(|s| s.name == "base_lin_vel").unwrap().clone();
    // Any observation of the wider run, and the same without its base_lin_vel values.
    let obs: Vec<f32> = (0..next.spec.obs_dim).map(|k| ((k * 7 % 13) as f32) * 0.1 - 0.5).collect();
    let old: Vec<f32> = obs.iter().enumerate().filter(|(k, _)| !(seg.offset..seg.offset + seg.len).contains(k)).map(|(_, x)| *x).collect();
    let (a, b) = (next.act_deterministic(&obs), first.act_deterministic(&old));
    let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "actions differ by {worst}");
    assert!(a.iter().any(|x| *x != 0.0), "the trained policy acts");
    let keep = |k: usize| if k < seg.offset { k } else { k - seg.len };
    for k in (0..next.spec.obs_dim).filter(|k| !(seg.offset..seg.offset + seg.len).contains(k)) {
        assert_eq!(next.obs_norm.mean[k], first.obs_norm.mean[keep(k)]);
    }
    assert!((seg.offset..seg.offset + seg.len).all(|k| next.obs_norm.var[k] > 0.0));
    next.train(&dir.path().join("next"), &stop, None).unwrap();

    let mut narrower = cfg.clone();
    let fewer: Vec<toml::Value> = terms.iter().filter(|t| *t != "joint_vel").cloned().map(toml::Value::String).collect();
    narrower.task.params.insert("observation".into(), toml::Value::Array(fewer));
    narrower.runner.init_from = Some(dir.path().join("first"));
    let mut refused = Runner::with_env(narrower.clone(), env(&setup, &refs, &narrower)).unwrap();
    let err = refused.warm_start().unwrap_err().to_string();
    assert!(err.contains("joint_vel") && err.contains("init_from"), "{err}");
}

/// The harness curriculum's signal: every environment's falls, or only the supported
/// ones' (every one's again once nothing is supported); the log splits the falls by
/// support, and with every reset at strength 0 all of them are unsupported.
#[test]
fn harness_curriculum_steers_on_the_falls_its_config_names() {
    use bodyhand_plant::tracker_task::curriculum::{FallSignal, HarnessCurriculum};
    let all = HarnessCurriculum::default();
    let supported = HarnessCurriculum { signal: FallSignal::Supported, ..all };
    assert_eq!(all.signal_of(Some(3.0), Some(1.0)), Some(3.0));
    assert_eq!(supported.signal_of(Some(3.0), Some(1.0)), Some(1.0));
    assert_eq!(supported.signal_of(Some(3.0), None), Some(3.0));
    // 3 falls/min sits between lower_below (2) and raise_above (5): h_max holds on every
    // environment's falls and is lowered on the supported ones' 1 fall/min.
    assert_eq!(all.next_max(0.4, all.signal_of(Some(3.0), Some(1.0))), 0.4);
    assert!((supported.next_max(0.4, supported.signal_of(Some(3.0), Some(1.0))) - 0.38).abs() < 1e-12);

    let setup = common::setup();
    let refs = references(&setup);
    let mut cfg = config(3, 3);
    let harness = cfg.task.params.get_mut("harness").and_then(|h| h.as_table_mut()).unwrap();
    harness.insert("zero_share".into(), toml::Value::Float(1.0));
    harness.insert("signal".into(), toml::Value::String("supported".into()));
    let mut runner = Runner::with_env(cfg.clone(), env(&setup, &refs, &cfg)).unwrap();
    runner.train(&tempfile::tempdir().unwrap().path().join("run"), &AtomicBool::new(false), None).unwrap();
    for row in &runner.log {
        assert_eq!(row.env.get("falls_per_min_unsupported"), row.env.get("falls_per_min"), "iteration {}", row.iteration);
        assert_eq!(row.env.get("falls_per_min_supported"), Some(&0.0));
        assert_eq!(row.env.get("harness_mean"), Some(&0.0));
        // What the log reports as h_max is the strength a reset could get: none.
        assert_eq!(row.env.get("harness_max"), Some(&0.0), "iteration {}", row.iteration);
    }
    let every_reset_at_zero = HarnessCurriculum { zero_share: 1.0, ..all };
    assert_eq!((every_reset_at_zero.applied_max(0.6), all.applied_max(0.6)), (0.0, 0.6));
}

/// The harness-0 continuation stages (configs/tracker_h0/) are the committed tracker task
/// with every environment at strength 0, each warm-started from the stage before it;
/// stage 2 restarts the action noise, stage 3 turns the pushes off.
#[test]
fn harness_zero_stages_chain_from_the_committed_run() {
    let base = TrainConfig::load(&common::root().join("configs/tracker.toml")).unwrap();
    let stage = |f: &str| TrainConfig::load(&common::root().join("configs/tracker_h0").join(f)).unwrap();
    let files = [
        "stage1_h0.toml",
        "stage2_noise.toml",
        "stage3_no_pushes.toml",
        "stage4_pushes.toml",
        "stage5_failure_credit.toml",
        "stage6_posture.toml",
        "stage7_base_lin_vel.toml",
        "stage8_exploration.toml",
        "stage9_dense_pushes.toml",
        "stage10_harder_pushes.toml",
    ];
    // Each file names the stage before it as its base, so it states only what it changes.
    let base_of = |f: &str| {
        let text = std::fs::read_to_string(common::root().join("configs/tracker_h0").join(f)).unwrap();
        toml::from_str::<toml::Table>(&text).unwrap()["base"].as_str().unwrap().to_string()
    };
    let mut predecessors = vec!["../tracker.toml"];
    predecessors.extend(&files[..files.len() - 1]);
    assert_eq!(files.map(base_of).to_vec(), predecessors);
    let stages = files.map(stage);
    let from: Vec<_> = stages.iter().map(|c| c.runner.init_from.clone().unwrap()).collect();
    let runs = [
        "runs/tracker",
        "runs/tracker_h0_1",
        "runs/tracker_h0_2",
        "runs/tracker_h0_3",
        "runs/tracker_h0_4",
        "runs/tracker_h0_5",
        "runs/tracker_h0_6",
        "runs/tracker_h0_7",
        "runs/tracker_h0_8",
        "runs/tracker_h0_9",
    ];
    assert_eq!(from, runs.map(std::path::PathBuf::from));
    for c in &stages {
        assert_eq!(c.policy, base.policy, "a warm start needs the same [policy]");
        let task = TrackerTaskConfig::parse(&c.task).unwrap();
        assert_eq!((task.harness.initial_max, task.harness.zero_share), (0.0, 1.0));
        assert_eq!(task.corpus, TrackerTaskConfig::parse(&base.task).unwrap().corpus);
    }
    let pushes = |c: &TrainConfig| TrackerTaskConfig::parse(&c.task).unwrap().pushes.enabled;
    assert_eq!(
        stages.iter().map(|c| c.runner.warm_start_noise_std).collect::<Vec<_>>(),
        [None, Some(0.3), Some(0.3), Some(0.3), Some(0.3), Some(0.3), Some(0.3), Some(0.6), Some(0.5), Some(0.5)]
    );
    assert_eq!(stages.iter().map(pushes).collect::<Vec<_>>(), [true, true, false, true, true, true, true, true, true, true]);
    // Stage 9 pushes twice as often as `eval --pushes` (its kick sizes unchanged), stage 10
    // as often with kicks 1.5x the eval's (vertical unchanged); the stages before them at
    // the eval's schedule.
    let schedule = |c: &TrainConfig| {
        let p = TrackerTaskConfig::parse(&c.task).unwrap().pushes;
        (p.interval_s, p.lin_xy_m_s, p.lin_z_m_s, p.ang_rad_s)
    };
    let eval_pushes = bodyhand_plant::pushes::Pushes::default();
    let at_eval = (eval_pushes.interval_s, eval_pushes.lin_xy_m_s, eval_pushes.lin_z_m_s, eval_pushes.ang_rad_s);
    assert!(stages[..8].iter().all(|c| schedule(c) == at_eval));
    assert_eq!(schedule(&stages[8]), ([0.5, 1.5], at_eval.1, at_eval.2, at_eval.3));
    assert_eq!(schedule(&stages[9]), ([0.5, 1.5], 1.5 * at_eval.1, at_eval.2, 1.5 * at_eval.3));
    use bodyhand_plant::tracker_task::curriculum::StartCredit;
    let task = |i: usize| TrackerTaskConfig::parse(&stages[i].task).unwrap();
    assert_eq!(
        (0..8).map(|i| task(i).start_sampling.credit).collect::<Vec<_>>()[3..],
        [StartCredit::Start, StartCredit::Failure, StartCredit::Failure, StartCredit::Failure, StartCredit::Failure]
    );
    assert_eq!((stages[3].algorithm.lr_min, stages[4].algorithm.lr_min), (1e-4, 3e-5));
    assert_eq!(
        (task(5).reward.sigma_body_pos_m, task(5).reward.sigma_joint_pos_rad, task(5).reward.sigma_anchor_ori_rad),
        (0.15, 0.3, 0.25)
    );
    assert!(!task(5).observation.contains(&"base_lin_vel".to_string()) && task(6).observation.contains(&"base_lin_vel".to_string()));
    assert_eq!(task(7).observation, task(6).observation);
    // Stage 9 is stage 8 but for its pushes and its warm start, stage 10 stage 9 but for
    // its kick sizes and its warm start.
    let but_for_pushes_and_warm_start = |later: &TrainConfig, earlier: &TrainConfig| {
        let mut c = later.clone();
        c.task.params.insert("pushes".into(), earlier.task.params["pushes"].clone());
        c.runner.init_from = earlier.runner.init_from.clone();
        c.runner.warm_start_noise_std = earlier.runner.warm_start_noise_std;
        c
    };
    assert_eq!(but_for_pushes_and_warm_start(&stages[8], &stages[7]), stages[7]);
    assert_eq!(but_for_pushes_and_warm_start(&stages[9], &stages[8]), stages[8]);
    // The committed harness-0 tracker is stage 9's run at 2,800 iterations: its resolved
    // configuration is the stage-9 file's with `--max-iterations 2800`, and its plant
    // configuration applies the command rate limit (stages 0-7 predate it).
    let asset_dir = common::root().join("assets/trackers/ao29_h0");
    let mut asset = TrainConfig::load(&asset_dir.join("config.toml")).unwrap();
    assert_eq!(asset.runner.max_iterations, 2800);
    asset.runner.max_iterations = stages[8].runner.max_iterations;
    assert_eq!(asset, stages[8]);
    let plant = bodyhand_plant::PlantConfig::load(&asset_dir.join("plant.toml")).unwrap();
    assert!(plant.command_rate_limit);
}
