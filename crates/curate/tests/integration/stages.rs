//! Defects injected into clean clips are caught by the stage meant to catch them, and
//! the clean clip passes every stage untouched.

use crate::common;

use bodyhand_curate::repair::{repair, step_threshold, Chains};
use bodyhand_curate::replay::Replay;
use bodyhand_curate::{CurateConfig, Curator, Decision, Verdict};
use bodyhand_retarget::RetargetedClip;
use common::{adr, clean_clip, refresh, robot};

const FPS: f64 = 120.0;

fn run(cur: &Curator, clip: RetargetedClip) -> (Vec<Decision>, Option<RetargetedClip>) {
    let mut replay = cur.replay();
    let (ds, out) = cur.curate(&mut replay, clip).expect("valid clip");
    if let Some((_, desc)) = &out {
        assert!(desc.len() >= 100, "{} descriptors", desc.len());
    }
    (ds, out.map(|(c, _)| c))
}

fn stage<'a>(ds: &'a [Decision], s: &str) -> &'a Decision {
    ds.iter().find(|d| d.stage == s).unwrap_or_else(|| panic!("no {s} decision in {ds:#?}"))
}

#[test]
fn clean_clip_passes_every_stage_and_keeps_its_human_side() {
    let robot = robot();
    let cur = Curator::new(&robot, CurateConfig::default()).unwrap();
    let clip = clean_clip(&robot, "clean", FPS, 3.0);
    let (ds, out) = run(&cur, clip.clone());
    assert_eq!(ds.len(), 4, "{ds:#?}");
    assert!(ds.iter().all(|d| !d.rejected()), "{ds:#?}");
    assert_eq!(stage(&ds, "repair").verdict, Verdict::Kept);
    assert_eq!(stage(&ds, "quality").figures["self_collision_fraction"], 0.0);
    let out = out.unwrap();
    assert_eq!(out.human, clip.human);
    assert_eq!(out.frames(), clip.frames());
}

#[test]
fn two_frame_branch_flip_on_one_joint_is_repaired() {
    let robot = robot();
    let cfg = CurateConfig::default();
    let chains = Chains::new(&robot);
    let clean = clean_clip(&robot, "flip1", FPS, 3.0);
    let a = adr(&robot, "l_elbow");
    let mut q = clean.qpos.clone();
    for f in [150, 151] {
        q[f][a] += 30f64.to_radians();
    }
    let (d, changed) = repair(&mut q, FPS, &chains, &cfg.repair);
    assert_eq!(d.verdict, Verdict::Repaired, "{d:#?}");
    assert!(changed.contains(&150) && changed.contains(&151));
    let thr = step_threshold(&cfg.repair, FPS);
    for f in 1..q.len() {
        for j in &robot.body_joints {
            assert!((q[f][j.qpos_adr] - q[f - 1][j.qpos_adr]).abs() < thr, "frame {f} joint {}", j.name);
        }
    }
    let worst = (0..q.len()).map(|f| (q[f][a] - clean.qpos[f][a]).abs()).fold(0.0, f64::max);
    assert!(worst < 1f64.to_radians(), "repaired joint {:.3}° from clean", worst.to_degrees());

    // Through the whole pipeline: repaired, then kept by the later stages.
    let mut flipped = clean.clone();
    for f in [150, 151] {
        flipped.qpos[f][a] += 30f64.to_radians();
    }
    let cur = Curator::new(&robot, cfg).unwrap();
    let (ds, out) = run(&cur, flipped);
    assert_eq!(stage(&ds, "repair").verdict, Verdict::Repaired);
    let out = out.expect("repaired clip survives");
    assert!(out.pos_err[150].iter().all(|&e| e < 0.01), "errors refreshed after repair: {:?}", out.pos_err[150]);
    assert_eq!(out.human, clean.human);
}

