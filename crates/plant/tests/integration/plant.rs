//! The plant's command path and episode behaviour (design.md §9, §12).

use crate::common;

use bodyhand_motion::synth::Regime;
use bodyhand_plant::eval::{evaluate, replica_seed, Condition, EvalOptions};
use bodyhand_plant::{PlantEnv, ReferenceTracker};
use rand::{Rng, SeedableRng};
use std::sync::Arc;

#[test]
fn zero_bounds_reproduce_direct_composition_bit_for_bit() {
    let setup = common::setup();
    let r = common::reference(&setup, Regime::CloseBimanual, 6.0, 3);
    let mut model = (*setup.model).clone();
    model.layout = model.layout.zeroed();
    let (nb, nh) = (model.body_dof(), model.hand_dof());
    let joints = model.robot.body_joints.clone();
    let mut env = PlantEnv::new(Arc::new(model), r.clone());
    env.reset(r.clone(), 0, 11, true);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut a_body = vec![0.0; nb];
    for _ in 0..40 {
        // Large, random (even saturating) heads go through the merge and are ignored.
        let u: Vec<f32> = (0..nb + nh).map(|_| rng.gen_range(-20.0..20.0)).collect();
        let o = env.step(Some(&u));
        let t = env.t;
        ReferenceTracker::action(&joints, &r.q_ref[t], &mut a_body);
        let merged = env.controller.merged();
        for i in 0..nb {
            assert_eq!(merged[i].to_bits(), a_body[i].to_bits(), "body channel {i} at frame {t}");
        }
        for i in 0..nh {
            assert_eq!(merged[nb + i].to_bits(), r.q_hand[t][i].to_bits(), "hand channel {i} at frame {t}");
        }
        assert!(!o.terminated);
    }
}

#[test]
fn zero_heads_with_live_bounds_are_direct_composition_too() {
    // The untrained residual (zero-initialized projections) outputs u = 0.
    let setup = common::setup();
    let r = common::reference(&setup, Regime::Manipulation, 6.0, 4);
    let mut env = PlantEnv::new(setup.model.clone(), r.clone());
    env.reset(r.clone(), 0, 2, false);
    let u = vec![0.0f32; setup.model.residual_dim()];
    let mut a_body = vec![0.0; setup.model.body_dof()];
    for _ in 0..20 {
        env.step(Some(&u));
        let t = env.t;
        ReferenceTracker::action(&setup.model.robot.body_joints, &r.q_ref[t], &mut a_body);
        assert_eq!(&env.controller.merged()[..a_body.len()], &a_body[..]);
    }
}

#[test]
fn offline_commands_move_no_faster_than_the_profiles_rate_limit() {
    // Saturating random heads through the live bounds ask for jumps far past any group's
    // rate; what reaches the actuators is what the live safety filter would let through.
    let setup = common::setup();
    let r = common::reference(&setup, Regime::Locomotion, 6.0, 8);
    let run = |limited: bool| {
        let mut model = (*setup.model).clone();
        model.cfg.command_rate_limit = limited;
        let robot = model.robot.clone();
        let max_step = model.rate_limit.max_step().to_vec();
        let mut env = PlantEnv::new(Arc::new(model), r.clone());
        env.reset(r.clone(), 0, 3, false);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let joints: Vec<_> = robot.body_joints.iter().chain(&robot.hand_joints).cloned().collect();
        let ctrl = |env: &PlantEnv| joints.iter().map(|j| env.sim.ctrl()[j.actuator_id]).collect::<Vec<f64>>();
        // The first command starts from the pose the episode starts in.
        let placed: Vec<f64> = joints.iter().map(|j| env.sim.qpos()[j.qpos_adr]).collect();
        assert_eq!(ctrl(&env), placed);
        let (mut fastest, mut prev) = (0.0f64, placed);
        for _ in 0..30 {
            let u: Vec<f32> = (0..setup.model.residual_dim()).map(|_| if rng.gen_bool(0.5) { 20.0 } else { -20.0 }).collect();
            if env.step(Some(&u)).terminated {
                break;
            }
            let now = ctrl(&env);
            for i in 0..now.len() {
                fastest = fastest.max((now[i] - prev[i]).abs() / max_step[i]);
            }
            prev = now;
        }
        fastest
    };
    let limited = run(true);
    assert!(limited <= 1.0 + 1e-12, "a command moved {limited:.3} times its rate limit");
    // Without the limit the same heads move some joint about 1.5 steps' worth a tick.
    assert!(run(false) > 1.2, "the heads should ask for more than the limit allows");
}

