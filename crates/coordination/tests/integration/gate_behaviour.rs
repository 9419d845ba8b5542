//! Action-gate mechanics: the smoothing recursion, the [floor, 1] range, invariance to
//! where the operator stands and faces, determinism, and clip-edge windows.

use crate::common;

use bodyhand_coordination::{gate_clip, ActionGate, GateConfig, GateOutput, PAST, WINDOW};
use bodyhand_motion::canonical::HumanFrame;
use bodyhand_motion::synth::Regime;
use common::clip50;

/// The whole frame rotated by `yaw` about world z, then shifted by `shift`.
fn moved(f: &HumanFrame, yaw: f64, shift: [f64; 3]) -> HumanFrame {
    let (c, s) = (yaw.cos(), yaw.sin());
    let p = |v: [f64; 3]| [c * v[0] - s * v[1] + shift[0], s * v[0] + c * v[1] + shift[1], v[2] + shift[2]];
    // q_z(yaw) ⊗ q
    let (hw, hz) = ((0.5 * yaw).cos(), (0.5 * yaw).sin());
    let q = |q: [f64; 4]| [hw * q[0] - hz * q[3], hw * q[1] - hz * q[2], hw * q[2] + hz * q[1], hw * q[3] + hz * q[0]];
    let mut out = f.clone();
    out.body_pos = f.body_pos.map(p);
    out.body_quat = f.body_quat.map(q);
    for h in 0..2 {
        out.hands[h].keypoints = f.hands[h].keypoints.map(p);
        out.hands[h].wrist_quat = q(f.hands[h].wrist_quat);
    }
    out
}

fn assert_same(a: &[GateOutput], b: &[GateOutput], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len());
    for (t, (x, y)) in a.iter().zip(b).enumerate() {
        let (fx, fy) = (&x.features, &y.features);
        let pairs = [
            (x.m_manip, y.m_manip),
            (x.m_loco, y.m_loco),
            (x.g_manip, y.g_manip),
            (x.g_loco, y.g_loco),
            (fx.raw.workspace, fy.raw.workspace),
            (fx.raw.wrist_activity, fy.raw.wrist_activity),
            (fx.raw.finger_activity, fy.raw.finger_activity),
            (fx.raw.bimanual_proximity, fy.raw.bimanual_proximity),
            (fx.raw.leg_range, fy.raw.leg_range),
            (fx.raw.foot_swing, fy.raw.foot_swing),
            (fx.raw.alternation, fy.raw.alternation),
        ];
        for (k, (u, v)) in pairs.iter().enumerate() {
            assert!((u - v).abs() <= tol, "{what}: frame {t}, quantity {k}: {u} vs {v}");
        }
    }
}

#[test]
fn smoothing_follows_a_step_with_coefficient_one_quarter() {
    let mut cfg = GateConfig::default();
    assert_eq!(cfg.score.smoothing, 0.25);
    assert_eq!(cfg.score.floor, 0.5);
    assert_eq!(cfg.score.smoothstep_edge, 0.60);
    // Workspace alone decides the manipulation score, so a still window of a reaching
    // pose scores exactly 1 and one of a hanging pose exactly 0: a clean step.
    let m = &mut cfg.manipulation;
    (m.wrist_activity.weight, m.finger_activity.weight, m.bimanual_proximity.weight) = (0.0, 0.0, 0.0);
    let clip = clip50(Regime::Manipulation, 8.0, 3);
    let still = |f: &HumanFrame| vec![f.clone(); WINDOW];
    let score = |f: &HumanFrame| ActionGate::new(&cfg).step(&still(f)).g_manip;
    let rest = clip.frames.iter().find(|f| score(f) == 0.0).expect("a hanging-arm frame");
    let reach = clip.frames.iter().find(|f| score(f) == 1.0).expect("a reaching frame");
    let mut gate = ActionGate::new(&cfg);
    for _ in 0..5 {
        assert_eq!(gate.step(&still(rest)).m_manip, 0.5);
    }
    let mut prev = 0.0;
    for k in 1..=40 {
        let o = gate.step(&still(reach));
        assert_eq!(o.g_manip, 1.0);
        let g_bar = 2.0 * (o.m_manip - 0.5);
        assert!((g_bar - (prev + 0.25 * (1.0 - prev))).abs() < 1e-12, "step {k}: ḡ {g_bar} after {prev}");
        assert!((g_bar - (1.0 - 0.75f64.powi(k))).abs() < 1e-12, "step {k}: ḡ {g_bar}");
        prev = g_bar;
    }
    // And back down at the same rate.
    let o = gate.step(&still(rest));
    assert!((2.0 * (o.m_manip - 0.5) - 0.75 * prev).abs() < 1e-12);
}

