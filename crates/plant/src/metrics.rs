//! The evaluation metrics of design.md §12.4-12.5 (Tables III and IV), each a plain function of
//! the robot's task-space state and the reference, plus the per-episode accumulator.
//!
//! Conventions: the wrist reference is the calibrated wrist targets, already expressed in
//! the robot's wrist-site convention (the calibration's fixed orientation offsets are the
//! frame alignment between human and robot wrists); inter-wrist quantities are the right
//! wrist in the left wrist's frame; within-hand thumb-to-fingertip distances compare the
//! robot's with the human's scaled by the hand-size ratio β; inter-hand fingertip distances
//! compare the robot's with those of the fingertip targets (the human's β-scaled
//! wrist-to-fingertip offsets at the calibrated wrists), so both inter-hand columns are
//! measured in the same calibrated space.
//!
//! Both fingertip columns run over the fingers the robot has ([`FingerSet`]): the
//! inter-hand one over the fingers both hands have, the thumb one over each other finger
//! of a hand with a thumb. Where there is no such pair (a hand-less robot) the column is
//! None: `null` in JSON, "n/a" in the tables, never a 0.

use crate::config::TerminationCause;
use crate::geometry::{dist, geodesic, inter_wrist, FingerSet, Mat3, RobotGeometry, V3};
use crate::pushes::KickTally;
use crate::reference::FrameGeometry;
use serde::{Deserialize, Serialize};

/// Horizontal root position error (m).
pub fn root_xy_error(robot: V3, reference: V3) -> f64 {
    ((robot[0] - reference[0]).powi(2) + (robot[1] - reference[1]).powi(2)).sqrt()
}

/// Root orientation error (deg), geodesic on SO(3).
pub fn root_orientation_error_deg(robot: &Mat3, reference: &Mat3) -> f64 {
    geodesic(robot, reference).to_degrees()
}

/// Inter-wrist relative position error (m) and relative rotation error (deg).
pub fn inter_wrist_errors(robot_pos: &[V3; 2], robot_rot: &[Mat3; 2], ref_pos: &[V3; 2], ref_rot: &[Mat3; 2]) -> (f64, f64) {
    let (pr, rr) = inter_wrist(robot_pos, robot_rot);
    let (pt, rt) = inter_wrist(ref_pos, ref_rot);
    ((pr - pt).norm(), geodesic(&rr, &rt).to_degrees())
}

/// Mean over the fingers both hands have of |robot − target| corresponding left/right
/// fingertip distance (m); None when the hands share no finger.
pub fn interhand_tip_error(robot_tips: &[[V3; 5]; 2], tip_targets: &[[V3; 5]; 2], fingers: &FingerSet) -> Option<f64> {
    let n = fingers.shared().count();
    (n > 0).then(|| {
        fingers.shared().map(|f| (dist(robot_tips[0][f], robot_tips[1][f]) - dist(tip_targets[0][f], tip_targets[1][f])).abs()).sum::<f64>()
            / n as f64
    })
}

/// Mean over the thumb pairs (each other finger of a hand with a thumb, both hands) of
/// |robot − β·human| thumb-to-fingertip distance (m); None without a thumb pair.
pub fn thumb_tip_error(robot_tips: &[[V3; 5]; 2], human_thumb_dist: &[[f64; 4]; 2], fingers: &FingerSet) -> Option<f64> {
    let n = fingers.thumb_pairs().count();
    if n == 0 {
        return None;
    }
    let mut s = 0.0;
    for (h, f) in fingers.thumb_pairs() {
        s += (dist(robot_tips[h][0], robot_tips[h][f]) - human_thumb_dist[h][f - 1]).abs();
    }
    Some(s / n as f64)
}

/// Raw residual saturation of one tick: entries with |tanh(u)| > 0.99 among the active channels.
pub fn saturated_channels(u: &[f32], active: &[bool]) -> usize {
    u.iter().zip(active).filter(|(x, a)| **a && (**x as f64).tanh().abs() > 0.99).count()
}

/// The per-frame values behind the Table III columns (m, deg), as the accumulator
/// averages them; recordings plot them frame by frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameErrors {
    pub root_xy_m: f64,
    pub root_ori_rad: f64,
    pub wrist_dist_m: f64,
    pub wrist_rot_deg: f64,
    /// None: no fingertip pair to compare (see the module doc).
    pub interhand_tips_m: Option<f64>,
    pub thumb_tips_m: Option<f64>,
}

