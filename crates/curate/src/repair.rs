//! Stage: transient IK repair. A body-joint change above the threshold between two
//! frames is an event (an IK branch switch); nearby events form a window. Windows that
//! touch at most `max_joints` joints of one kinematic chain are rebuilt by cubic Hermite
//! interpolation from the clean frames around them, then the whole clip is rechecked.
//! Wider, longer or failed windows reject the clip.

use crate::config::RepairConfig;
use crate::record::{Decision, Verdict};
use bodyhand_robot::Robot;

pub const STAGE: &str = "repair";

/// The body joints with their place in the kinematic tree (from the MJCF).
pub struct Chains {
    /// Per body joint: (name, qpos address, body id).
    joints: Vec<(String, usize, usize)>,
    parent: Vec<usize>,
}

impl Chains {
    pub fn new(robot: &Robot) -> Chains {
        let m = &robot.model;
        let joints = robot.body_joints.iter().map(|j| (j.name.clone(), j.qpos_adr, m.jnt_bodyid()[j.joint_id] as usize)).collect();
        let parent = m.body_parentid().iter().map(|&p| p as usize).collect();
        Chains { joints, parent }
    }

    fn ancestor_or_self(&self, a: usize, mut b: usize) -> bool {
        loop {
            if a == b {
                return true;
            }
            if b == 0 {
                return false;
            }
            b = self.parent[b];
        }
    }

    /// Two body joints lie on one chain when one's body is an ancestor of the other's.
    pub fn same_chain(&self, i: usize, j: usize) -> bool {
        let (a, b) = (self.joints[i].2, self.joints[j].2);
        self.ancestor_or_self(a, b) || self.ancestor_or_self(b, a)
    }

    pub fn len(&self) -> usize {
        self.joints.len()
    }

    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    pub fn name(&self, i: usize) -> &str {
        &self.joints[i].0
    }
}

/// Per-frame change threshold (rad) at `fps`.
pub fn step_threshold(cfg: &RepairConfig, fps: f64) -> f64 {
    cfg.step_deg.to_radians() * cfg.reference_fps / fps
}

/// (transition index i: change from frame i-1 to i, joint index) of every event.
fn events(qpos: &[Vec<f64>], chains: &Chains, thr: f64) -> (Vec<(usize, usize)>, f64) {
    let mut ev = Vec::new();
    let mut max_step = 0.0f64;
    for i in 1..qpos.len() {
        for (j, (_, adr, _)) in chains.joints.iter().enumerate() {
            let d = (qpos[i][*adr] - qpos[i - 1][*adr]).abs();
            max_step = max_step.max(d);
            if d > thr {
                ev.push((i, j));
            }
        }
    }
    (ev, max_step)
}

struct Window {
    first: usize,
    last: usize,
    joints: Vec<usize>,
}

fn windows(ev: &[(usize, usize)], gap: usize) -> Vec<Window> {
    let mut out: Vec<Window> = Vec::new();
    for &(i, j) in ev {
        match out.last_mut() {
            Some(w) if i <= w.last + gap => {
                w.last = i;
                if !w.joints.contains(&j) {
                    w.joints.push(j);
                }
            }
            _ => out.push(Window { first: i, last: i, joints: vec![j] }),
        }
    }
    out
}

/// Cubic Hermite over frames a+1..b-1 of qpos[.][adr], tangents from the frames outside.
fn interpolate(qpos: &mut [Vec<f64>], adr: usize, a: usize, b: usize) {
    let n = qpos.len();
    let (p0, p1) = (qpos[a][adr], qpos[b][adr]);
    let m0 = if a > 0 { p0 - qpos[a - 1][adr] } else { 0.0 };
    let m1 = if b + 1 < n { qpos[b + 1][adr] - p1 } else { 0.0 };
    let len = (b - a) as f64;
    for (f, row) in qpos.iter_mut().enumerate().take(b).skip(a + 1) {
        let u = (f - a) as f64 / len;
        let (u2, u3) = (u * u, u * u * u);
        row[adr] = (2.0 * u3 - 3.0 * u2 + 1.0) * p0 + (u3 - 2.0 * u2 + u) * len * m0 + (-2.0 * u3 + 3.0 * u2) * p1 + (u3 - u2) * len * m1;
    }
}

/// Detects and repairs transients in place. Returns the decision and the frames changed.
pub fn repair(qpos: &mut [Vec<f64>], fps: f64, chains: &Chains, cfg: &RepairConfig) -> (Decision, Vec<usize>) {
    let thr = step_threshold(cfg, fps);
    let (ev, max_step) = events(qpos, chains, thr);
    let mut figures = vec![("threshold_rad", thr), ("max_step_rad", max_step), ("events", ev.len() as f64)];
    if ev.is_empty() {
        return (Decision::new(STAGE, Verdict::Kept, "ok", &figures), Vec::new());
    }
    let gap = ((cfg.merge_gap_s * fps).round() as usize).max(1);
    let max_len = ((cfg.max_window_s * fps).round() as usize).max(1);
    let ws = windows(&ev, gap);
    figures.push(("windows", ws.len() as f64));
    let widest = ws.iter().map(|w| w.joints.len()).max().unwrap_or(0);
    figures.push(("max_joints_in_window", widest as f64));
    for w in &ws {
        let one_chain = w.joints.iter().all(|&a| w.joints.iter().all(|&b| chains.same_chain(a, b)));
        let hard = w.joints.len() > cfg.max_joints || !one_chain || w.last - w.first + 1 > max_len;
        if hard {
            figures.push(("hard_window_frames", (w.last - w.first + 1) as f64));
            figures.push(("hard_window_joints", w.joints.len() as f64));
            let why = if one_chain { "hard_event" } else { "hard_event_multi_chain" };
            return (Decision::new(STAGE, Verdict::Rejected, why, &figures), Vec::new());
        }
    }
    let n = qpos.len();
    let mut changed = Vec::new();
    for w in &ws {
        let a = w.first.saturating_sub(1 + cfg.pad_frames);
        let b = (w.last + cfg.pad_frames).min(n - 1);
        for &j in &w.joints {
            interpolate(qpos, chains.joints[j].1, a, b);
        }
        changed.extend(a + 1..b);
    }
    let (left, max_after) = events(qpos, chains, thr);
    figures.push(("max_step_after_rad", max_after));
    figures.push(("repaired_frames", changed.len() as f64));
    if !left.is_empty() {
        figures.push(("events_after", left.len() as f64));
        return (Decision::new(STAGE, Verdict::Rejected, "failed_repair", &figures), Vec::new());
    }
    (Decision::new(STAGE, Verdict::Repaired, "transient_repaired", &figures), changed)
}
