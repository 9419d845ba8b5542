//! Motion descriptors of one curated clip for density-aware selection, in eight groups:
//! locomotion, posture, gait, workspace, joint range, dynamics, periodicity, symmetry.
//! Joint-level descriptors are one per body joint of the profile, so the count follows
//! the robot (122 for ao29's 29 body joints and two feet).

use crate::replay::{FootTrace, Replay};
use bodyhand_robot::Robot;
use serde::{Deserialize, Serialize};

pub const GROUPS: [&str; 8] = ["locomotion", "posture", "gait", "workspace", "joint_range", "dynamics", "periodicity", "symmetry"];

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Descriptor {
    pub name: String,
    pub group: String,
    pub value: f64,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn pct(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[(((p / 100.0) * (s.len() - 1) as f64).round() as usize).min(s.len() - 1)]
}

/// Highest normalized autocorrelation over lags 0.3–2 s (0 for a flat signal).
fn periodicity(x: &[f64], fps: f64) -> f64 {
    let m = mean(x);
    let c: Vec<f64> = x.iter().map(|v| v - m).collect();
    let var: f64 = c.iter().map(|v| v * v).sum();
    if var < 1e-12 {
        return 0.0;
    }
    let (lo, hi) = (((0.3 * fps) as usize).max(1), ((2.0 * fps) as usize).min(c.len().saturating_sub(1)));
    (lo..=hi.max(lo)).filter(|&l| l < c.len()).map(|l| c.iter().zip(&c[l..]).map(|(a, b)| a * b).sum::<f64>() / var).fold(0.0, f64::max)
}

fn yaw(q: &[f64], a: usize) -> f64 {
    let (w, x, y, z) = (q[a + 3], q[a + 4], q[a + 5], q[a + 6]);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// Computes every descriptor; `trace` is the clip's aligned foot trace.
pub fn describe(
    robot: &Robot,
    replay: &mut Replay,
    qpos: &[Vec<f64>],
    fps: f64,
    trace: &FootTrace,
    contact_height: f64,
) -> Vec<Descriptor> {
    let mut out = Vec::with_capacity(130);
    let mut put = |group: &str, name: String, value: f64| {
        out.push(Descriptor { name, group: group.into(), value: if value.is_finite() { value } else { 0.0 } })
    };
    let t = qpos.len();
    let dur = (t as f64 / fps).max(1e-9);
    let a = robot.root_qpos_adr;

    // locomotion
    let hspeed: Vec<f64> = (1..t).map(|f| ((qpos[f][a] - qpos[f - 1][a]).hypot(qpos[f][a + 1] - qpos[f - 1][a + 1])) * fps).collect();
    let yaw_rate: Vec<f64> = (1..t)
        .map(|f| {
            let d = yaw(&qpos[f], a) - yaw(&qpos[f - 1], a);
            d.sin().atan2(d.cos()).abs() * fps
        })
        .collect();
    let heights: Vec<f64> = qpos.iter().map(|q| q[a + 2]).collect();
    put("locomotion", "root_speed_mean".into(), mean(&hspeed));
    put("locomotion", "root_speed_p90".into(), pct(&hspeed, 90.0));
    put("locomotion", "root_speed_max".into(), pct(&hspeed, 100.0));
    put("locomotion", "path_length_per_s".into(), hspeed.iter().sum::<f64>() / fps / dur);
    put("locomotion", "net_displacement".into(), (qpos[t - 1][a] - qpos[0][a]).hypot(qpos[t - 1][a + 1] - qpos[0][a + 1]));
    put("locomotion", "yaw_rate_mean".into(), mean(&yaw_rate));
    put("locomotion", "yaw_rate_p90".into(), pct(&yaw_rate, 90.0));
    put("locomotion", "root_height_range".into(), pct(&heights, 95.0) - pct(&heights, 5.0));

    // posture
    put("posture", "root_height_mean".into(), mean(&heights));
    for j in &robot.body_joints {
        let v: Vec<f64> = qpos.iter().map(|q| q[j.qpos_adr]).collect();
        put("posture", format!("mean_{}", j.name), mean(&v));
    }

    // gait
    let nf = trace.low.len();
    let contact: Vec<Vec<bool>> = (0..nf).map(|k| trace.low[k].iter().map(|&h| h < contact_height).collect()).collect();
    let all_in = (0..t).filter(|&f| (0..nf).all(|k| contact[k][f])).count() as f64 / t as f64;
    let none_in = (0..t).filter(|&f| (0..nf).all(|k| !contact[k][f])).count() as f64 / t as f64;
    let switches: usize = contact.iter().map(|c| c.windows(2).filter(|w| w[0] != w[1]).count()).sum();
    let lift: Vec<f64> = trace.low.iter().flatten().copied().collect();
    put("gait", "contact_switches_per_s".into(), switches as f64 / dur);
    put("gait", "all_feet_support_fraction".into(), all_in);
    put("gait", "flight_fraction".into(), none_in);
    put("gait", "partial_support_fraction".into(), 1.0 - all_in - none_in);
    put("gait", "foot_lift_mean".into(), mean(&lift));
    put("gait", "foot_lift_p90".into(), pct(&lift, 90.0));

    // workspace: wrists in the root's yaw frame
    let wrists: Vec<usize> = robot.effectors.iter().filter(|e| e.name.contains("wrist")).map(|e| e.site_id).collect();
    let wnames: Vec<String> = robot.effectors.iter().filter(|e| e.name.contains("wrist")).map(|e| e.name.clone()).collect();
    let mut pos = vec![[0.0; 3]; wrists.len()];
    let mut rel: Vec<Vec<[f64; 3]>> = vec![Vec::with_capacity(t); wrists.len()];
    for q in qpos {
        replay.site_positions(q, &wrists, &mut pos);
        let (s, c) = yaw(q, a).sin_cos();
        for (k, p) in pos.iter().enumerate() {
            let d = [p[0] - q[a], p[1] - q[a + 1], p[2] - q[a + 2]];
            rel[k].push([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]);
        }
    }
    for (k, n) in wnames.iter().enumerate() {
        for (ax, axn) in ["x", "y", "z"].iter().enumerate() {
            let v: Vec<f64> = rel[k].iter().map(|p| p[ax]).collect();
            put("workspace", format!("{n}_{axn}_mean"), mean(&v));
            put("workspace", format!("{n}_{axn}_range"), pct(&v, 95.0) - pct(&v, 5.0));
        }
    }

    // joint range and dynamics
    let mut joint_speed_sum = vec![0.0; t.saturating_sub(1)];
    for j in &robot.body_joints {
        let v: Vec<f64> = qpos.iter().map(|q| q[j.qpos_adr]).collect();
        put("joint_range", format!("range_{}", j.name), pct(&v, 95.0) - pct(&v, 5.0));
    }
    for j in &robot.body_joints {
        let sp: Vec<f64> = (1..t).map(|f| (qpos[f][j.qpos_adr] - qpos[f - 1][j.qpos_adr]).abs() * fps).collect();
        for (acc, s) in joint_speed_sum.iter_mut().zip(&sp) {
            *acc += s;
        }
        put("dynamics", format!("speed_{}", j.name), mean(&sp));
    }

    // periodicity
    put("periodicity", "root_speed".into(), periodicity(&hspeed, fps));
    put("periodicity", "joint_speed".into(), periodicity(&joint_speed_sum, fps));
    for k in 0..nf {
        put("periodicity", format!("foot{k}_height"), periodicity(&trace.low[k], fps));
    }

    // symmetry: profile joints named l_* / r_* are left/right counterparts
    let pair_of = |n: &str| robot.body_joints.iter().find(|j| n.strip_prefix("l_").is_some_and(|s| j.name.strip_prefix("r_") == Some(s)));
    let (mut ang, mut spd) = (Vec::new(), Vec::new());
    for l in &robot.body_joints {
        if let Some(r) = pair_of(&l.name) {
            ang.push(mean(&qpos.iter().map(|q| (q[l.qpos_adr].abs() - q[r.qpos_adr].abs()).abs()).collect::<Vec<_>>()));
            let s = |adr: usize| mean(&(1..t).map(|f| (qpos[f][adr] - qpos[f - 1][adr]).abs()).collect::<Vec<_>>()) * fps;
            spd.push(s(l.qpos_adr) - s(r.qpos_adr));
        }
    }
    put("symmetry", "joint_angle_asymmetry".into(), mean(&ang));
    put("symmetry", "joint_speed_left_minus_right".into(), mean(&spd));
    if rel.len() >= 2 {
        put(
            "symmetry",
            "wrist_height_left_minus_right".into(),
            mean(&rel[0].iter().zip(&rel[1]).map(|(p, q)| p[2] - q[2]).collect::<Vec<_>>()),
        );
    }
    if nf >= 2 {
        put("symmetry", "foot_lift_left_minus_right".into(), mean(&trace.low[0]) - mean(&trace.low[1]));
    }
    out
}

/// Mean body-joint speed (rad/s): the "dynamic" level used to rank near-duplicates.
pub fn dynamic_level(desc: &[Descriptor]) -> f64 {
    mean(&desc.iter().filter(|d| d.group == "dynamics").map(|d| d.value).collect::<Vec<_>>())
}