impl FrameErrors {
    pub fn of(robot: &RobotGeometry, reference: &FrameGeometry, human_thumb_dist: &[[f64; 4]; 2]) -> FrameErrors {
        let (wrist_dist_m, wrist_rot_deg) =
            inter_wrist_errors(&robot.wrist_pos, &robot.wrist_rot, &reference.wrist_pos, &reference.wrist_rot);
        FrameErrors {
            root_xy_m: root_xy_error(robot.root_pos, reference.root_pos),
            root_ori_rad: geodesic(&robot.root_rot, &reference.root_rot),
            wrist_dist_m,
            wrist_rot_deg,
            interhand_tips_m: interhand_tip_error(&robot.tips, &reference.tip_targets, &robot.fingers),
            thumb_tips_m: thumb_tip_error(&robot.tips, human_thumb_dist, &robot.fingers),
        }
    }

    /// (name, value) in the `eval --json` units (m, deg, cm); None where N/A.
    pub fn named(&self) -> [(&'static str, Option<f64>); 6] {
        [
            ("root_xy_m", Some(self.root_xy_m)),
            ("root_ori_deg", Some(self.root_ori_rad.to_degrees())),
            ("wrist_dist_cm", Some(100.0 * self.wrist_dist_m)),
            ("wrist_rot_deg", Some(self.wrist_rot_deg)),
            ("interhand_tips_cm", self.interhand_tips_m.map(|x| 100.0 * x)),
            ("thumb_tips_cm", self.thumb_tips_m.map(|x| 100.0 * x)),
        ]
    }
}

/// Table III columns for one episode (frame means), and the tracking columns of Table IV.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct EpisodeMetrics {
    pub root_xy_m: f64,
    pub root_ori_deg: f64,
    pub wrist_dist_cm: f64,
    pub wrist_rot_deg: f64,
    /// None where the robot has no fingertip pair to compare (a hand-less robot).
    pub interhand_tips_cm: Option<f64>,
    pub thumb_tips_cm: Option<f64>,
    /// None where no residual channel is active (Residual Off).
    pub raw_sat_pct: Option<f64>,
    /// The episode reached the end of its motion without a termination.
    pub success: bool,
    /// Mean distal-site position error of the body over the robot height.
    pub body_pos_err_per_height: f64,
    /// Mean root orientation error (rad).
    pub root_ori_rad: f64,
    /// Mean per-joint position error over the key points (root, head, wrists, ankles):
    /// in the world, and relative to the root (mm).
    pub mpjpe_global_mm: f64,
    pub mpjpe_local_mm: f64,
    /// The episode ended in a termination (a fall or a lost track).
    pub fell: bool,
    /// Which termination ended it.
    #[serde(default)]
    pub termination: Option<TerminationCause>,
    pub frames: usize,
    /// The root kicks of `eval --pushes` and the ending that followed one, if any.
    #[serde(default)]
    pub kicks: KickTally,
}

/// Early endings by [`TerminationCause`] (the `eval --json` `terminations` object).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(default)]
pub struct TerminationCounts {
    pub root_height: usize,
    pub distal_height: usize,
    pub root_position: usize,
    pub anchor_tilt: usize,
    pub diverged: usize,
}

impl TerminationCounts {
    pub fn of(cause: Option<TerminationCause>) -> TerminationCounts {
        let mut c = TerminationCounts::default();
        if let Some(cause) = cause {
            *c.get_mut(cause) += 1;
        }
        c
    }

    pub fn get(&self, cause: TerminationCause) -> usize {
        match cause {
            TerminationCause::RootHeight => self.root_height,
            TerminationCause::DistalHeight => self.distal_height,
            TerminationCause::RootPosition => self.root_position,
            TerminationCause::AnchorTilt => self.anchor_tilt,
            TerminationCause::Diverged => self.diverged,
        }
    }

    fn get_mut(&mut self, cause: TerminationCause) -> &mut usize {
        match cause {
            TerminationCause::RootHeight => &mut self.root_height,
            TerminationCause::DistalHeight => &mut self.distal_height,
            TerminationCause::RootPosition => &mut self.root_position,
            TerminationCause::AnchorTilt => &mut self.anchor_tilt,
            TerminationCause::Diverged => &mut self.diverged,
        }
    }

