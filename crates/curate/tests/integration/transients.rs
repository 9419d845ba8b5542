//! The transient detector tells spikes and steps (IK branch switches) from sustained
//! fast motion, and repairs one-sided windows at the clip edges.

use crate::common;

use bodyhand_curate::repair::{repair, step_threshold, Chains};
use bodyhand_curate::{CurateConfig, Verdict};
use common::{adr, clean_clip, robot};

const FPS: f64 = 120.0;

/// The clean clip with waist_yaw swinging ±0.8 rad at 2 Hz: up to 4.8° per frame,
/// above the 3° threshold for a tenth of a second around every zero crossing.
fn fast_clip(robot: &bodyhand_robot::Robot) -> (Vec<Vec<f64>>, usize) {
    let mut q = clean_clip(robot, "fast", FPS, 3.0).qpos;
    let a = adr(robot, "waist_yaw");
    for (f, row) in q.iter_mut().enumerate() {
        row[a] = robot.default_qpos[a] + 0.8 * (2.0 * std::f64::consts::PI * 2.0 * f as f64 / FPS).sin();
    }
    (q, a)
}

fn max_step(q: &[Vec<f64>], robot: &bodyhand_robot::Robot) -> f64 {
    (1..q.len()).flat_map(|f| robot.body_joints.iter().map(move |j| (q[f][j.qpos_adr] - q[f - 1][j.qpos_adr]).abs())).fold(0.0, f64::max)
}

#[test]
fn sustained_fast_motion_is_not_an_event() {
    let robot = robot();
    let cfg = CurateConfig::default();
    let (mut q, _) = fast_clip(&robot);
    let thr = step_threshold(&cfg.repair, FPS);
    assert!(max_step(&q, &robot) > 1.5 * thr, "the motion must exceed the threshold");
    let before = q.clone();
    let (d, changed) = repair(&mut q, FPS, &Chains::new(&robot), &cfg.repair);
    assert_eq!(d.verdict, Verdict::Kept, "{d:#?}");
    assert_eq!(d.figures["events"], 0.0);
    assert!(d.figures["sustained_fast_steps"] > 10.0, "{d:#?}");
    assert!(changed.is_empty());
    assert_eq!(q, before);
}

#[test]
fn flip_during_fast_motion_is_still_found_and_repaired() {
    let robot = robot();
    let cfg = CurateConfig::default();
    let (clean, a) = fast_clip(&robot);
    let mut q = clean.clone();
    // frame 150 is a zero crossing, where the swing is fastest
    for f in [150, 151] {
        q[f][a] += 30f64.to_radians();
    }
    let (d, changed) = repair(&mut q, FPS, &Chains::new(&robot), &cfg.repair);
    assert_eq!(d.verdict, Verdict::Repaired, "{d:#?}");
    assert!(changed.contains(&150) && changed.contains(&151));
    let worst = (0..q.len()).map(|f| (q[f][a] - clean[f][a]).abs()).fold(0.0, f64::max);
    assert!(worst < 1f64.to_radians(), "repaired joint {:.3}° from clean", worst.to_degrees());
}

#[test]
fn settling_at_the_clip_start_is_extrapolated_from_the_clean_side() {
    let robot = robot();
    let cfg = CurateConfig::default();
    let clean = clean_clip(&robot, "settle", FPS, 3.0).qpos;
    let a = adr(&robot, "r_knee");
    let mut q = clean.clone();
    // the first frames converge towards the clean pose: 3.6°, 2.0°, 1.1°, ... per frame
    for (f, row) in q.iter_mut().enumerate().take(20) {
        row[a] += 8f64.to_radians() * 0.55f64.powi(f as i32);
    }
    let thr = step_threshold(&cfg.repair, FPS);
    assert!(max_step(&q, &robot) > thr);
    let (d, changed) = repair(&mut q, FPS, &Chains::new(&robot), &cfg.repair);
    assert_eq!(d.verdict, Verdict::Repaired, "{d:#?}");
    assert_eq!(d.figures["edge_windows"], 1.0);
    assert!(changed.contains(&0));
    assert!(max_step(&q, &robot) < thr, "step {:.2}° after repair", max_step(&q, &robot).to_degrees());
}

#[test]
fn flip_on_the_last_frames_is_repaired_from_before() {
    let robot = robot();
    let cfg = CurateConfig::default();
    let clean = clean_clip(&robot, "end", FPS, 3.0).qpos;
    let a = adr(&robot, "l_elbow");
    let mut q = clean.clone();
    let n = q.len();
    q[n - 1][a] += 20f64.to_radians();
    let (d, changed) = repair(&mut q, FPS, &Chains::new(&robot), &cfg.repair);
    assert_eq!(d.verdict, Verdict::Repaired, "{d:#?}");
    assert_eq!(d.figures["edge_windows"], 1.0);
    assert!(changed.contains(&(n - 1)));
    assert!((q[n - 1][a] - clean[n - 1][a]).abs() < 0.5f64.to_radians());
}