#[test]
fn smoothing_recursion_holds_on_real_motion() {
    let clip = clip50(Regime::GateTransition, 12.0, 1);
    let out = gate_clip(&GateConfig::default(), &clip.frames);
    let bar = |m: f64| 2.0 * (m - 0.5);
    // The state starts at the first raw score.
    assert!((bar(out[0].m_manip) - out[0].g_manip).abs() < 1e-12);
    for t in 1..out.len() {
        for (b, b0, g) in [(out[t].m_manip, out[t - 1].m_manip, out[t].g_manip), (out[t].m_loco, out[t - 1].m_loco, out[t].g_loco)] {
            assert!((bar(b) - (bar(b0) + 0.25 * (g - bar(b0)))).abs() < 1e-12, "frame {t}");
        }
    }
}

#[test]
fn gate_ignores_where_the_operator_stands_and_faces() {
    let cfg = GateConfig::default();
    for (regime, seed) in [(Regime::GateTransition, 2), (Regime::CloseBimanual, 4)] {
        let clip = clip50(regime, 12.0, seed);
        let base = gate_clip(&cfg, &clip.frames);
        for (yaw, shift) in [(0.7, [3.0, -2.0, 0.0]), (-2.9, [-40.0, 12.5, 0.3]), (std::f64::consts::PI, [0.0, 0.0, -1.0])] {
            let moved_frames: Vec<HumanFrame> = clip.frames.iter().map(|f| moved(f, yaw, shift)).collect();
            assert_same(&base, &gate_clip(&cfg, &moved_frames), 1e-9, &format!("{regime} yaw {yaw}"));
        }
        // The gate does read the motion: a clip of a different regime differs.
        let other = gate_clip(&cfg, &clip50(Regime::Locomotion, 12.0, seed).frames);
        assert!(base.iter().zip(&other).any(|(a, b)| (a.m_loco - b.m_loco).abs() > 0.2));
    }
}

#[test]
fn gate_is_deterministic_and_reset_forgets_the_state() {
    let cfg = GateConfig::default();
    let clip = clip50(Regime::Manipulation, 8.0, 5);
    let a = gate_clip(&cfg, &clip.frames);
    let b = gate_clip(&cfg, &clip.frames);
    assert_same(&a, &b, 0.0, "second run");
    // Streaming through step() on padded windows equals gate_clip, before and after reset.
    let n = clip.frames.len();
    let window =
        |t: usize| -> Vec<HumanFrame> { (0..WINDOW).map(|k| clip.frames[(t + k).saturating_sub(PAST).min(n - 1)].clone()).collect() };
    let mut gate = ActionGate::new(&cfg);
    for pass in 0..2 {
        let streamed: Vec<GateOutput> = (0..n).map(|t| gate.step(&window(t))).collect();
        assert_same(&a, &streamed, 0.0, &format!("streamed pass {pass}"));
        gate.reset();
    }
}

#[test]
fn clip_edges_repeat_the_end_frames() {
    let cfg = GateConfig::default();
    let clip = clip50(Regime::Locomotion, 6.0, 0);
    let out = gate_clip(&cfg, &clip.frames);
    let n = clip.frames.len();
    let mut first = vec![clip.frames[0].clone(); PAST];
    first.extend(clip.frames[..WINDOW - PAST].iter().cloned());
    let f0 = ActionGate::new(&cfg).step(&first);
    assert_eq!(out[0].features, f0.features);
    let mut last: Vec<HumanFrame> = clip.frames[n - 1 - PAST..].to_vec();
    last.extend(std::iter::repeat_n(clip.frames[n - 1].clone(), WINDOW - PAST - 1));
    assert_eq!(out[n - 1].features, ActionGate::new(&cfg).step(&last).features);
    // Tiny clips work too: every window is the clip padded.
    assert_eq!(gate_clip(&cfg, &clip.frames[..3]).len(), 3);
    assert!(gate_clip(&cfg, &[]).is_empty());
}

#[test]
#[should_panic(expected = "25 frames")]
fn a_window_of_the_wrong_length_is_a_programming_error() {
    let clip = clip50(Regime::LowActivity, 2.0, 0);
    ActionGate::new(&GateConfig::default()).step(&clip.frames[..10]);
}