#[test]
fn same_seed_same_episode_and_replicas_differ() {
    let setup = common::setup();
    let r = common::reference(&setup, Regime::LowActivity, 6.0, 5);
    let run = |seed: u64| {
        let mut env = PlantEnv::new(setup.model.clone(), r.clone());
        env.reset(r.clone(), 0, seed, true);
        for _ in 0..50 {
            env.step(None);
        }
        env.sim.qpos().to_vec()
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
    assert_ne!(replica_seed(1, 0, 0), replica_seed(1, 0, 1));
    assert_ne!(replica_seed(1, 0, 1), replica_seed(1, 1, 0));
}

#[test]
fn eval_pushes_kick_the_root_the_same_way_for_the_same_seed() {
    use bodyhand_plant::eval::{run_episode, Disturbance};
    use bodyhand_plant::pushes::Pushes;
    let setup = common::setup();
    let r = common::reference(&setup, Regime::LowActivity, 6.0, 5);
    let run = |seed: u64, pushes: Option<Pushes>| {
        let mut env = PlantEnv::new(setup.model.clone(), r.clone());
        let mut root = Vec::new();
        let (m, steps) =
            run_episode(&mut env, r.clone(), seed, Disturbance { randomize: false, pushes }, None, &mut [], &mut [], |e, _| {
                root.push(e.sim.qvel()[e.model.robot.root_dof_adr])
            });
        (m.to_aggregate().root_xy_m, steps, root)
    };
    let strong = Pushes { interval_s: [0.5, 0.5], lin_xy_m_s: 1.0, ..Pushes::default() };
    let calm = run(7, None);
    let pushed = run(7, Some(strong));
    assert_eq!(pushed, run(7, Some(strong)), "the same seed gives the same kicks");
    assert_ne!(pushed.2, run(8, Some(strong)).2, "another seed, other kicks");
    // The first kick lands after 0.5 s (25 control steps): identical until then.
    assert_eq!(calm.2[..25], pushed.2[..25]);
    let jump = (25..pushed.2.len().min(calm.2.len())).map(|t| (pushed.2[t] - calm.2[t]).abs()).fold(0.0, f64::max);
    assert!(jump > 0.05, "pushes move the root: largest root x-velocity difference {jump} m/s");
    assert_eq!(run(7, Some(Pushes { enabled: false, ..strong })), calm, "disabled pushes change nothing");
}

/// `eval --pushes` tallies every kick by its horizontal size and counts an early ending
/// against the latest kick when it came within the recovery window: the unharnessed
/// reference tracker, kicked hard on a walk, falls once, and the tally says after which kick.
#[test]
fn eval_tallies_kicks_and_the_ending_that_follows_one() {
    use bodyhand_plant::eval::{run_episode, Disturbance};
    use bodyhand_plant::pushes::{KickTally, Pushes, RECOVERY_WINDOW_S};
    assert_eq!([0.0, 0.19, 0.2, 0.45, 0.6, 0.71].map(KickTally::bin), [0, 0, 1, 2, 3, 3]);
    let setup = common::setup();
    let r = common::reference(&setup, Regime::Locomotion, 8.0, 6);
    let mut free = (*setup.model).clone();
    free.cfg.harness.strength = 0.0;
    let free = std::sync::Arc::new(free);
    let run = |model: &std::sync::Arc<bodyhand_plant::PlantModel>, pushes: Option<Pushes>| {
        let mut env = PlantEnv::new(model.clone(), r.clone());
        let mut seen = Vec::new();
        let mut frame = 0usize;
        let (m, steps) = run_episode(&mut env, r.clone(), 4, Disturbance { randomize: false, pushes }, None, &mut [], &mut [], |_, k| {
            if let Some(k) = k {
                seen.push((frame, k.linear[0].hypot(k.linear[1])));
            }
            frame += 1;
        });
        (m, steps, seen)
    };
    let strong = Pushes { interval_s: [0.4, 0.8], lin_xy_m_s: 0.6, ..Pushes::default() };
    for model in [&setup.model, &free] {
        let (m, steps, seen) = run(model, Some(strong));
        let mut expected = KickTally::default();
        for &(_, size) in &seen {
            expected.kick(size);
        }
        eprintln!("harness {}: {} steps, fell {}, kicks {:?}, tally {:?}", model.cfg.harness.strength, steps, m.fell, seen, m.kicks);
        eprintln!("harness {}: {steps} steps, fell {}, {} kicks, {:?}", model.cfg.harness.strength, m.fell, seen.len(), m.kicks);
        assert!(!seen.is_empty());
        assert_eq!(m.kicks.kicks, expected.kicks, "every kick counted in its size bin");
        let endings = m.kicks.followed_by_ending.iter().sum::<usize>() + m.kicks.endings_without_kick;
        assert_eq!(endings, m.fell as usize);
        if m.fell {
            // The observer's frame 0 is the reset, so a kick before step s shows at frame s + 1.
            let (at, size) = *seen.last().unwrap();
            let ago = (steps + 1 - at) as f64 * bodyhand_plant::reward::CONTROL_DT;
            let mut one = KickTally::default();
            one.ending((ago <= RECOVERY_WINDOW_S).then_some((ago, size)));
            assert_eq!(m.kicks.followed_by_ending, one.followed_by_ending, "ended {ago:.2} s after a {size:.2} m/s kick");
        }
    }
    let (held, _, seen) = run(&setup.model, Some(strong));
    assert!(!held.fell && seen.len() >= 8, "the harness holds it through {} kicks", seen.len());
    let (m, _, _) = run(&free, Some(strong));
    assert!(m.fell, "the unharnessed reference tracker falls under the kicks");
    let (calm, _, seen) = run(&setup.model, None);
    assert!(seen.is_empty());
    assert_eq!(calm.kicks, KickTally::default());
    // Unkicked, it falls on the walk all the same: an ending no kick came before.
    let (fall, _, _) = run(&free, None);
    assert!(fall.fell);
    assert_eq!(fall.kicks, KickTally { endings_without_kick: 1, ..KickTally::default() });
}

#[test]
fn harnessed_reference_tracker_completes_motions_and_harness_matters() {
    let setup = common::setup();
    let refs = vec![common::reference(&setup, Regime::Locomotion, 8.0, 6), common::reference(&setup, Regime::CloseBimanual, 8.0, 7)];
    let opt = EvalOptions { replicas: 2, seed: 3, randomize: true, pushes: None };
    let off = Condition::residual_off(&setup.model);
    let on = evaluate(&setup.model, &refs, &off, &opt, || {});
    eprintln!(
        "harness 1: success {:.2}, root xy {:.3} m, wrist dist {:.2} cm, inter-hand tips {:.2} cm",
        on.overall.success_rate,
        on.overall.root_xy_m,
        on.overall.wrist_dist_cm,
        on.overall.interhand_tips_cm.unwrap()
    );
    assert_eq!(on.overall.success_rate, 1.0);
    assert!(on.overall.raw_sat_pct.is_none(), "Residual Off has no saturation");
    // Direct composition is not perfect where the method says it fails (design.md §1).
    assert!(on.per_regime["close-bimanual"].interhand_tips_cm.unwrap() > 0.5);
    assert!(on.per_regime["close-bimanual"].wrist_dist_cm > 0.3);
    let mut weak = (*setup.model).clone();
    weak.cfg.harness.strength = 0.0;
    let free = evaluate(&weak, &refs[..1], &Condition::residual_off(&weak), &opt, || {});
    eprintln!("harness 0 (locomotion): success {:.2}", free.overall.success_rate);
    assert!(free.overall.success_rate < 1.0, "the reference tracker alone cannot walk");
    // Every early ending is counted under the test that ended it.
    let t = free.overall.terminations;
    assert!(free.overall.falls > 0);
    assert_eq!(t.root_height + t.distal_height + t.root_position, free.overall.falls, "{t:?}");
    assert_eq!(on.overall.terminations, Default::default());
}

/// The harness without its horizontal part holds the pelvis up and upright but leaves it
/// free to fall behind: on a walk the reference tracker's root strays many times further
/// from the reference's than under the full harness, which carries it along.
#[test]
fn a_harness_without_its_horizontal_part_holds_the_robot_up_but_not_along() {
    let setup = common::setup();
    let r = common::reference(&setup, Regime::Locomotion, 8.0, 6);
    let run = |strength: f64, horizontal: bool| {
        let mut m = (*setup.model).clone();
        m.cfg.harness.strength = strength;
        m.cfg.harness.horizontal = horizontal;
        let mut env = PlantEnv::new(std::sync::Arc::new(m), r.clone());
        env.reset(r.clone(), 0, 5, false);
        let (mut xy, mut z) = (0.0f64, 0.0f64);
        for _ in 0..150 {
            let out = env.step(None);
            let (g, q) = (&r.geometry[env.t], env.robot_geometry.root_pos);
            xy = xy.max(((q[0] - g.root_pos[0]).powi(2) + (q[1] - g.root_pos[1]).powi(2)).sqrt());
            z = z.max((q[2] - g.root_pos[2]).abs());
            if out.terminated {
                break;
            }
        }
        (xy, z)
    };
    let (full, vertical, none) = (run(1.0, true), run(1.0, false), run(0.0, true));
    eprintln!("largest root errors (xy, z) m: full {full:.3?}, vertical only {vertical:.3?}, none {none:.3?}");
    assert!(full.0 < 0.05, "the full harness carries the robot along: {full:?}");
    assert!(vertical.0 > 3.0 * full.0, "without the horizontal part the robot falls behind: {vertical:?} vs {full:?}");
    assert!(vertical.1 < 0.5 * none.1, "the vertical part still holds the pelvis up: {vertical:?} vs {none:?}");
}

#[test]
fn observations_are_finite_and_sized_by_their_layouts() {
    use bodyhand_plant::observation::{actor_layout, critic_layout, dim};
    let setup = common::setup();
    let r = common::reference(&setup, Regime::GateTransition, 12.0, 8);
    let mut env = PlantEnv::new(setup.model.clone(), r.clone());
    env.reset(r.clone(), 100, 9, true);
    let (nb, nh) = (setup.model.body_dof(), setup.model.hand_dof());
    let (mut a, mut c) =
        (vec![f32::NAN; dim(&actor_layout(nb, nh))], vec![f32::NAN; dim(&critic_layout(nb, nh, &setup.model.sites.fingers))]);
    for _ in 0..5 {
        env.step(None);
        env.write_actor_obs(&mut a);
        env.write_critic_obs(&mut c);
        assert!(a.iter().chain(&c).all(|x| x.is_finite()));
    }
    // The critic starts with the clean actor inputs.
    let names: Vec<_> = critic_layout(nb, nh, &setup.model.sites.fingers).iter().map(|s| s.name.clone()).collect();
    assert!(names.contains(&"hand_geometry".to_string()));
}

#[test]
fn fingertip_targets_carry_the_scaled_human_hand_on_the_calibrated_wrists() {
    use bodyhand_motion::canonical::FINGERTIPS;
    let setup = common::setup();
    let r = common::reference(&setup, Regime::CloseBimanual, 6.0, 21);
    let d = |a: [f64; 3], b: [f64; 3]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    // β as the thumb-distance reference applies it.
    let hk = r.human[0].hands[0].keypoints;
    let beta = r.human_thumb_dist[0][0][0] / d(hk[FINGERTIPS[0]], hk[FINGERTIPS[1]]);
    assert!(beta > 0.5 && beta < 2.0, "hand-size ratio {beta}");
    for k in [0, r.frames() / 2, r.frames() - 1] {
        let g = &r.geometry[k];
        for h in 0..2 {
            let kp = r.human[k].hands[h].keypoints;
            for (f, &i) in FINGERTIPS.iter().enumerate() {
                for a in 0..3 {
                    let want = g.wrist_pos[h][a] + beta * (kp[i][a] - kp[0][a]);
                    assert!((g.tip_targets[h][f][a] - want).abs() < 1e-9, "frame {k} hand {h} finger {f}");
                }
            }
        }
        // The targets differ from the raw human fingertips: they follow the calibrated wrists.
        assert!(d(g.tip_targets[0][1], r.human[k].hands[0].keypoints[FINGERTIPS[1]]) > 1e-3);
    }
}

/// The live reference builder, fed the windows the offline gate sees (clip ends
/// repeated), carries the clip cache's human frames, action gate and hand commands bit
/// for bit: the live loop's controller reads what evaluation's reads.
#[test]
fn live_reference_reproduces_the_clip_cache_bit_for_bit() {
    use bodyhand_plant::{LiveReference, ReferenceWindow};
    let setup = common::setup();
    let r = common::reference(&setup, Regime::CloseBimanual, 6.0, 3);
    let cal = common::calibration(&setup);
    let mut live = LiveReference::new(setup.model.robot.clone(), &cal, setup.hands_cfg.as_ref(), &setup.gate_cfg).unwrap();
    let last = r.frames() as isize - 1;
    let mut window = Vec::with_capacity(25);
    for t in 0..r.frames() {
        window.clear();
        window.extend((0..25).map(|k| r.human[(t as isize + k as isize - 15).clamp(0, last) as usize].clone()));
        live.update(&window);
        let f = live.frame(0);
        assert_eq!(f.human, &r.human[t], "frame {t}");
        assert_eq!(f.gate, r.gate[t], "gate at frame {t}");
        assert_eq!(f.q_hand, &r.q_hand[t][..], "hand command at frame {t}");
        // The ring's future frames are the window's.
        assert_eq!(live.frame(9).human, &window[24]);
    }
}

/// The live reference carries curation's foot-height alignment: by the end of a clip its
/// root-height shift is the one curation finds for the postures it solved, the shift
/// moves the commanded root and nothing else, and it never steps faster than its rate.
#[test]
fn live_reference_aligns_the_feet_to_the_floor_as_curation_does() {
    use bodyhand_curate::align::align;
    use bodyhand_curate::replay::Replay;
    use bodyhand_curate::CurateConfig;
    use bodyhand_plant::{LiveReference, ReferenceWindow};
    let setup = common::setup();
    let robot = &setup.model.robot;
    let r = common::reference(&setup, Regime::LowActivity, 6.0, 5);
    let cal = common::calibration(&setup);
    let mut live = LiveReference::new(robot.clone(), &cal, setup.hands_cfg.as_ref(), &setup.gate_cfg).unwrap();
    let mut plain = LiveReference::new(robot.clone(), &cal, setup.hands_cfg.as_ref(), &setup.gate_cfg).unwrap();
    plain.set_floor_alignment(None);
    let z = robot.root_qpos_adr + 2;
    let last = r.frames() as isize - 1;
    let (mut window, mut solved, mut shifts) = (Vec::with_capacity(25), Vec::new(), Vec::new());
    for t in 0..r.frames() {
        window.clear();
        window.extend((0..25).map(|k| r.human[(t as isize + k as isize - 15).clamp(0, last) as usize].clone()));
        live.update(&window);
        plain.update(&window);
        let (a, b) = (live.frame(0), plain.frame(0));
        let s = live.floor_shift();
        assert!((a.q_ref[z] - b.q_ref[z] - s).abs() < 1e-12, "frame {t}: the root carries the shift");
        assert!(a.q_ref.iter().zip(b.q_ref).enumerate().all(|(i, (x, y))| i == z || x == y), "frame {t}: only the root height");
        assert!((a.geometry.wrist_pos[0][2] - b.geometry.wrist_pos[0][2] - s).abs() < 1e-12);
        assert_eq!(a.geometry.wrist_pos[0][0], b.geometry.wrist_pos[0][0]);
        solved.push(b.q_ref.to_vec());
        shifts.push(s);
    }
    let cfg = CurateConfig::default();
    let mut replay = Replay::new(robot, &cfg.robot).unwrap();
    let (d, offline) = align(&replay.foot_trace(&solved), 50.0, &cfg.align);
    assert!(!d.rejected(), "{d:#?}");
    let end = *shifts.last().unwrap();
    assert!((end - offline).abs() < 1e-3, "live shift {:.2} mm, curation's {:.2} mm", end * 1e3, offline * 1e3);
    assert!(shifts.windows(2).all(|w| (w[1] - w[0]).abs() <= 0.02 * 0.02 + 1e-12), "bounded rate");
    assert!(offline.abs() > 1e-3, "the clip needs a shift ({:.2} mm): the test would pass unaligned", offline * 1e3);
}

/// The live reference's body posture, solved tick by tick at 50 Hz from the window's
/// newest frame, is the posture the clip cache holds (the whole clip retargeted at its
/// own rate, then resampled): the live tracker is commanded what it was trained and
/// evaluated on. The IK differs (rate, warm start, smoothness weight), so the two agree
/// to a tolerance, not bit for bit.
#[test]
fn live_body_reference_follows_the_clip_cache() {
    use bodyhand_plant::{LiveReference, ReferenceWindow};
    let setup = common::setup();
    let robot = &setup.model.robot;
    let cal = common::calibration(&setup);
    let (r, subject_height) = common::reference_and_height(&setup, Regime::GateTransition, 12.0, 11);
    let mut live = LiveReference::new(robot.clone(), &cal, setup.hands_cfg.as_ref(), &setup.gate_cfg).unwrap();
    live.set_subject_height(subject_height);
    // The clip cache here is uncurated (no foot-height shift), so neither side aligns.
    live.set_floor_alignment(None);
    let a = robot.root_qpos_adr;
    let last = r.frames() as isize - 1;
    let (mut window, mut root_err, mut joint_err, mut worst) = (Vec::with_capacity(25), 0.0f64, Vec::new(), 0.0f64);
    for t in 0..r.frames() {
        window.clear();
        window.extend((0..25).map(|k| r.human[(t as isize + k as isize - 15).clamp(0, last) as usize].clone()));
        live.update(&window);
        let (q, c) = (live.frame(0).q_ref, &r.q_ref[t]);
        root_err = root_err.max((0..3).map(|k| (q[a + k] - c[a + k]).powi(2)).sum::<f64>().sqrt());
        let d: Vec<f64> = (a + 7..c.len()).map(|i| (q[i] - c[i]).abs()).collect();
        worst = worst.max(d.iter().copied().fold(0.0, f64::max));
        joint_err.push(d.iter().sum::<f64>() / d.len() as f64);
    }
    let mean = joint_err.iter().sum::<f64>() / joint_err.len() as f64;
    eprintln!("root {:.2} mm, joints mean {:.4} rad, worst {:.3} rad", root_err * 1e3, mean, worst);
    assert!(root_err < 5e-3, "root {:.2} mm off the cache", root_err * 1e3);
    assert!(mean < 0.01, "joints {mean:.4} rad off the cache on average");
    assert!(worst < 0.3, "a joint {worst:.3} rad off the cache");
    // It is not the cache replayed: the live solve is its own.
    assert!(mean > 0.0);
}
