//! Robots other than ao29 through the plant, with no code change: a robot with
//! three-finger hands and 14 body DoF and the hand-less `mini` (12 body DoF), both MJCFs
//! written by the tests, profiles drafted by `robot init`'s library, calibrated from the
//! robot's own T-pose seen as a stretched human, and run motions of their own
//! bodies seen the same way (as the retarget crate's `mini` test). Each runs plant episodes (Residual Off and a trained residual);
//! the three-finger robot's declared hand couplings are simulated and it trains a
//! residual for two iterations; the hand-less robot's
//! fingertip metrics are N/A (null in the JSON, "n/a" in the table), never a 0.

use crate::common;
use bodyhand_calibrate::{calibrate, Mode, PairSet, PosePair, RobotPose};
use bodyhand_learn::{Runner, TrainConfig};
use bodyhand_motion::synth::{synthesize_clip, Regime};
use bodyhand_plant::eval::{evaluate, geometry_table, run_episode, Condition, Disturbance, EvalOptions};
use bodyhand_plant::observation::{actor_layout, critic_layout, dim};
use bodyhand_plant::vec_env::PlantVecEnv;
use bodyhand_plant::{load_setup, GateOverrides, PlantEnv, PlantReference, PlantSetup};
use bodyhand_policy::inference::DeployedActor;
use bodyhand_retarget::{IkConfig, Retargeter};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

#[path = "../../../hands/tests/integration/three_finger_robot.rs"]
mod three_finger_robot;

/// The profile `robot init` drafts for `mjcf` (and its hand config), written next to it.
fn drafted(mjcf: &Path) -> PathBuf {
    let out = mjcf.with_file_name("drafted.toml");
    let draft = bodyhand_robot::draft::draft_profile(mjcf, &out).unwrap();
    std::fs::write(&out, &draft.profile_toml).unwrap();
    if let Some(h) = &draft.hands_toml {
        std::fs::write(out.with_file_name("drafted_hands.toml"), h).unwrap();
    }
    out
}

fn setup(profile: &Path) -> PlantSetup {
    let r = common::root();
    load_setup(profile, Some(&r.join("configs/plant.toml")), Some(&r.join("configs/gate.toml"))).unwrap()
}

fn pose(root_z: f64, joints: &[(&str, f64)]) -> RobotPose {
    RobotPose {
        root_pos: [0.0, 0.0, root_z],
        root_quat: [1.0, 0.0, 0.0, 0.0],
        joints: joints.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
    }
}

/// Calibration pairs of the `mini` body (both test robots have it): the robot's
/// poses, and as the human the same poses stretched.
fn pairs(robot: &bodyhand_robot::Robot) -> PairSet {
    let poses = [
        pose(0.62, &[("lshoulder_roll", 1.5), ("rshoulder_roll", -1.5)]),
        pose(0.62, &[("lshoulder_roll", 0.7), ("rshoulder_roll", -0.7)]),
        pose(0.62, &[("lshoulder", -1.5), ("rshoulder", -1.5)]),
        pose(0.62, &[("lshoulder", -2.9), ("rshoulder", -2.9)]),
        pose(0.45, &[("lhip", -1.2), ("rhip", -1.2), ("lknee", 2.0), ("rknee", 2.0), ("lshoulder", -1.0), ("rshoulder", -0.5)]),
        pose(
            0.62,
            &[
                ("lshoulder", -1.2),
                ("rshoulder", -1.2),
                ("lelbow", -1.0),
                ("relbow", -1.0),
                ("lshoulder_roll", 0.3),
                ("rshoulder_roll", -0.3),
            ],
        ),
        pose(0.62, &[("lshoulder_roll", 2.0), ("lshoulder", -0.5), ("relbow", -1.5)]),
    ];
    PairSet {
        robot: robot.name.clone(),
        subject_height: 1.7,
        poses: poses
            .iter()
            .zip(["t-pose", "a-pose", "forward", "up", "squat", "together", "reach"])
            .map(|(p, name)| PosePair {
                name: name.to_string(),
                human: p.forward(robot).unwrap().as_stretched_human(robot, STRETCH, HEIGHT_RATIO),
                robot: p.clone(),
            })
            .collect(),
    }
}

