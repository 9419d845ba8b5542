//! Behaviour of synthesized clips: the BVH round trip through the SOMA mapping, contact
//! physics (planted feet, no ground penetration), the contacts each regime promises,
//! smoothness, and determinism of the corpus.

use super::*;
use crate::canonical::FINGERTIPS;
use crate::rig::{to_canonical, RigMapping};
use nalgebra::Vector3;
use std::path::PathBuf;

fn soma() -> RigMapping {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/rigs/soma.toml");
    RigMapping::load(&p).expect("soma mapping loads")
}

fn v(a: [f64; 3]) -> Vector3<f64> {
    Vector3::from(a)
}

#[test]
fn bvh_round_trip_through_the_soma_mapping_matches_internal_fk() {
    let mapping = soma();
    for (k, regime) in Regime::ALL.into_iter().enumerate() {
        let clip = synthesize_clip(regime, regime.min_seconds(), 100 + k as u64).unwrap();
        let text = clip.to_bvh().unwrap().to_bvh_string();
        let parsed = crate::bvh::Bvh::parse(text.as_bytes()).unwrap();
        assert_eq!(parsed.num_frames(), clip.num_frames());
        assert!((parsed.fps() - 120.0).abs() < 1e-9);
        let loaded = to_canonical(&parsed, &mapping, "synth.bvh").unwrap();
        assert!(
            (loaded.subject_height - clip.subject.height).abs() < 0.02 * clip.subject.height,
            "{} vs {}",
            loaded.subject_height,
            clip.subject.height
        );
        let own = clip.canonical_frames();
        let (mut pos_err, mut rot_err) = (0.0f64, 0.0f64);
        for (a, b) in own.iter().zip(&loaded.frames) {
            for j in 0..22 {
                pos_err = pos_err.max((v(a.body_pos[j]) - v(b.body_pos[j])).norm());
                let qa = nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
                    a.body_quat[j][0],
                    a.body_quat[j][1],
                    a.body_quat[j][2],
                    a.body_quat[j][3],
                ));
                let qb = nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
                    b.body_quat[j][0],
                    b.body_quat[j][1],
                    b.body_quat[j][2],
                    b.body_quat[j][3],
                ));
                rot_err = rot_err.max(qa.angle_to(&qb));
            }
            for h in 0..2 {
                for i in 0..21 {
                    pos_err = pos_err.max((v(a.hands[h].keypoints[i]) - v(b.hands[h].keypoints[i])).norm());
                }
            }
        }
        assert!(pos_err < 1e-4, "{regime}: max position error {pos_err} m");
        assert!(rot_err < 1e-4, "{regime}: max orientation error {rot_err} rad");
        assert!(!loaded.flags.no_fingers_in_source);
    }
}

/// Sole points of a foot (heel, ball, toe tip) in world, from the synthesizer's FK.
fn sole_points(clip: &SynthClip, w: &World, f: usize) -> [Vector3<f64>; 3] {
    let s = &clip.subject;
    let [_, _, foot, toe] = clip.skeleton.ids.leg[f];
    let heel = w.pos[foot] + w.rot[foot] * Vector3::new(-s.foot[2], 0.0, -s.ankle_height);
    let ball = w.pos[toe] + w.rot[toe] * Vector3::new(0.0, 0.0, -s.toe_height());
    let tip = clip.skeleton.end_site(w, toe) + w.rot[toe] * Vector3::new(0.0, 0.0, -s.toe_height());
    [heel, ball, tip]
}

#[test]
fn planted_feet_do_not_slide_or_penetrate() {
    for (regime, seed) in [
        (Regime::Locomotion, 1u64),
        (Regime::Locomotion, 2),
        (Regime::GateTransition, 3),
        (Regime::LowActivity, 4),
        (Regime::Manipulation, 5),
    ] {
        let clip = synthesize_clip(regime, 14.0, seed).unwrap();
        let can = clip.canonical_frames();
        let worlds = clip.world_frames();
        let dt = 1.0 / SYNTH_FPS;
        let (mut max_slide, mut min_z, mut planted_frames, mut swing_frames) = (0.0f64, f64::MAX, 0, 0);
        for i in 1..can.len() {
            for (f, (ankle, toe)) in [(7, 10), (8, 11)].into_iter().enumerate() {
                if clip.planted[i][f] && clip.planted[i - 1][f] {
                    planted_frames += 1;
                    for j in [ankle, toe] {
                        let d = v(can[i].body_pos[j]) - v(can[i - 1].body_pos[j]);
                        max_slide = max_slide.max(d.xy().norm() / dt);
                    }
                } else {
                    swing_frames += 1;
                }
                for p in sole_points(&clip, &worlds[i], f) {
                    min_z = min_z.min(p.z);
                }
            }
        }
        assert!(max_slide < 0.01, "{regime} seed {seed}: planted foot slides at {max_slide} m/s");
        assert!(min_z > -0.005, "{regime} seed {seed}: sole {min_z} m below the floor");
        assert!(planted_frames > 0);
        if regime == Regime::Locomotion {
            assert!(swing_frames > 200, "{regime}: the feet step ({swing_frames} swing frames)");
        } else if regime != Regime::GateTransition {
            assert_eq!(swing_frames, 0, "{regime}: standing regimes keep both feet down");
        }
    }
}