    pub fn sum(items: impl IntoIterator<Item = TerminationCounts>) -> TerminationCounts {
        let mut total = TerminationCounts::default();
        for c in items {
            for cause in TerminationCause::ALL {
                *total.get_mut(cause) += c.get(cause);
            }
        }
        total
    }
}

#[derive(Debug, Clone, Default)]
pub struct MetricAccumulator {
    n: usize,
    root_xy: f64,
    root_ori: f64,
    wrist_dist: f64,
    wrist_rot: f64,
    tips: f64,
    tips_frames: usize,
    thumb: f64,
    thumb_frames: usize,
    body_pos: f64,
    mpjpe_global: f64,
    mpjpe_local: f64,
    sat: usize,
    sat_den: usize,
}

impl MetricAccumulator {
    pub fn add(&mut self, robot: &RobotGeometry, reference: &FrameGeometry, human_thumb_dist: &[[f64; 4]; 2], height: f64) {
        self.n += 1;
        let e = FrameErrors::of(robot, reference, human_thumb_dist);
        self.root_xy += e.root_xy_m;
        self.root_ori += e.root_ori_rad;
        self.wrist_dist += e.wrist_dist_m;
        self.wrist_rot += e.wrist_rot_deg;
        if let Some(x) = e.interhand_tips_m {
            self.tips += x;
            self.tips_frames += 1;
        }
        if let Some(x) = e.thumb_tips_m {
            self.thumb += x;
            self.thumb_frames += 1;
        }
        self.body_pos += (0..5).map(|i| dist(robot.distal[i], reference.ref_distal[i])).sum::<f64>() / 5.0 / height;
        let rel = |p: V3, root: V3| [p[0] - root[0], p[1] - root[1], p[2] - root[2]];
        let global = dist(robot.root_pos, reference.root_pos) + (0..5).map(|i| dist(robot.distal[i], reference.ref_distal[i])).sum::<f64>();
        let local =
            (0..5).map(|i| dist(rel(robot.distal[i], robot.root_pos), rel(reference.ref_distal[i], reference.root_pos))).sum::<f64>();
        self.mpjpe_global += global / 6.0;
        // The root itself is at zero in the root-relative frame: it counts, with no error.
        self.mpjpe_local += local / 6.0;
    }

    pub fn add_saturation(&mut self, saturated: usize, active: usize) {
        self.sat += saturated;
        self.sat_den += active;
    }

    /// `success`: reached the motion's end untouched; `fell`: ended by a termination,
    /// for `termination` (None where unknown).
    pub fn finish(&self, success: bool, fell: bool, termination: Option<TerminationCause>) -> EpisodeMetrics {
        let n = self.n.max(1) as f64;
        EpisodeMetrics {
            root_xy_m: self.root_xy / n,
            root_ori_deg: (self.root_ori / n).to_degrees(),
            wrist_dist_cm: 100.0 * self.wrist_dist / n,
            wrist_rot_deg: self.wrist_rot / n,
            interhand_tips_cm: (self.tips_frames > 0).then(|| 100.0 * self.tips / self.tips_frames as f64),
            thumb_tips_cm: (self.thumb_frames > 0).then(|| 100.0 * self.thumb / self.thumb_frames as f64),
            raw_sat_pct: (self.sat_den > 0).then(|| 100.0 * self.sat as f64 / self.sat_den as f64),
            success,
            body_pos_err_per_height: self.body_pos / n,
            root_ori_rad: self.root_ori / n,
            mpjpe_global_mm: 1000.0 * self.mpjpe_global / n,
            mpjpe_local_mm: 1000.0 * self.mpjpe_local / n,
            fell,
            termination,
            frames: self.n,
            kicks: KickTally::default(),
        }
    }
}