/// The stretched human of the calibration pairs.
const STRETCH: [f64; 3] = [1.3, 1.2, 1.25];
const HEIGHT_RATIO: f64 = 0.55;

/// Plant references of 3 s motions of the robot's own body seen as the stretched human
/// (so the calibration fits them), each with the hands of a synthesized human clip of
/// `regime` placed at the stretched wrists.
fn references(setup: &PlantSetup, clips: &[(Regime, u64)]) -> Vec<Arc<PlantReference>> {
    use bodyhand_motion::canonical::{body_joint_index, HumanClip};
    let robot = &setup.model.robot;
    // Scalar: the drafted head effector sits on the rigid torso (the robots have no
    // neck), which leaves its triaxial fit rank-deficient.
    let cal = calibrate(robot, &pairs(robot), Mode::Scalar, Path::new("pairs")).unwrap();
    let rt = Retargeter::new(robot, &cal, IkConfig::default()).unwrap();
    let mapping = bodyhand_motion::rig::RigMapping::load(&common::root().join("assets/rigs/soma.toml")).unwrap();
    let wrists = [body_joint_index("l_wrist").unwrap(), body_joint_index("r_wrist").unwrap()];
    clips
        .iter()
        .map(|&(regime, seed)| {
            let bvh = synthesize_clip(regime, 6.0, seed).unwrap().to_bvh().unwrap();
            let synth = bodyhand_motion::rig::to_canonical(&bvh, &mapping, "synth").unwrap();
            let frames = (0..=150)
                .map(|k| {
                    let s = k as f64 / 150.0;
                    let p = pose(
                        0.62,
                        &[
                            ("lshoulder", -1.4 * s),
                            ("lelbow", -0.8 * s),
                            ("rshoulder_roll", -1.2 * s),
                            ("lhip", -0.3 * s),
                            ("lknee", 0.5 * s),
                        ],
                    );
                    let mut f = p.forward(robot).unwrap().as_stretched_human(robot, STRETCH, HEIGHT_RATIO);
                    let src = &synth.frames[(k * synth.frames.len() / 151).min(synth.frames.len() - 1)];
                    for h in 0..2 {
                        let (at, from) = (f.body_pos[wrists[h]], src.hands[h].keypoints[0]);
                        f.hands[h] = src.hands[h];
                        for kp in &mut f.hands[h].keypoints {
                            *kp = std::array::from_fn(|a| kp[a] - from[a] + at[a]);
                        }
                    }
                    f
                })
                .collect();
            let human = HumanClip {
                name: format!("{}-{seed}", regime.name()),
                fps: 50.0,
                frames,
                subject_height: 1.7,
                source: "test".into(),
                mapping: "test".into(),
                regime: Some(regime.name().to_string()),
                flags: Default::default(),
                mirror_of: None,
            };
            let clip = rt.retarget(&mut rt.solver(), &human);
            Arc::new(PlantReference::build(robot, &setup.model.sites, setup.hands_cfg.as_ref(), &setup.gate_cfg, &clip).unwrap())
        })
        .collect()
}

/// One Residual Off episode with the observations written each step: every value finite
/// and the layouts' sizes.
fn episode(setup: &PlantSetup, reference: &Arc<PlantReference>) -> bodyhand_plant::EpisodeMetrics {
    let model = &setup.model;
    let (nb, nh) = (model.body_dof(), model.hand_dof());
    let mut env = PlantEnv::new(model.clone(), reference.clone());
    let (mut a, mut c) = (vec![f32::NAN; dim(&actor_layout(nb, nh))], vec![f32::NAN; dim(&critic_layout(nb, nh, &model.sites.fingers))]);
    for _ in 0..5 {
        env.step(None);
        env.write_actor_obs(&mut a);
        env.write_critic_obs(&mut c);
        assert!(a.iter().chain(&c).all(|x| x.is_finite()));
    }
    let (mut obs, mut u) = (vec![0f32; a.len()], vec![0f32; model.residual_dim()]);
    let (m, steps) =
        run_episode(&mut env, reference.clone(), 7, Disturbance { randomize: true, pushes: None }, None, &mut obs, &mut u, |_, _| {});
    eprintln!("{}: {steps} steps, {m:?}", model.robot.name);
    assert!(steps > 10 && m.frames == steps, "{steps} steps, {m:?}");
    for x in [m.root_xy_m, m.root_ori_deg, m.wrist_dist_cm, m.wrist_rot_deg, m.mpjpe_global_mm, m.body_pos_err_per_height] {
        assert!(x.is_finite(), "{m:?}");
    }
    m
}

