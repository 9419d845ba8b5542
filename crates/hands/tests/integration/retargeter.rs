//! Behaviour of the DexPilot retargeter on synthetic human hands.

use crate::common;

use bodyhand_hands::*;
use bodyhand_motion::canonical::HandFrame;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn retargeter(hand: usize) -> HandRetargeter {
    HandRetargeter::new(&common::robot(), hand, &common::config()).unwrap()
}

fn within_limits(r: &HandRetargeter) -> bool {
    let k = r.kinematics();
    r.output().iter().enumerate().all(|(i, &q)| q.is_finite() && q >= k.lower()[i] && q <= k.upper()[i])
}

#[test]
fn outputs_never_leave_the_joint_ranges() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for hand in 0..2 {
        let mut r = retargeter(hand);
        let model = HumanHandModel::adult(hand == 1, 1.0);
        // Pinch sequences, then poses far outside what any joint range allows.
        for pair in (PinchSequence { seed: 5, cycles: 1, noise_m: 0.002 }).frames() {
            r.step(&pair[hand]);
            assert!(within_limits(&r), "{:?}", r.output());
        }
        for _ in 0..300 {
            let mut pose = HumanHandPose::open();
            for k in 0..4 {
                pose.thumb[k] = rng.gen_range(-3.0..3.0);
                for f in 0..4 {
                    pose.fingers[f][k] = rng.gen_range(-3.0..3.0);
                }
            }
            r.step(&model.frame(&pose, [0.0; 3], &IDENTITY));
            assert!(within_limits(&r), "{:?}", r.output());
        }
    }
}

#[test]
fn the_cost_never_increases_within_a_solve() {
    for hand in 0..2 {
        let mut r = retargeter(hand);
        let mut solves = 0;
        for pair in (PinchSequence { seed: 9, cycles: 1, noise_m: 0.001 }).frames() {
            let (report, stats) = r.step_with_stats(&pair[hand]);
            let stats = stats.expect("valid keypoints are solved");
            let trace = stats.cost_trace();
            for w in trace.windows(2) {
                assert!(w[1] <= w[0], "cost rose from {} to {} in a solve", w[0], w[1]);
            }
            assert!(report.final_cost <= report.initial_cost);
            solves += 1;
        }
        assert!(solves > 100);
    }
}

#[test]
fn analytic_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for hand in 0..2 {
        let mut r = retargeter(hand);
        let frames = (PinchSequence { seed: 4, cycles: 1, noise_m: 0.0 }).frames();
        // Frames with close pairs (large weights) and open hands alike.
        for (t, pair) in frames.iter().enumerate() {
            r.step(&pair[hand]);
            if t % 23 != 0 {
                continue;
            }
            let kin = r.kinematics();
            let obj = r.objective();
            let n = kin.ndof();
            let q: Vec<f64> = (0..n).map(|k| rng.gen_range(kin.lower()[k]..kin.upper()[k])).collect();
            let mut fk = HandFk::default();
            let mut grad = [0.0; MAX_HAND_DOF];
            let mut gn = [[0.0; MAX_HAND_DOF]; MAX_HAND_DOF];
            let value = obj.evaluate(kin, &q, &mut fk, Some((&mut grad, &mut gn)));
            assert_eq!(value, obj.evaluate(kin, &q, &mut fk, None), "value with and without derivatives");
            for k in 0..n {
                let h = 1e-6;
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[k] += h;
                qm[k] -= h;
                let fd = (obj.evaluate(kin, &qp, &mut fk, None) - obj.evaluate(kin, &qm, &mut fk, None)) / (2.0 * h);
                let tol = 1e-6 * (1.0 + grad[k].abs());
                assert!((fd - grad[k]).abs() < tol, "frame {t} joint {k}: analytic {} vs fd {fd}", grad[k]);
            }
        }
    }
}

#[test]
fn degenerate_keypoints_hold_the_last_output() {
    let mut r = retargeter(1);
    let model = HumanHandModel::adult(true, 1.0);
    let good = model.frame(&model.pinch(2, 0.5, 0.008), [0.3, -0.2, 1.0], &IDENTITY);
    assert_eq!(r.step(&good).held, None);
    let before = r.output().to_vec();
    let mut nan = good;
    nan.keypoints[7][1] = f64::NAN;
    let mut inf = good;
    inf.keypoints[0][2] = f64::INFINITY;
    let zero = HandFrame { keypoints: [[0.0; 3]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] };
    let collapsed = HandFrame { keypoints: [[0.3, -0.2, 1.0]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] };
    let mut flat = good; // every keypoint on the wrist→middle line: no knuckle line
    for (k, p) in flat.keypoints.iter_mut().enumerate() {
        *p = [0.3, -0.2, 1.0 + 0.01 * k as f64];
    }
    let mut far = good;
    far.keypoints[12] = [50.0, 0.0, 0.0];
    for (bad, why) in [
        (nan, Degenerate::NonFinite),
        (inf, Degenerate::NonFinite),
        (zero, Degenerate::CollapsedPalm),
        (collapsed, Degenerate::CollapsedPalm),
        (flat, Degenerate::CollapsedPalm),
        (far, Degenerate::OutOfReach),
    ] {
        let report = r.step(&bad);
        assert_eq!(report.held, Some(why));
        assert_eq!(r.output(), &before[..], "held output");
    }
    // Before any good frame the held output is the rest pose.
    let mut fresh = retargeter(0);
    let report = fresh.step(&HandFrame { keypoints: [[f64::NAN; 3]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] });
    assert!(report.held.is_some());
    assert_eq!(fresh.output(), fresh.kinematics().rest());
}