fn min_interhand_tip_distance(frames: &[crate::canonical::HumanFrame]) -> f64 {
    frames
        .iter()
        .flat_map(|f| FINGERTIPS.iter().map(move |&t| (v(f.hands[0].keypoints[t]) - v(f.hands[1].keypoints[t])).norm()))
        .fold(f64::MAX, f64::min)
}

fn min_pinch_distance(frames: &[crate::canonical::HumanFrame]) -> f64 {
    frames
        .iter()
        .flat_map(|f| {
            (0..2).flat_map(move |h| FINGERTIPS[1..].iter().map(move |&t| (v(f.hands[h].keypoints[4]) - v(f.hands[h].keypoints[t])).norm()))
        })
        .fold(f64::MAX, f64::min)
}

#[test]
fn close_bimanual_clips_have_touching_fingertips() {
    for seed in 0..4 {
        let clip = synthesize_clip(Regime::CloseBimanual, 10.0, seed).unwrap();
        let d = min_interhand_tip_distance(&clip.canonical_frames());
        assert!(d < 0.01, "seed {seed}: closest inter-hand fingertips {d} m");
        assert!(d > 0.001, "seed {seed}: fingertips interpenetrate ({d} m)");
        assert_eq!(clip.unreached_arm_frames, 0, "seed {seed}");
    }
}

#[test]
fn manipulation_clips_have_pinches_and_standing_keeps_hands_apart() {
    for seed in 0..4 {
        let clip = synthesize_clip(Regime::Manipulation, 10.0, seed).unwrap();
        let d = min_pinch_distance(&clip.canonical_frames());
        assert!(d < 0.01, "seed {seed}: closest thumb-fingertip {d} m");
        assert!(clip.events.iter().any(|e| e.kind.contains("pinch")));
    }
    // Low activity has no pinches and no hand-to-hand contact.
    let clip = synthesize_clip(Regime::LowActivity, 10.0, 7).unwrap();
    let frames = clip.canonical_frames();
    assert!(min_interhand_tip_distance(&frames) > 0.05);
}

fn pelvis_speeds(frames: &[crate::canonical::HumanFrame]) -> Vec<f64> {
    frames.windows(2).map(|w| (v(w[1].body_pos[0]) - v(w[0].body_pos[0])).xy().norm() * SYNTH_FPS).collect()
}

#[test]
fn gate_transition_clips_walk_and_manipulate() {
    let mut orders = std::collections::HashSet::new();
    for seed in 0..6 {
        let clip = synthesize_clip(Regime::GateTransition, 14.0, seed).unwrap();
        let frames = clip.canonical_frames();
        let speed = pelvis_speeds(&frames);
        let walking: Vec<usize> = (0..speed.len()).filter(|&i| speed[i] > 0.5).collect();
        assert!(walking.len() as f64 / SYNTH_FPS > 1.5, "seed {seed}: {} s of walking", walking.len() as f64 / SYNTH_FPS);
        let pinch = min_pinch_distance(&frames);
        assert!(pinch < 0.01, "seed {seed}: manipulation phase pinches ({pinch} m)");
        let manip = clip.events.iter().find(|e| e.kind.contains("pinch")).expect("a pinch event");
        let walk_mid = walking[walking.len() / 2] as f64 / SYNTH_FPS;
        orders.insert(walk_mid < manip.start);
        // Never walks while manipulating: the pelvis is slow during the pinch contact.
        let [c0, c1] = manip.contact.unwrap();
        for i in (c0 * SYNTH_FPS) as usize..((c1 * SYNTH_FPS) as usize).min(speed.len()) {
            assert!(speed[i] < 0.2, "seed {seed}: pelvis at {} m/s during a pinch", speed[i]);
        }
    }
    assert_eq!(orders.len(), 2, "both walk-then-manipulate and manipulate-then-walk occur");
}

