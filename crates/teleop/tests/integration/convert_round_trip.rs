//! Canonical frames -> XR packets (bytes on the wire) -> canonical frames gives the
//! original back within f32 precision; the frame conventions are OpenXR's.

use bodyhand_motion::canonical::HumanFrame;
use bodyhand_motion::synth::{synthesize_clip, Regime};
use bodyhand_teleop::convert::{xr_to_ours_pos, CanonicalToXr, Frames, XrToCanonical, MANO_FROM_XR, XR_WRIST};
use bodyhand_teleop::protocol::{decode, encode, XrPacket, FLAG_BODY, FLAG_RIGHT_HAND};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

fn pos_err(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

/// Componentwise quaternion difference up to sign.
fn quat_err(a: [f64; 4], b: [f64; 4]) -> f64 {
    let d = |s: f64| (0..4).map(|i| (a[i] - s * b[i]).abs()).fold(0.0, f64::max);
    d(1.0).min(d(-1.0))
}

fn frame_err(a: &HumanFrame, b: &HumanFrame) -> (f64, f64) {
    let mut p: f64 = 0.0;
    let mut q: f64 = 0.0;
    for j in 0..22 {
        p = p.max(pos_err(a.body_pos[j], b.body_pos[j]));
        q = q.max(quat_err(a.body_quat[j], b.body_quat[j]));
    }
    for h in 0..2 {
        for k in 0..21 {
            p = p.max(pos_err(a.hands[h].keypoints[k], b.hands[h].keypoints[k]));
        }
        q = q.max(quat_err(a.hands[h].wrist_quat, b.hands[h].wrist_quat));
    }
    (p, q)
}

#[test]
fn synthesized_clip_survives_the_wire() {
    for (regime, secs, seed) in [(Regime::Manipulation, 6.0, 11), (Regime::Locomotion, 4.0, 12)] {
        let frames = synthesize_clip(regime, secs, seed).expect("synth").canonical_frames();
        let to_xr = CanonicalToXr::new();
        let mut from_xr = XrToCanonical::new();
        let mut packet = XrPacket::default();
        let mut back = frames[0].clone();
        let (mut worst_p, mut worst_q): (f64, f64) = (0.0, 0.0);
        for (k, f) in frames.iter().enumerate() {
            to_xr.convert(f, k as u32, k as f64 / 120.0, &mut packet);
            let wire = decode(&encode(&packet, None)).expect("own packets decode");
            let src = from_xr.convert(&wire, &mut back).expect("body present");
            assert_eq!(src.hand_tracked, [true, true]);
            let (p, q) = frame_err(f, &back);
            worst_p = worst_p.max(p);
            worst_q = worst_q.max(q);
        }
        assert!(worst_p < 1e-5, "{regime}: position error {worst_p} m");
        assert!(worst_q < 1e-5, "{regime}: quaternion error {worst_q}");
    }
}

#[test]
fn axes_follow_openxr() {
    // XR up, forward (-Z) and right (+X) are our +Z, +X and -Y.
    assert_eq!(xr_to_ours_pos([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
    assert_eq!(xr_to_ours_pos([0.0, 0.0, -1.0]), [1.0, 0.0, 0.0]);
    assert_eq!(xr_to_ours_pos([1.0, 0.0, 0.0]), [0.0, -1.0, 0.0]);
    // In the T-pose (our wrist orientation identity) the OpenXR wrist joint's -Z points
    // along the fingers (left hand: our +Y = XR -X) and +Y out of the back (up).
    let f = Frames::default();
    for (side, fingers_xr) in [(0, Vector3::new(-1.0, 0.0, 0.0)), (1, Vector3::new(1.0, 0.0, 0.0))] {
        let q = f.wrist_quat_to_xr(side, [1.0, 0.0, 0.0, 0.0]);
        let r = UnitQuaternion::new_normalize(Quaternion::new(q[0], q[1], q[2], q[3]));
        assert!((r * -Vector3::z() - fingers_xr).norm() < 1e-12, "side {side}");
        assert!((r * Vector3::y() - Vector3::y()).norm() < 1e-12, "side {side}");
    }
}

#[test]
fn synthesized_finger_joints_point_along_their_bones() {
    let frames = synthesize_clip(Regime::Manipulation, 6.0, 13).expect("synth").canonical_frames();
    let mut packet = XrPacket::default();
    CanonicalToXr::new().convert(&frames[200], 0, 0.0, &mut packet);
    for hand in &packet.hands {
        for j in [7usize, 8, 9, 12, 13, 14] {
            let p = |i: usize| Vector3::new(hand[i].pos[0] as f64, hand[i].pos[1] as f64, hand[i].pos[2] as f64);
            let bone = (p(j + 1) - p(j)).normalize();
            let q = hand[j].quat;
            let r = UnitQuaternion::new_normalize(Quaternion::new(q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64));
            assert!((r * -Vector3::z() - bone).norm() < 1e-5, "joint {j}");
        }
    }
}

#[test]
fn untracked_hands_are_filled_from_the_last_tracked_shape_or_the_neutral_hand() {
    let frames = synthesize_clip(Regime::Manipulation, 6.0, 14).expect("synth").canonical_frames();
    let to_xr = CanonicalToXr::new();
    let mut packet = XrPacket::default();
    let mut out = frames[0].clone();

    // Never tracked: the neutral open hand at the body wrist.
    let mut conv = XrToCanonical::new();
    to_xr.convert(&frames[100], 0, 0.0, &mut packet);
    packet.flags = FLAG_BODY;
    let src = conv.convert(&packet, &mut out).expect("body");
    assert_eq!(src.hand_tracked, [false, false]);
    for side in 0..2 {
        assert!(pos_err(out.hands[side].keypoints[0], out.body_pos[20 + side]) < 1e-6);
        let span = pos_err(out.hands[side].keypoints[12], out.hands[side].keypoints[0]);
        assert!(span > 0.05 && span < 0.3, "neutral hand spans {span} m");
    }

    // Tracked at frame 100, then lost: the same shape rides on the body wrist.
    let mut conv = XrToCanonical::new();
    to_xr.convert(&frames[100], 1, 0.0, &mut packet);
    conv.convert(&packet, &mut out).expect("body");
    to_xr.convert(&frames[100], 2, 0.01, &mut packet);
    packet.flags = FLAG_BODY | FLAG_RIGHT_HAND;
    let src = conv.convert(&packet, &mut out).expect("body");
    assert_eq!(src.hand_tracked, [false, true]);
    // The synthesizer's hand wrist is the body wrist, so the same frame comes back.
    let (p, _) = frame_err(&frames[100], &out);
    assert!(p < 1e-5, "held hand differs by {p} m");

    // Keypoint mapping: MANO wrist is the OpenXR wrist.
    assert_eq!(MANO_FROM_XR[0], XR_WRIST);
    // Packets without a body make no frame.
    packet.flags = FLAG_RIGHT_HAND;
    assert!(conv.convert(&packet, &mut out).is_none());
}
