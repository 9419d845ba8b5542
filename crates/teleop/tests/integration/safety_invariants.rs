//! The safety filter on the ao29 command vector: under random commands (NaNs and wild
//! values included) the output never leaves the joint limits nor exceeds the per-tick
//! rate; the moves to and from the safe hold pose have no jumps.

use bodyhand_robot::Robot;
use bodyhand_teleop::safety::{SafetyConfig, SafetyFilter};
use bodyhand_teleop::CONTROL_DT;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn robot() -> Robot {
    Robot::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/robots/ao29/ao29.toml")).expect("ao29 loads")
}

fn check_step(f: &SafetyFilter, prev: &[f64], out: &[f64]) {
    let (lo, hi) = f.limits();
    for i in 0..out.len() {
        assert!(out[i].is_finite());
        assert!(out[i] >= lo[i] && out[i] <= hi[i], "joint {i}: {} outside [{}, {}]", out[i], lo[i], hi[i]);
        assert!((out[i] - prev[i]).abs() <= f.max_step()[i] + 1e-12, "joint {i} moved {}", out[i] - prev[i]);
    }
}

#[test]
fn the_filter_limits_at_the_rates_offline_episodes_are_limited_at() {
    // With no teleop override the live filter's steps and the plant's own
    // (`command_rate_limit` in training and evaluation) are both the profile's group
    // rates times the tick, joint for joint: each is checked against the profile's
    // numbers, not against the other.
    use bodyhand_plant::control::{CommandRateLimit, DEFAULT_RATE_RAD_PER_S};
    use bodyhand_robot::GroupKind;
    let r = robot();
    let f = SafetyFilter::from_robot(&r, CONTROL_DT, &SafetyConfig::default()).unwrap();
    let plant = CommandRateLimit::of_profile(&r, CONTROL_DT);
    let nb = r.body_joints.len();
    let mut expected = vec![DEFAULT_RATE_RAD_PER_S * CONTROL_DT; nb + r.hand_joints.len()];
    for g in &r.groups {
        let offset = if g.kind == GroupKind::Body { 0 } else { nb };
        for i in g.range.clone() {
            expected[offset + i] = g.max_rate_rad_per_s.unwrap_or(DEFAULT_RATE_RAD_PER_S) * CONTROL_DT;
        }
    }
    let mut distinct: Vec<f64> = expected.clone();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup();
    assert!(distinct.len() >= 2, "ao29's profile gives its groups different rates: {distinct:?}");
    for (i, e) in expected.iter().enumerate() {
        assert!((f.max_step()[i] - e).abs() < 1e-15, "live filter, joint {i}: {} vs the profile's {e}", f.max_step()[i]);
        assert!((plant.max_step()[i] - e).abs() < 1e-15, "plant, joint {i}: {} vs the profile's {e}", plant.max_step()[i]);
    }
    let legs = r.group("legs").unwrap();
    assert_eq!(plant.max_step()[legs.range.start], legs.max_rate_rad_per_s.unwrap() * CONTROL_DT);
}

#[test]
fn random_commands_never_break_limits_or_rates() {
    let r = robot();
    let mut cfg = SafetyConfig::default();
    cfg.group_rate_rad_per_s.insert("legs".into(), 3.0);
    let mut f = SafetyFilter::from_robot(&r, CONTROL_DT, &cfg).unwrap();
    let n = r.body_joints.len() + r.hand_joints.len();
    assert_eq!(f.len(), n);
    assert!((f.max_step()[0] - 3.0 * CONTROL_DT).abs() < 1e-15, "legs come first in ao29");
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut cmd = vec![0.0; n];
    let mut out = vec![0.0; n];
    let mut prev = f.last().to_vec();
    let mut nan_ticks = 0;
    for tick in 0..5000 {
        let (lo, hi) = f.limits();
        for i in 0..n {
            let span = hi[i] - lo[i];
            cmd[i] = lo[i] + span * rng.gen_range(-0.5..1.5);
        }
        if rng.gen_bool(0.05) {
            cmd[rng.gen_range(0..n)] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][rng.gen_range(0..3)];
            nan_ticks += 1;
        }
        // Now and then the link is lost and the filter moves to the hold pose.
        if (tick / 250) % 4 == 3 {
            f.hold(&mut out);
        } else {
            f.command(&cmd, &mut out);
        }
        check_step(&f, &prev, &out);
        prev.copy_from_slice(&out);
    }
    let c = f.counters();
    assert!(c.nan_commands > 0 && c.nan_commands <= nan_ticks);
    assert!(c.limit_violations > 0, "commands outside the limits were counted");
    assert!(c.rate_violations > 0, "fast commands were counted");
}

#[test]
fn in_range_slow_commands_pass_unchanged() {
    let r = robot();
    let mut f = SafetyFilter::from_robot(&r, CONTROL_DT, &SafetyConfig::default()).unwrap();
    let hold = f.hold_pose().to_vec();
    let mut out = vec![0.0; f.len()];
    // First command after start blends from the hold pose; let it finish.
    for _ in 0..100 {
        f.command(&hold, &mut out);
    }
    let (lo, hi) = (f.limits().0.to_vec(), f.limits().1.to_vec());
    let target: Vec<f64> = (0..f.len()).map(|i| hold[i] + 0.01 * (hi[i] - hold[i])).collect();
    let mut cmd = hold.clone();
    for k in 1..=20 {
        for i in 0..cmd.len() {
            cmd[i] = hold[i] + (target[i] - hold[i]) * k as f64 / 20.0;
        }
        f.command(&cmd, &mut out);
        for i in 0..cmd.len() {
            assert!((out[i] - cmd[i]).abs() < 1e-12 && out[i] >= lo[i] && out[i] <= hi[i]);
        }
    }
    assert_eq!(f.counters().limit_violations, 0);
    assert_eq!(f.counters().rate_violations, 0);
}

