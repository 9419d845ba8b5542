//! The residual policy's structure and ablation variants (design.md §11, §12.2).

use crate::common;

use bodyhand_learn::actor_critic::ActorCritic;
use bodyhand_learn::{Runner, TrainConfig};
use bodyhand_motion::synth::Regime;
use bodyhand_plant::observation::{actor_layout, critic_layout, dim};
use bodyhand_plant::training::{parse_task, ConstantGates, Variant};
use bodyhand_plant::vec_env::PlantVecEnv;
use bodyhand_plant::{GateOverrides, PlantEnv, ReferenceTracker};
use bodyhand_policy::inference::DeployedActor;

/// ao29's command sizes: 29 body and 32 hand joints.
const BODY_DOF: usize = 29;
const HAND_DOF: usize = 32;
const RESIDUAL_DIM: usize = BODY_DOF + HAND_DOF;
use burn::tensor::{DType, Device};
use rand::SeedableRng;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

fn config(name: &str) -> TrainConfig {
    TrainConfig::load(&common::root().join("configs").join(name)).unwrap()
}

fn actor_params(cfg: &TrainConfig) -> usize {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    ActorCritic::new(
        dim(&actor_layout(BODY_DOF, HAND_DOF)),
        dim(&critic_layout(BODY_DOF, HAND_DOF, &bodyhand_plant::geometry::FingerSet { has: [[true; 5]; 2] })),
        RESIDUAL_DIM,
        &cfg.policy,
        &mut rng,
        &Device::flex(),
        DType::F32,
    )
    .actor_parameter_count()
}

/// The ablation set, on the harnessed reference tracker (configs/) and on the learned
/// tracker with the harness off (configs/learned_tracker/): each differs from its Full
/// only in its variant; the learned set trains on the committed tracker, harness 0, a
/// five-regime corpus.
#[test]
fn ablation_configs_differ_from_full_only_in_their_variant() {
    for dir in ["", "learned_tracker/"] {
        ablation_set_differs_only_in_variant(dir);
    }
    let full = config("learned_tracker/residual.toml");
    let task = parse_task(&full.task).unwrap();
    assert_eq!(task.tracker, "assets/trackers/ao29_h0/policy.onnx");
    assert!(common::root().join(&task.tracker).is_file());
    let plant = bodyhand_plant::PlantConfig::load(&common::root().join(task.plant_config.as_ref().unwrap())).unwrap();
    assert_eq!(plant.harness.strength, 0.0);
    assert_eq!(full.algorithm, config("residual.toml").algorithm, "the same optimization as the harnessed set");
    let reference = config("learned_tracker/residual_reference_harnessed.toml");
    let rt = parse_task(&reference.task).unwrap();
    assert_eq!((rt.tracker.as_str(), rt.corpus.clone()), ("reference", task.corpus.clone()));
    assert_eq!(reference.runner, full.runner, "the comparison row: same budget and seed");
    // A single-head variant over a two-head policy would be a mislabelled Full.
    let mut mislabelled = full.clone();
    mislabelled.task.params.insert("variant".into(), toml::Value::String("single-head".into()));
    let err = bodyhand_plant::training::fit_policy_heads(&mut mislabelled).unwrap_err();
    let why = std::error::Error::source(&err).map(|s| s.to_string()).unwrap_or_default();
    assert!(why.contains("exactly one"), "{err}: {why}");
}

