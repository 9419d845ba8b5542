//! Stage: transient IK repair. A body-joint change above the threshold between two
//! frames that also stands out from that joint's own motion around it (more than
//! `spike_ratio` times its local median change) is an event: a spike or step
//! discontinuity such as an IK branch switch. Sustained fast motion, where every
//! change nearby is as large, is left to the quality stage's joint-speed limit. Nearby
//! events form a window. Windows that touch at most `max_joints` joints of one
//! kinematic chain are rebuilt by cubic Hermite interpolation from the clean frames
//! around them (at a clip edge, by extrapolating the clean side), then the whole clip
//! is rechecked. Wider, longer or failed windows reject the clip.

use crate::config::RepairConfig;
use crate::record::{Decision, Verdict};
use bodyhand_robot::Robot;

pub const STAGE: &str = "repair";

/// The body joints with their place in the kinematic tree (from the MJCF).
pub struct Chains {
    /// Per body joint: (name, qpos address, body id).
    joints: Vec<(String, usize, usize)>,
    /// Per body joint: its position range (rad), which a rebuilt window respects.
    ranges: Vec<[f64; 2]>,
    parent: Vec<usize>,
}

impl Chains {
    pub fn new(robot: &Robot) -> Chains {
        let m = &robot.model;
        let joints = robot.body_joints.iter().map(|j| (j.name.clone(), j.qpos_adr, m.jnt_bodyid()[j.joint_id] as usize)).collect();
        let ranges = robot.body_joints.iter().map(|j| [j.range[0], j.range[1]]).collect();
        let parent = m.body_parentid().iter().map(|&p| p as usize).collect();
        Chains { joints, ranges, parent }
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

/// What the detector found in a trajectory.
struct Events {
    /// (transition index i: change from frame i-1 to i, joint index) of every event.
    list: Vec<(usize, usize)>,
    max_step: f64,
    /// Changes above the threshold that were sustained motion, not events.
    sustained: usize,
}

/// Median of `v` (reordered in place); 0 when empty.
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

fn events(qpos: &[Vec<f64>], chains: &Chains, thr: f64, half_window: usize, ratio: f64) -> Events {
    let n = qpos.len();
    let mut out = Events { list: Vec::new(), max_step: 0.0, sustained: 0 };
    let mut local = Vec::with_capacity(2 * half_window);
    for i in 1..n {
        for (j, (_, adr, _)) in chains.joints.iter().enumerate() {
            let step = |k: usize| (qpos[k][*adr] - qpos[k - 1][*adr]).abs();
            let d = step(i);
            out.max_step = out.max_step.max(d);
            if d <= thr {
                continue;
            }
            local.clear();
            local.extend((i.saturating_sub(half_window).max(1)..=(i + half_window).min(n - 1)).filter(|&k| k != i).map(step));
            if d > ratio * median(&mut local) {
                out.list.push((i, j));
            } else {
                out.sustained += 1;
            }
        }
    }
    out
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
fn interpolate(qpos: &mut [Vec<f64>], adr: usize, range: [f64; 2], a: usize, b: usize) {
    let n = qpos.len();
    let (p0, p1) = (qpos[a][adr], qpos[b][adr]);
    let m0 = if a > 0 { p0 - qpos[a - 1][adr] } else { 0.0 };
    let m1 = if b + 1 < n { qpos[b + 1][adr] - p1 } else { 0.0 };
    let len = (b - a) as f64;
    for (f, row) in qpos.iter_mut().enumerate().take(b).skip(a + 1) {
        let u = (f - a) as f64 / len;
        let (u2, u3) = (u * u, u * u * u);
        let v = (2.0 * u3 - 3.0 * u2 + 1.0) * p0 + (u3 - 2.0 * u2 + u) * len * m0 + (-2.0 * u3 + 3.0 * u2) * p1 + (u3 - u2) * len * m1;
        row[adr] = v.clamp(range[0], range[1]);
    }
}

/// A window at a clip edge has clean frames on one side only: frames `from..to`
/// (exclusive) are rebuilt from the clean frame `anchor` at the velocity of the clean
/// frames beyond it.
fn extrapolate(qpos: &mut [Vec<f64>], adr: usize, range: [f64; 2], anchor: usize, from: usize, to: usize) {
    let n = qpos.len();
    let p = qpos[anchor][adr];
    let v = if anchor < from {
        if anchor > 0 {
            p - qpos[anchor - 1][adr]
        } else {
            0.0
        }
    } else if anchor + 1 < n {
        qpos[anchor][adr] - qpos[anchor + 1][adr]
    } else {
        0.0
    };
    for (f, row) in qpos.iter_mut().enumerate().take(to).skip(from) {
        row[adr] = (p + v * f.abs_diff(anchor) as f64).clamp(range[0], range[1]);
    }
}

/// Detects and repairs transients in place. Returns the decision and the frames changed.
pub fn repair(qpos: &mut [Vec<f64>], fps: f64, chains: &Chains, cfg: &RepairConfig) -> (Decision, Vec<usize>) {
    let thr = step_threshold(cfg, fps);
    let half_window = ((cfg.spike_window_s * fps).round() as usize).max(1);
    let ev = events(qpos, chains, thr, half_window, cfg.spike_ratio);
    let mut figures = vec![
        ("threshold_rad", thr),
        ("max_step_rad", ev.max_step),
        ("events", ev.list.len() as f64),
        ("sustained_fast_steps", ev.sustained as f64),
    ];
    if ev.list.is_empty() {
        return (Decision::new(STAGE, Verdict::Kept, "ok", &figures), Vec::new());
    }
    let gap = ((cfg.merge_gap_s * fps).round() as usize).max(1);
    let max_len = ((cfg.max_window_s * fps).round() as usize).max(1);
    let ws = windows(&ev.list, gap);
    figures.push(("windows", ws.len() as f64));
    let widest = ws.iter().map(|w| w.joints.len()).max().unwrap_or(0);
    figures.push(("max_joints_in_window", widest as f64));
    for w in &ws {
        let one_chain = w.joints.iter().all(|&a| w.joints.iter().all(|&b| chains.same_chain(a, b)));
        let hard = w.joints.len() > cfg.max_joints || !one_chain || w.last - w.first + 1 > max_len;
        if hard {
            figures.push(("hard_window_frames", (w.last - w.first + 1) as f64));
            figures.push(("hard_window_joints", w.joints.len() as f64));
            figures.push(("hard_window_first_frame", w.first as f64));
            let why = if one_chain { "hard_event" } else { "hard_event_multi_chain" };
            return (Decision::new(STAGE, Verdict::Rejected, why, &figures), Vec::new());
        }
    }
    let n = qpos.len();
    let mut changed = Vec::new();
    let mut edge_windows = 0usize;
    for w in &ws {
        // transition i changes frame i-1 to i, so frames first-1..=last are suspect
        let start_edge = w.first < 1 + cfg.pad_frames;
        let end_edge = w.last + cfg.pad_frames > n - 1;
        let a = w.first.saturating_sub(1 + cfg.pad_frames);
        let b = (w.last + cfg.pad_frames).min(n - 1);
        if start_edge && end_edge {
            figures.push(("hard_window_frames", (w.last - w.first + 1) as f64));
            return (Decision::new(STAGE, Verdict::Rejected, "hard_event", &figures), Vec::new());
        }
        edge_windows += (start_edge || end_edge) as usize;
        for &j in &w.joints {
            let (adr, range) = (chains.joints[j].1, chains.ranges[j]);
            if start_edge {
                extrapolate(qpos, adr, range, b, 0, b);
            } else if end_edge {
                extrapolate(qpos, adr, range, a, a + 1, n);
            } else {
                interpolate(qpos, adr, range, a, b);
            }
        }
        changed.extend(if start_edge {
            0..b
        } else if end_edge {
            a + 1..n
        } else {
            a + 1..b
        });
    }
    if edge_windows > 0 {
        figures.push(("edge_windows", edge_windows as f64));
    }
    let after = events(qpos, chains, thr, half_window, cfg.spike_ratio);
    figures.push(("max_step_after_rad", after.max_step));
    figures.push(("repaired_frames", changed.len() as f64));
    if !after.list.is_empty() {
        figures.push(("events_after", after.list.len() as f64));
        return (Decision::new(STAGE, Verdict::Rejected, "failed_repair", &figures), Vec::new());
    }
    (Decision::new(STAGE, Verdict::Repaired, "transient_repaired", &figures), changed)
}