impl EpisodeMetrics {
    pub fn to_aggregate(&self) -> AggregateMetrics {
        AggregateMetrics {
            root_xy_m: self.root_xy_m,
            root_ori_deg: self.root_ori_deg,
            wrist_dist_cm: self.wrist_dist_cm,
            wrist_rot_deg: self.wrist_rot_deg,
            interhand_tips_cm: self.interhand_tips_cm,
            thumb_tips_cm: self.thumb_tips_cm,
            raw_sat_pct: self.raw_sat_pct,
            success_rate: if self.success { 1.0 } else { 0.0 },
            tracking_success: if self.success { 1.0 } else { 0.0 },
            body_pos_err_per_height: self.body_pos_err_per_height,
            root_ori_rad: self.root_ori_rad,
            mpjpe_global_mm: self.mpjpe_global_mm,
            mpjpe_local_mm: self.mpjpe_local_mm,
            falls: self.fell as usize,
            terminations: TerminationCounts::of(self.termination),
            minutes: self.frames as f64 * crate::reward::CONTROL_DT / 60.0,
            falls_per_min: if self.frames > 0 {
                self.fell as usize as f64 / (self.frames as f64 * crate::reward::CONTROL_DT / 60.0)
            } else {
                0.0
            },
            episodes: 1,
            kicks: self.kicks,
        }
    }
}

/// Equal-weight mean of aggregates (replicas within a motion, then motions within a
/// regime or overall: motion-equal aggregation). `episodes` sums.
pub fn mean_aggregates(items: &[AggregateMetrics]) -> AggregateMetrics {
    let n = items.len().max(1) as f64;
    let m = |f: fn(&AggregateMetrics) -> f64| items.iter().map(f).sum::<f64>() / n;
    // Columns that may be N/A: the mean of the items that have them (None if none does).
    let mo = |f: fn(&AggregateMetrics) -> Option<f64>| {
        let k = items.iter().filter_map(f).count();
        (k > 0).then(|| items.iter().filter_map(f).sum::<f64>() / k as f64)
    };
    let sats: Vec<f64> = items.iter().filter_map(|e| e.raw_sat_pct).collect();
    // Falls per minute pool the time: total falls over total simulated minutes.
    let falls: usize = items.iter().map(|e| e.falls).sum();
    let minutes: f64 = items.iter().map(|e| e.minutes).sum();
    AggregateMetrics {
        root_xy_m: m(|e| e.root_xy_m),
        root_ori_deg: m(|e| e.root_ori_deg),
        wrist_dist_cm: m(|e| e.wrist_dist_cm),
        wrist_rot_deg: m(|e| e.wrist_rot_deg),
        interhand_tips_cm: mo(|e| e.interhand_tips_cm),
        thumb_tips_cm: mo(|e| e.thumb_tips_cm),
        raw_sat_pct: (!sats.is_empty()).then(|| sats.iter().sum::<f64>() / sats.len() as f64),
        success_rate: m(|e| e.success_rate),
        tracking_success: m(|e| e.tracking_success),
        body_pos_err_per_height: m(|e| e.body_pos_err_per_height),
        root_ori_rad: m(|e| e.root_ori_rad),
        mpjpe_global_mm: m(|e| e.mpjpe_global_mm),
        mpjpe_local_mm: m(|e| e.mpjpe_local_mm),
        falls,
        terminations: TerminationCounts::sum(items.iter().map(|e| e.terminations)),
        minutes,
        falls_per_min: if minutes > 0.0 { falls as f64 / minutes } else { 0.0 },
        episodes: items.iter().map(|e| e.episodes).sum(),
        kicks: KickTally::sum(items.iter().map(|e| e.kicks)),
    }
}

/// Motion-equal aggregate (the `eval --json` keys).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct AggregateMetrics {
    pub root_xy_m: f64,
    pub root_ori_deg: f64,
    pub wrist_dist_cm: f64,
    pub wrist_rot_deg: f64,
    /// None where the robot has no fingertip pair to compare (a hand-less robot).
    pub interhand_tips_cm: Option<f64>,
    pub thumb_tips_cm: Option<f64>,
    pub raw_sat_pct: Option<f64>,
    pub success_rate: f64,
    /// Share of episodes that tracked their motion to the end (= success_rate; the
    /// tracking benchmark's name).
    pub tracking_success: f64,
    pub body_pos_err_per_height: f64,
    pub root_ori_rad: f64,
    pub mpjpe_global_mm: f64,
    pub mpjpe_local_mm: f64,
    pub falls: usize,
    /// The falls by what ended them.
    #[serde(default)]
    pub terminations: TerminationCounts,
    /// Simulated minutes.
    pub minutes: f64,
    pub falls_per_min: f64,
    pub episodes: usize,
    /// Every episode's kicks pooled (`eval --pushes`; zero without).
    #[serde(default)]
    pub kicks: KickTally,
}