#[test]
fn same_flip_on_four_joints_of_one_chain_is_hard() {
    let robot = robot();
    let cfg = CurateConfig::default();
    let chains = Chains::new(&robot);
    let mut q = clean_clip(&robot, "flip4", FPS, 3.0).qpos;
    for j in ["l_shoulder_pitch", "l_shoulder_roll", "l_shoulder_yaw", "l_elbow"] {
        let a = adr(&robot, j);
        for f in [150, 151] {
            q[f][a] += 30f64.to_radians();
        }
    }
    let (d, _) = repair(&mut q, FPS, &chains, &cfg.repair);
    assert_eq!(d.verdict, Verdict::Rejected);
    assert_eq!(d.reason, "hard_event");
    assert_eq!(d.figures["hard_window_joints"], 4.0);
}

fn support_sole_height(robot: &bodyhand_robot::Robot, cfg: &CurateConfig, clip: &RetargetedClip) -> f64 {
    let mut replay = Replay::new(robot, &cfg.robot).unwrap();
    let tr = replay.foot_trace(&clip.qpos);
    let mut lows: Vec<f64> = (0..clip.frames()).map(|f| (tr.low[0][f] + tr.low[1][f]) / 2.0).collect();
    lows.sort_by(f64::total_cmp);
    lows[lows.len() / 2]
}

#[test]
fn floating_clip_is_realigned_to_the_floor() {
    let robot = robot();
    let cfg = CurateConfig::default();
    let cur = Curator::new(&robot, cfg.clone()).unwrap();
    let mut clip = clean_clip(&robot, "float", FPS, 3.0);
    let z = robot.root_qpos_adr + 2;
    for q in &mut clip.qpos {
        q[z] += 0.05;
    }
    refresh(&robot, &mut clip);
    assert!(support_sole_height(&robot, &cfg, &clip) > 0.045);
    let (ds, out) = run(&cur, clip.clone());
    let d = stage(&ds, "align");
    assert_eq!(d.verdict, Verdict::Repaired, "{d:#?}");
    let out = out.expect("aligned clip survives");
    let h = support_sole_height(&robot, &cfg, &out);
    assert!(h.abs() < 0.002, "soles {:.2} mm above the floor after alignment", h * 1e3);
    // targets moved with the robot, so the post-IK errors stay zero
    assert!(out.pos_err.iter().flatten().all(|&e| e < 1e-9));
    assert!((out.targets[0].root.pos[2] - clip.targets[0].root.pos[2] - d.figures["shift_m"]).abs() < 1e-12);
}

/// The live loop's streaming alignment gives the clip alignment's shift: over the whole
/// clip when its window holds it, over the trailing frames when the window is shorter,
/// and none before it has seen enough double support.
#[test]
fn streaming_alignment_gives_the_clip_alignment_of_its_window() {
    use bodyhand_curate::align::{align, StreamingAlign};
    use bodyhand_curate::replay::FootTrace;
    let robot = robot();
    let cfg = CurateConfig::default();
    let mut clip = clean_clip(&robot, "float", FPS, 3.0);
    let z = robot.root_qpos_adr + 2;
    // Floating 3 cm, then 1.5 cm over the last third.
    let n = clip.frames();
    for (f, q) in clip.qpos.iter_mut().enumerate() {
        q[z] += if f < n * 2 / 3 { 0.03 } else { 0.015 };
    }
    let mut replay = Replay::new(&robot, &cfg.robot).unwrap();
    let trace = replay.foot_trace(&clip.qpos);
    let (whole, shift) = align(&trace, FPS, &cfg.align);
    assert_eq!(whole.verdict, Verdict::Repaired, "{whole:#?}");
    let (feet, window) = (trace.low.len(), n / 3 - 2);
    let mut all = StreamingAlign::new(&cfg.align, FPS, feet, n);
    let mut tail = StreamingAlign::new(&cfg.align, FPS, feet, window);
    assert_eq!(all.estimate(), None, "no frames, no shift");
    let (mut low, mut centre) = (vec![0.0; feet], vec![[0.0; 3]; feet]);
    for f in 0..n {
        replay.foot_sample(&clip.qpos[f], &mut low, &mut centre);
        assert_eq!(low[0], trace.low[0][f]);
        all.push(&low, &centre);
        tail.push(&low, &centre);
    }
    assert_eq!(all.estimate(), Some(shift));
    let last = |v: &Vec<f64>| v[n - window..].to_vec();
    let trimmed =
        FootTrace { low: trace.low.iter().map(last).collect(), centre: trace.centre.iter().map(|c| c[n - window..].to_vec()).collect() };
    let (_, tail_shift) = align(&trimmed, FPS, &cfg.align);
    assert_eq!(tail.estimate(), Some(tail_shift));
    assert!((tail_shift - shift).abs() > 0.005, "the window sees the settled part: {tail_shift} vs {shift}");
    assert!(shift < -0.028 && shift > -0.032, "{shift}");
    assert!(tail_shift < -0.013 && tail_shift > -0.018, "{tail_shift}");
}