#[test]
fn hold_and_resume_are_smooth() {
    let r = robot();
    let cfg = SafetyConfig::default();
    let mut f = SafetyFilter::from_robot(&r, CONTROL_DT, &cfg).unwrap();
    let n = f.len();
    let (lo, hi) = (f.limits().0.to_vec(), f.limits().1.to_vec());
    // A pose far from the hold pose, reached slowly.
    let far: Vec<f64> = (0..n).map(|i| lo[i] + 0.8 * (hi[i] - lo[i])).collect();
    let mut out = vec![0.0; n];
    for _ in 0..400 {
        f.command(&far, &mut out);
    }
    for i in 0..n {
        assert!((out[i] - far[i]).abs() < 1e-9);
    }
    // Link lost: the quintic blend to the hold pose.
    let mut trace = vec![out.clone()];
    let ticks = (cfg.hold_blend_s / CONTROL_DT).ceil() as usize + 5;
    for _ in 0..ticks {
        f.hold(&mut out);
        check_step(&f, trace.last().unwrap(), &out);
        trace.push(out.clone());
    }
    for i in 0..n {
        assert!((out[i] - f.hold_pose()[i]).abs() < 1e-9, "joint {i} reached the hold pose");
    }
    // No jumps: the largest per-tick change of the blend is its peak velocity
    // (1.875 x the mean), not a step; velocity changes gradually.
    for i in 0..n {
        let dist = (far[i] - f.hold_pose()[i]).abs();
        let mean_step = dist * CONTROL_DT / cfg.hold_blend_s;
        for w in trace.windows(3) {
            let v1 = w[1][i] - w[0][i];
            let v2 = w[2][i] - w[1][i];
            assert!(v2.abs() <= 1.875 * mean_step + 1e-9);
            assert!((v2 - v1).abs() <= 0.25 * mean_step + 1e-9, "joint {i}: velocity jumped {v1} -> {v2}");
        }
        // Starts and ends at rest.
        assert!((trace[1][i] - trace[0][i]).abs() <= 0.01 * mean_step + 1e-12);
    }
    // Link back: the blend back to live commands is smooth too.
    let mut prev = out.clone();
    let mut prev_v = vec![0.0; n];
    for _ in 0..((cfg.resume_blend_s / CONTROL_DT) as usize + 5) {
        f.command(&far, &mut out);
        check_step(&f, &prev, &out);
        for i in 0..n {
            let v = out[i] - prev[i];
            let mean_step = (far[i] - f.hold_pose()[i]).abs() * CONTROL_DT / cfg.resume_blend_s;
            assert!((v - prev_v[i]).abs() <= 0.25 * mean_step + f.max_step()[i] * 1e-9 + 1e-9, "resume jumped at joint {i}");
            prev_v[i] = v;
        }
        prev.copy_from_slice(&out);
    }
    for i in 0..n {
        assert!((out[i] - far[i]).abs() < 1e-9);
    }
}

/// A robot's filter starts where the robot stands and never jumps: the first command
/// far away is one rate-limited step from the seed; the e-stop goes one step toward the
/// measured pose and then holds; re-seeding later is ignored; a stream change re-joins
/// with the blend. (Only `SafetyFilter::for_simulated_plant`, which needs the simulated
/// plant, jumps to its first command.)
#[test]
fn a_robot_filter_blends_from_where_the_robot_stands_and_the_estop_holds() {
    let r = robot();
    let mut f = SafetyFilter::from_robot(&r, CONTROL_DT, &SafetyConfig::default()).unwrap();
    assert!(!f.joins_at_once() && !f.is_seeded());
    let (lo, hi) = (f.limits().0.to_vec(), f.limits().1.to_vec());
    let n = lo.len();
    let at = |a: f64| -> Vec<f64> { (0..n).map(|i| lo[i] + a * (hi[i] - lo[i])).collect() };
    let stand = at(0.2);
    f.seed(&stand);
    assert!(f.is_seeded());
    let mut out = vec![0.0; n];
    f.idle(&mut out);
    assert_eq!(out, stand, "held where it stands");
    let mut prev = out.clone();
    let far = at(0.9);
    for _ in 0..10 {
        f.command(&far, &mut out);
        check_step(&f, &prev, &out);
        prev.clone_from(&out);
    }
    assert!(!f.tracking(), "still blending");
    f.seed(&at(0.5));
    f.command(&far, &mut out);
    check_step(&f, &prev, &out);
    prev.clone_from(&out);
    // E-stop toward a measured pose further than one step: one step, then held.
    let measured = at(0.6);
    f.estop(Some(&measured), &mut out);
    check_step(&f, &prev, &out);
    let stopped = out.clone();
    for i in 0..n {
        let toward = (measured[i] - prev[i]).clamp(-f.max_step()[i], f.max_step()[i]);
        assert!((stopped[i] - (prev[i] + toward)).abs() < 1e-12);
    }
    for _ in 0..20 {
        f.estop(Some(&at(0.1)), &mut out);
        assert_eq!(out, stopped, "the e-stop holds its pose");
    }
    assert!(f.stopped());
    // Re-engage: a blend from the stop pose.
    prev.clone_from(&out);
    for _ in 0..200 {
        f.command(&far, &mut out);
        check_step(&f, &prev, &out);
        prev.clone_from(&out);
    }
    assert!(f.tracking());
    f.rejoin();
    assert!(!f.tracking(), "a stream change re-joins with the blend");
    f.command(&at(0.3), &mut out);
    check_step(&f, &prev, &out);
}