fn ablation_set_differs_only_in_variant(dir: &str) {
    let full = config(&format!("{dir}residual.toml"));
    let two = actor_params(&full);
    for (file, variant) in [
        ("residual_const_reward_gate.toml", Variant::ConstRewardGate),
        ("residual_const_action_gate.toml", Variant::ConstActionGate),
        ("residual_single_head.toml", Variant::SingleHead),
        ("residual_upper_body_only.toml", Variant::UpperBodyOnly),
    ] {
        let file = format!("{dir}{file}");
        let c = config(&file);
        let (mut a, mut b) = (parse_task(&c.task).unwrap(), parse_task(&full.task).unwrap());
        assert_eq!(a.variant, variant, "{file}");
        (a.variant, b.variant) = (Variant::Full, Variant::Full);
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "{file}: the same task but for the variant");
        assert_eq!(c.algorithm, full.algorithm, "{file}: same optimization");
        assert_eq!(c.runner, full.runner, "{file}: same budget and seeds");
        assert_eq!(c.task.num_envs, full.task.num_envs);
        if variant == Variant::SingleHead {
            let one = actor_params(&c);
            let rel = (one as f64 - two as f64).abs() / two as f64;
            eprintln!("actor parameters: two heads {two}, single head {one} ({:.3}%)", 100.0 * rel);
            assert!(rel < 0.005);
            assert_eq!(c.policy.actor_heads.len(), 1);
        } else {
            assert_eq!(c.policy, full.policy, "{file}");
        }
    }
    assert_eq!(full.policy.actor_heads.iter().map(|h| h.size).collect::<Vec<_>>(), vec![BODY_DOF, HAND_DOF]);
}

#[test]
fn untrained_policy_is_exactly_direct_composition_and_constant_gates_are_corpus_means() {
    let setup = common::setup();
    let refs = vec![common::reference(&setup, Regime::CloseBimanual, 6.0, 21), common::reference(&setup, Regime::Locomotion, 6.0, 22)];
    // Constant gates: frame means over the corpus.
    let g = ConstantGates::of(&refs);
    let n: usize = refs.iter().map(|r| r.frames()).sum();
    let mean_m: f64 = refs.iter().flat_map(|r| r.gate.iter().map(|x| x.manip)).sum::<f64>() / n as f64;
    let mean_tips: f64 = refs.iter().flat_map(|r| r.reward_gates.iter().map(|x| x.interhand_tips)).sum::<f64>() / n as f64;
    assert_eq!(g.frames, n);
    assert!((g.action_manip - mean_m).abs() < 1e-12 && (g.interhand_tips - mean_tips).abs() < 1e-12);
    let ov = g.overrides(Variant::ConstActionGate);
    let mut env = PlantEnv::new(setup.model.clone(), refs[0].clone());
    env.set_overrides(ov);
    env.reset(refs[0].clone(), 5, 1, false);
    assert_eq!(env.controller.gate().manip, g.action_manip);
    assert_eq!(env.controller.gate().loco, g.action_loco);
    assert_eq!(g.overrides(Variant::Full), GateOverrides::default());

    // An untrained two-head policy, exported and deployed, outputs exactly zero heads, so
    // the merged commands are the generators' commands under live bounds.
    let mut cfg = config("residual.toml");
    cfg.task.num_envs = 4;
    cfg.runner.num_steps_per_env = 4;
    cfg.runner.max_iterations = 0;
    let venv = PlantVecEnv::new(setup.model.clone(), refs.clone(), 4, GateOverrides::default());
    let mut runner = Runner::with_env(cfg, Box::new(venv)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    runner.train(dir.path(), &AtomicBool::new(false), None).unwrap();
    let actor = DeployedActor::load(&dir.path().join("policy.onnx")).unwrap();
    let mut scratch = actor.scratch();
    let mut obs = vec![0f32; actor.obs_dim];
    let mut u = vec![1f32; RESIDUAL_DIM];
    env.set_overrides(GateOverrides::default());
    env.reset(refs[0].clone(), 0, 4, true);
    for _ in 0..30 {
        env.write_actor_obs(&mut obs);
        actor.forward(&obs, &mut scratch, &mut u);
        assert!(u.iter().all(|x| *x == 0.0), "zero-initialized heads give u = 0");
        env.step(Some(&u));
        let t = env.t;
        let mut a_body = vec![0.0; BODY_DOF];
        ReferenceTracker::action(&setup.model.robot.body_joints, &refs[0].q_ref[t], &mut a_body);
        assert_eq!(&env.controller.merged()[..BODY_DOF], &a_body[..]);
        assert_eq!(&env.controller.merged()[BODY_DOF..], &refs[0].q_hand[t][..]);
    }
    let _ = Arc::strong_count(&refs[0]);
}

/// A residual run interrupted after two iterations and resumed from its checkpoint ends
/// where the uninterrupted run ends: every environment's episode (physics, controller,
/// curriculum counters, RNG streams) is in the checkpoint, not only the learner.
#[test]
fn resumed_residual_training_continues_bit_for_bit() {
    let setup = common::setup();
    let refs = vec![common::reference(&setup, Regime::CloseBimanual, 6.0, 31), common::reference(&setup, Regime::Manipulation, 6.0, 32)];
    let mut cfg = config("residual.toml");
    cfg.task.num_envs = 3;
    cfg.runner.num_steps_per_env = 8;
    cfg.runner.max_iterations = 4;
    cfg.runner.save_interval = 1000;
    cfg.policy.actor_hidden_dims = vec![32];
    cfg.policy.critic_hidden_dims = vec![32];
    for h in &mut cfg.policy.actor_heads {
        h.hidden_dims = vec![16];
    }
    let env = |c: &TrainConfig| -> Box<dyn bodyhand_policy::Env> {
        Box::new(PlantVecEnv::new(setup.model.clone(), refs.clone(), c.task.num_envs, GateOverrides::default()))
    };
    let dir = tempfile::tempdir().unwrap();
    let stop = AtomicBool::new(false);
    let mut whole = Runner::with_env(cfg.clone(), env(&cfg)).unwrap();
    whole.train(&dir.path().join("whole"), &stop, None).unwrap();

    // Stopped after two of its four iterations (the curriculum reads the progress through
    // max_iterations, so the first part runs under the same config).
    let part = dir.path().join("part");
    std::fs::create_dir_all(&part).unwrap();
    let mut first = Runner::with_env(cfg.clone(), env(&cfg)).unwrap();
    first.iterate();
    first.iterate();
    first.save(&part).unwrap();
    drop(first);
    let mut resumed = Runner::resume_with(&part, Some(cfg.clone()), |c| Ok(env(c))).unwrap();
    resumed.train(&part, &stop, None).unwrap();

    let (a, b) = (whole.flat_parameters(), resumed.flat_parameters());
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "parameters differ after resume");
    for (x, y) in whole.log.iter().zip(&resumed.log) {
        assert_eq!(x.mean_return.to_bits(), y.mean_return.to_bits(), "iteration {}", x.iteration);
        assert_eq!(
            x.env.get("reward_total").map(|v| v.to_bits()),
            y.env.get("reward_total").map(|v| v.to_bits()),
            "iteration {}",
            x.iteration
        );
    }
}