#[test]
fn penetration_one_shift_cannot_remove_is_rejected() {
    let robot = robot();
    let cur = Curator::new(&robot, CurateConfig::default()).unwrap();
    let mut clip = clean_clip(&robot, "dip", FPS, 3.0);
    let z = robot.root_qpos_adr + 2;
    // the whole robot sinks 6 cm into the floor and back within 0.3 s mid-clip
    let (start, len) = (170usize, 36usize);
    for f in start..start + len {
        let s = (f - start) as f64 / len as f64;
        clip.qpos[f][z] -= 0.06 * (std::f64::consts::PI * s).sin().powi(2);
    }
    refresh(&robot, &mut clip);
    let (ds, out) = run(&cur, clip);
    let d = stage(&ds, "align");
    assert_eq!(d.verdict, Verdict::Rejected, "{d:#?}");
    assert_eq!(d.reason, "penetration");
    assert!(d.figures["penetration_after_m"] > 0.02);
    assert!(out.is_none());
}

#[test]
fn arm_driven_through_the_torso_is_rejected_by_self_collision() {
    let robot = robot();
    let cur = Curator::new(&robot, CurateConfig::default()).unwrap();
    let mut clip = clean_clip(&robot, "arm-through-torso", FPS, 3.0);
    let roll = adr(&robot, "l_shoulder_roll");
    let t = clip.frames();
    for (f, q) in clip.qpos.iter_mut().enumerate() {
        // the left upper arm swings inward across the chest and stays there
        let s = (f as f64 / (t as f64 * 0.3)).min(1.0);
        q[roll] = robot.default_qpos[roll] + s * (-1.3 - robot.default_qpos[roll]);
    }
    refresh(&robot, &mut clip);
    let (ds, out) = run(&cur, clip);
    let d = stage(&ds, "quality");
    assert_eq!(d.verdict, Verdict::Rejected, "{d:#?}");
    assert_eq!(d.reason, "self_collision");
    assert!(d.figures["max_self_penetration_m"] > 0.02, "{d:#?}");
    assert!(out.is_none());
}

#[test]
fn injected_foot_sliding_is_screened_out() {
    let robot = robot();
    let cur = Curator::new(&robot, CurateConfig::default()).unwrap();
    let mut clip = clean_clip(&robot, "slide", FPS, 3.0);
    let x = robot.root_qpos_adr;
    // the planted robot skates back and forth: the soles slide at up to 1 m/s
    for (f, q) in clip.qpos.iter_mut().enumerate() {
        q[x] += 0.08 * (2.0 * std::f64::consts::PI * 2.0 * f as f64 / FPS).sin();
    }
    refresh(&robot, &mut clip);
    let (ds, out) = run(&cur, clip);
    let d = stage(&ds, "quality");
    assert_eq!(d.verdict, Verdict::Rejected, "{d:#?}");
    assert_eq!(d.reason, "foot_sliding");
    assert!(out.is_none());
}

#[test]
fn shipped_config_matches_the_defaults() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/curate.toml");
    let shipped = CurateConfig::load(std::path::Path::new(path)).unwrap();
    assert_eq!(serde_json::to_value(&shipped).unwrap(), serde_json::to_value(CurateConfig::default()).unwrap());
}