#[test]
fn motions_are_smooth_and_within_joint_ranges() {
    for (k, regime) in Regime::ALL.into_iter().enumerate() {
        let clip = synthesize_clip(regime, 12.0, 40 + k as u64).unwrap();
        let worlds = clip.world_frames();
        let dt = 1.0 / SYNTH_FPS;
        let mut max_acc = 0.0f64;
        let mut worst = String::new();
        for i in 1..worlds.len() - 1 {
            for j in 0..clip.skeleton.joints.len() {
                let a = (worlds[i + 1].pos[j] - 2.0 * worlds[i].pos[j] + worlds[i - 1].pos[j]).norm() / (dt * dt);
                if a > max_acc {
                    max_acc = a;
                    worst = format!("{} at frame {i}", clip.skeleton.joints[j].name);
                }
            }
        }
        // The largest are the swing knee just after toe-off (about 40-60 m/s^2).
        assert!(max_acc < 80.0, "{regime}: joint acceleration {max_acc} m/s^2 ({worst})");
        // Local rotations change by under 0.12 rad per frame (~14 rad/s, the swing knee).
        let mut max_step = 0.0f64;
        for w in clip.poses.windows(2) {
            for (a, b) in w[0].local.iter().zip(&w[1].local) {
                max_step = max_step.max(a.angle_to(b));
            }
        }
        assert!(max_step < 0.12, "{regime}: local rotation step {max_step} rad");
        // Knees bend forward only, elbows within 0-150 degrees.
        for p in &clip.poses {
            for f in 0..2 {
                let (axis, angle) =
                    p.local[clip.skeleton.ids.leg[f][1]].axis_angle().map(|(a, x)| (a.into_inner(), x)).unwrap_or((Vector3::y(), 0.0));
                assert!(axis.y * angle > -1e-6 && angle < 2.4, "{regime}: knee {angle} about {axis:?}");
                let fore = p.local[clip.skeleton.ids.arm[f][2]];
                let bend = (fore * Vector3::y()).angle(&Vector3::y());
                assert!(bend < 2.7, "{regime}: elbow {bend}");
            }
        }
    }
}

#[test]
fn same_seed_gives_a_byte_identical_corpus() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let c = tempfile::tempdir().unwrap();
    let ma = synth_corpus(a.path(), 1, 9, 12.0, |_| {}).unwrap();
    let mb = synth_corpus(b.path(), 1, 9, 12.0, |_| {}).unwrap();
    let mc = synth_corpus(c.path(), 1, 10, 12.0, |_| {}).unwrap();
    assert_eq!(ma, mb);
    assert_eq!(ma.clips.len(), 5);
    let mut names: Vec<_> = std::fs::read_dir(a.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    names.sort();
    assert_eq!(names.len(), 6, "5 clips and the manifest, no temp files: {names:?}");
    for n in &names {
        let (fa, fb) = (std::fs::read(a.path().join(n)).unwrap(), std::fs::read(b.path().join(n)).unwrap());
        assert!(fa == fb, "{n:?} differs between runs");
    }
    let fa = std::fs::read(a.path().join("locomotion-000.bvh")).unwrap();
    let fc = std::fs::read(c.path().join("locomotion-000.bvh")).unwrap();
    assert_ne!(fa, fc, "another corpus seed gives other clips");
    // Clip seeds of different corpus seeds are disjoint.
    let sa: std::collections::HashSet<u64> = ma.clips.iter().map(|e| e.seed).collect();
    assert!(mc.clips.iter().all(|e| !sa.contains(&e.seed)));
    // A clip regenerates alone from its recorded seed.
    let e = &ma.clips[1];
    let (bvh, subject) = synthesize(e.regime, 12.0, e.seed).unwrap();
    assert_eq!(bvh.to_bvh_string().as_bytes(), &fa[..]);
    assert_eq!(subject.height, e.subject_height);
}

#[test]
fn subject_heights_span_the_range_over_clip_seeds() {
    let hs: Vec<f64> =
        (0..60).map(|i| synthesize_clip(Regime::LowActivity, 2.0, clip_seed(3, Regime::LowActivity, i)).unwrap().subject.height).collect();
    let lo = hs.iter().cloned().fold(f64::MAX, f64::min);
    let hi = hs.iter().cloned().fold(f64::MIN, f64::max);
    assert!(lo >= MIN_HEIGHT && hi <= MAX_HEIGHT);
    assert!(lo < 1.56 && hi > 1.89, "heights {lo:.3}..{hi:.3}");
}

#[test]
fn bad_requests_are_refused() {
    assert!(synthesize_clip(Regime::GateTransition, 3.0, 1).is_err());
    assert!(synthesize_clip(Regime::Locomotion, f64::NAN, 1).is_err());
    assert!("walking".parse::<Regime>().is_err());
    assert_eq!("close-bimanual".parse::<Regime>().unwrap(), Regime::CloseBimanual);
}