#[test]
fn open_hand_is_straight_and_fist_is_curled() {
    for hand in 0..2 {
        let model = HumanHandModel::adult(hand == 1, 1.0);
        let flex_of = |pose: &HumanHandPose| -> Vec<f64> {
            let mut r = retargeter(hand);
            let frame = model.frame(pose, [0.1, 0.2, 0.9], &IDENTITY);
            for _ in 0..30 {
                r.step(&frame);
            }
            let kin = r.kinematics();
            (1..5).flat_map(|f| [r.output()[kin.chain_dofs(f)[1]], r.output()[kin.chain_dofs(f)[2]]]).collect()
        };
        let open = flex_of(&HumanHandPose::open());
        let fist = flex_of(&HumanHandPose::fist());
        assert!(open.iter().all(|&v| v < 0.35), "open hand flexions {open:?}");
        assert!(fist.iter().all(|&v| v > 0.9), "fist flexions {fist:?}");
    }
}

#[test]
fn pinches_switch_on_at_3cm_and_off_at_5cm() {
    let mut r = retargeter(1);
    let model = HumanHandModel::adult(true, 1.0);
    let open = HumanHandPose::open();
    let pinch = model.pinch(1, 0.5, 0.008);
    // Walk from open to the index pinch and back, watching the index pair's state.
    let mut last_close = false;
    let (mut entered_at, mut left_at) = (None, None);
    let steps = 200;
    for i in 0..=2 * steps {
        let t = if i <= steps { i as f64 / steps as f64 } else { (2 * steps - i) as f64 / steps as f64 };
        let mut pose = open;
        for k in 0..4 {
            pose.thumb[k] += t * (pinch.thumb[k] - open.thumb[k]);
            for f in 0..4 {
                pose.fingers[f][k] += t * (pinch.fingers[f][k] - open.fingers[f][k]);
            }
        }
        let kp = model.keypoints_local(&pose);
        let d = ((0..3).map(|a| (kp[4][a] - kp[8][a]).powi(2)).sum::<f64>()).sqrt();
        let close = r.step(&model.frame(&pose, [0.0; 3], &IDENTITY)).close[1];
        if close && !last_close {
            entered_at = Some(d);
        }
        if !close && last_close {
            left_at = Some(d);
        }
        last_close = close;
    }
    let (e, l) = (entered_at.expect("pair became close"), left_at.expect("pair stopped being close"));
    assert!(e < 0.03 && e > 0.028, "entered at {e}");
    assert!(l > 0.05 && l < 0.052, "left at {l}");
}

fn score(seed: u64, cycles: usize, noise: f64) -> ClipMetrics {
    let robot = common::robot();
    let mut bi = BimanualRetargeter::new(&robot, &common::config()).unwrap();
    let seq = PinchSequence { seed, cycles, noise_m: noise };
    let frames = seq.frames();
    bi.calibrate_to_subject(&frames);
    let mut out = vec![0.0; bi.ndof()];
    let mut reports = vec![StepReport { held: None, iterations: 0, accepted: 0, initial_cost: 0.0, final_cost: 0.0, close: [false; 5] }; 2];
    let mut acc = MetricsAccumulator::default();
    for pair in &frames {
        bi.step(pair, &mut out, &mut reports);
        for (i, r) in bi.hands.iter().enumerate() {
            let h = bi.human_hand_of(i);
            acc.add(r.kinematics(), h == 1, &pair[h], r.output());
        }
    }
    acc.finish()
}

#[test]
fn pinch_heavy_sequences_are_reproduced() {
    // Hands of random size in [0.9, 1.1] x the adult hand, 1 mm keypoint jitter.
    for seed in [1, 2, 3] {
        let m = score(seed, 2, 0.001);
        eprintln!("seed {seed}: {m:?}");
        assert_eq!(m.skipped_hand_frames, 0);
        assert!(m.pinch_frames > 200, "{m:?}");
        assert!(m.pinch_success.unwrap() >= 0.95, "{m:?}");
        assert!(m.thumb_tip_err_cm < 1.0, "{m:?}");
    }
}

#[test]
fn beta_follows_the_subject_hand_size() {
    let robot = common::robot();
    let mut cfg = common::config();
    cfg.scaling.mode = BetaMode::Subject;
    let mut r = HandRetargeter::new(&robot, 1, &cfg).unwrap();
    let reference = r.beta();
    assert!((reference - r.robot_hand_length() / cfg.scaling.reference_hand_length_m).abs() < 1e-12);
    let small = HumanHandModel::adult(true, 0.9);
    let pose = HumanHandPose::fist();
    let measured = human_hand_length(&small.keypoints_local(&pose)).unwrap();
    assert!((measured - small.hand_length()).abs() < 1e-9, "hand length does not depend on the pose");
    let beta = r.calibrate_to_subject(measured);
    assert!((beta - r.robot_hand_length() / measured).abs() < 1e-12);
    assert!(beta > reference);
    // The other modes keep their beta whatever the subject.
    cfg.scaling.mode = BetaMode::Reference;
    let mut r = HandRetargeter::new(&robot, 1, &cfg).unwrap();
    assert_eq!(r.calibrate_to_subject(measured), reference);
    cfg.scaling.mode = BetaMode::Fixed;
    cfg.scaling.beta = 1.3;
    let mut r = HandRetargeter::new(&robot, 1, &cfg).unwrap();
    assert_eq!(r.calibrate_to_subject(measured), 1.3);
}