/// The residual task's `tracker` key: the bundled configs train on the reference tracker;
/// a learned tracker named there is the frozen a^B the untrained residual passes through.
#[test]
fn residual_task_trains_on_the_tracker_its_config_names() {
    use bodyhand_plant::training::with_task_tracker;
    let setup = common::setup();
    let mut task = parse_task(&config("residual.toml").task).unwrap();
    assert_eq!(task.tracker, "reference");
    assert_eq!(with_task_tracker(&setup, &task).unwrap().tracker.info().source, None);
    let onnx = common::root().join("crates/plant/tests/data/tracker_ao29.onnx");
    task.tracker = onnx.display().to_string();
    let model = Arc::new(with_task_tracker(&setup, &task).unwrap());
    assert_eq!(model.tracker.info().source.as_deref(), Some(onnx.as_path()));
    let r = common::reference(&setup, Regime::Manipulation, 6.0, 41);
    let mut env = PlantEnv::new(model, r.clone());
    env.reset(r.clone(), 0, 2, false);
    let mut max_off_reference: f64 = 0.0;
    for _ in 0..20 {
        env.step(Some(&[0f32; RESIDUAL_DIM]));
        let mut a_ref = vec![0.0; BODY_DOF];
        ReferenceTracker::action(&setup.model.robot.body_joints, &r.q_ref[env.t], &mut a_ref);
        let merged = &env.controller.merged()[..BODY_DOF];
        max_off_reference = merged.iter().zip(&a_ref).map(|(m, a)| (m - a).abs()).fold(max_off_reference, f64::max);
    }
    assert!(max_off_reference > 1e-4, "the learned tracker's action, not the reference posture: {max_off_reference}");
    task.tracker = "no/such/tracker.onnx".into();
    let err = with_task_tracker(&setup, &task).err().expect("a missing tracker file is an error").to_string();
    assert!(err.contains("no/such/tracker.onnx"), "{err}");
}