/// A tiny residual config (configs/residual.toml's, made small) training `profile`, with
/// its output heads sized from the profile as `bodyhand train` sizes them.
fn tiny_config(profile: &Path) -> TrainConfig {
    let mut cfg = TrainConfig::load(&common::root().join("configs/residual.toml")).unwrap();
    cfg.task.params.insert("robot".into(), toml::Value::String(profile.display().to_string()));
    cfg.task.num_envs = 2;
    cfg.runner.num_steps_per_env = 8;
    cfg.runner.max_iterations = 2;
    cfg.runner.save_interval = 1000;
    cfg.policy.actor_hidden_dims = vec![16];
    cfg.policy.critic_hidden_dims = vec![16];
    cfg.policy.zero_init_actor_output = false;
    for h in &mut cfg.policy.actor_heads {
        h.hidden_dims = vec![8];
    }
    bodyhand_plant::training::fit_policy_heads(&mut cfg).unwrap();
    cfg
}

/// Trains two iterations on `refs` and returns the exported actor.
fn train_two_iterations(setup: &PlantSetup, refs: &[Arc<PlantReference>], cfg: TrainConfig, out: &Path) -> DeployedActor {
    let env = PlantVecEnv::new(setup.model.clone(), refs.to_vec(), cfg.task.num_envs, GateOverrides::default());
    let mut runner = Runner::with_env(cfg, Box::new(env)).unwrap();
    runner.train(out, &AtomicBool::new(false), None).unwrap();
    assert_eq!(runner.log.len(), 2);
    assert!(runner.log.iter().all(|l| l.env.get("reward_total").is_some_and(|v| v.is_finite())), "{:?}", runner.log);
    DeployedActor::load(&out.join("policy.onnx")).unwrap()
}

fn opts() -> EvalOptions {
    EvalOptions { replicas: 1, seed: 3, randomize: true, pushes: None }
}

#[test]
fn three_finger_robot_with_14_body_dof_runs_the_plant_and_trains_a_residual() {
    let dir = tempfile::tempdir().unwrap();
    three_finger_robot::write_robot(dir.path());
    let profile = drafted(&dir.path().join("three.xml"));
    let setup = setup(&profile);
    let model = &setup.model;
    assert_eq!((model.body_dof(), model.hand_dof()), (14, 12));
    let fingers = model.sites.fingers;
    assert_eq!(fingers.shared().collect::<Vec<_>>(), [0, 1, 2], "thumb, index, middle");
    assert_eq!(fingers.thumb_pairs().count(), 4);
    // hand geometry: inter-wrist 18, three inter-hand and four thumb pairs, robot and reference
    let hand_geometry = critic_layout(14, 12, &fingers).into_iter().find(|s| s.name == "hand_geometry").unwrap();
    assert_eq!(hand_geometry.len, 18 + 2 * 3 + 2 * 4);

    let refs = references(&setup, &[(Regime::CloseBimanual, 5), (Regime::Manipulation, 6)]);
    assert!(refs[0].q_hand.iter().all(|q| q.len() == 12));
    let m = episode(&setup, &refs[0]);
    let (tips, thumb) = (m.interhand_tips_cm.unwrap(), m.thumb_tips_cm.unwrap());
    assert!(tips.is_finite() && tips > 0.0 && thumb.is_finite() && thumb > 0.0, "{m:?}");

    // The fingertip reward terms exist for the fingers it has.
    let mut env = PlantEnv::new(model.clone(), refs[0].clone());
    env.step(None);
    assert!(env.terms.thumb_tips > 0.0 && env.terms.interhand_tips >= 0.0, "{:?}", env.terms);

    // The hand config's declared couplings (the drafted config couples the index DIPs,
    // which no MJCF equality ties) are simulated: the passive joints follow their sources,
    // which they do not without them.
    let hands_cfg = setup.hands_cfg.as_ref().unwrap();
    assert!(!hands_cfg.couplings.is_empty() && !model.couplings.is_empty());
    let coupling_error = |model: Arc<bodyhand_plant::PlantModel>| {
        use bodyhand_robot::mj::MjtObjBase;
        let m = &model.robot.model;
        let adr = |n: &str| m.jnt_qposadr()[m.name_to_id(MjtObjBase::mjOBJ_JOINT, n).unwrap()] as usize;
        let mut env = PlantEnv::new(model.clone(), refs[0].clone());
        let mut worst = 0.0f64;
        for _ in 0..60 {
            env.step(None);
            let q = env.sim.qpos();
            for c in &hands_cfg.couplings {
                worst = worst.max((q[adr(&c.joint)] - c.offset - c.ratio * q[adr(&c.source)]).abs());
            }
        }
        worst
    };
    let coupled = coupling_error(model.clone());
    let mut free = (**model).clone();
    free.couplings = bodyhand_plant::control::HandCouplings::default();
    let uncoupled = coupling_error(Arc::new(free));
    eprintln!("coupling error over 60 steps: simulated {coupled:.4} rad, not simulated {uncoupled:.4} rad");
    assert!(coupled < 0.1 && uncoupled > 5.0 * coupled, "simulated {coupled}, not simulated {uncoupled}");

    // Two residual iterations with heads of the profile's sizes; the exported actor
    // drives the plant through eval's learned-condition path.
    let cfg = tiny_config(&profile);
    assert_eq!(cfg.policy.actor_heads.iter().map(|h| h.size).collect::<Vec<_>>(), [14, 12]);
    let actor = train_two_iterations(&setup, &refs, cfg, &dir.path().join("run"));
    assert_eq!((actor.obs_dim, actor.action_dim), (dim(&actor_layout(14, 12)), 26));
    let full = Condition { name: "full".into(), layout: model.layout.clone(), overrides: GateOverrides::default(), policy: Some(&actor) };
    let report = evaluate(model, &refs, &full, &opts(), || {});
    assert_eq!(report.episodes, 2);
    assert!(report.overall.raw_sat_pct.is_some() && report.overall.interhand_tips_cm.is_some());
}

#[test]
fn handless_robot_runs_the_plant_with_hand_metrics_not_applicable() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(common::root().join("crates/robot/tests/mini.xml"), dir.path().join("mini.xml")).unwrap();
    let profile = drafted(&dir.path().join("mini.xml"));
    let setup = setup(&profile);
    let model = &setup.model;
    assert!(setup.hands_cfg.is_none() && model.robot.hands.is_empty());
    assert_eq!((model.body_dof(), model.hand_dof()), (12, 0));
    assert!(model.sites.fingers.is_empty());

    let refs = references(&setup, &[(Regime::Locomotion, 9)]);
    let m = episode(&setup, &refs[0]);
    assert_eq!((m.interhand_tips_cm, m.thumb_tips_cm), (None, None));
    let mut env = PlantEnv::new(model.clone(), refs[0].clone());
    env.step(None);
    assert_eq!((env.terms.thumb_tips, env.terms.interhand_tips), (0.0, 0.0), "no fingertip term without fingers");

    let report = evaluate(model, &refs, &Condition::residual_off(model), &opts(), || {});
    let json = serde_json::to_value(&report.overall).unwrap();
    assert!(json["interhand_tips_cm"].is_null() && json["thumb_tips_cm"].is_null(), "{json}");
    assert!(json["wrist_dist_cm"].as_f64().unwrap().is_finite());
    let row = geometry_table(std::slice::from_ref(&report), None);
    assert!(row.contains("| n/a | n/a |"), "{row}");

    // A residual for the body alone: the hand head is dropped.
    let cfg = tiny_config(&profile);
    assert_eq!(cfg.policy.actor_heads.iter().map(|h| h.size).collect::<Vec<_>>(), [12]);
    let actor = train_two_iterations(&setup, &refs, cfg, &dir.path().join("run"));
    assert_eq!(actor.action_dim, 12);
}
