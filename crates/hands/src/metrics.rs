//! Clip-level hand retargeting quality, robot against human, each in its own palm frame:
//!
//! - thumb-tip error: |d_robot − d_human| of the four thumb→fingertip distances (cm);
//! - direction error: angle between the robot's and the human's wrist→fingertip
//!   directions, over the fingers the robot hand has (degrees);
//! - pinch success: among (frame, finger) pairs where the human thumb–finger distance is
//!   under 1.5 cm, the fraction where the robot's is under 2 cm.

use crate::kinematics::{dot, norm, sub, HandFk, HandKinematics};
use crate::palm_frame::human_palm_frame;
use bodyhand_motion::canonical::{HandFrame, FINGERTIPS};

/// Human thumb–finger distance below which a frame counts as a pinch (m).
pub const PINCH_HUMAN_M: f64 = 0.015;
/// Robot thumb–finger distance below which a pinch counts as reproduced (m).
pub const PINCH_ROBOT_M: f64 = 0.02;

#[derive(Debug, Clone, Default)]
pub struct MetricsAccumulator {
    fk: HandFk,
    frames: usize,
    skipped: usize,
    tip_err_sum: f64,
    tip_err_max: f64,
    tip_err_n: usize,
    dir_err_sum: f64,
    dir_err_n: usize,
    pinch_frames: usize,
    pinch_ok: usize,
    pinch_gap_sum: f64,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClipMetrics {
    /// Hand-frames scored (one per hand per frame).
    pub hand_frames: usize,
    /// Hand-frames whose human keypoints were unusable (not scored).
    pub skipped_hand_frames: usize,
    /// Mean |robot − human| thumb→fingertip distance over all thumb–finger pairs (cm).
    pub thumb_tip_err_cm: f64,
    pub thumb_tip_err_max_cm: f64,
    /// Mean angle between robot and human wrist→fingertip directions (degrees).
    pub tip_direction_err_deg: f64,
    /// (frame, finger) pairs with a human pinch (< 1.5 cm).
    pub pinch_frames: usize,
    /// Fraction of them where the robot's thumb–finger distance is < 2 cm; None if none.
    pub pinch_success: Option<f64>,
    /// Mean robot thumb–finger distance over those pairs (cm).
    pub pinch_robot_gap_cm: Option<f64>,
}

impl MetricsAccumulator {
    /// Scores one hand-frame: the human hand and the robot joint targets produced for it.
    pub fn add(&mut self, kin: &HandKinematics, right: bool, human: &HandFrame, q: &[f64]) {
        let Ok(palm) = human_palm_frame(&human.keypoints, right) else {
            self.skipped += 1;
            return;
        };
        self.frames += 1;
        kin.forward(q, &mut self.fk, false);
        let human_tips: [[f64; 3]; 5] = std::array::from_fn(|f| palm.to_local(human.keypoints[FINGERTIPS[f]]));
        let robot_tips: [[f64; 3]; 5] = std::array::from_fn(|f| self.fk.fingers[f].tip);
        let wrist = kin.wrist();
        let present = kin.present();
        for f in (0..5).filter(|&f| present[f]) {
            let h = human_tips[f];
            let r = sub(robot_tips[f], wrist);
            let (nh, nr) = (norm(h), norm(r));
            if nh > 1e-9 && nr > 1e-9 {
                let c = (dot(h, r) / (nh * nr)).clamp(-1.0, 1.0);
                self.dir_err_sum += c.acos().to_degrees();
                self.dir_err_n += 1;
            }
            if f == 0 {
                continue;
            }
            let dh = norm(sub(human_tips[f], human_tips[0]));
            let dr = norm(sub(robot_tips[f], robot_tips[0]));
            let e = (dr - dh).abs();
            self.tip_err_sum += e;
            self.tip_err_max = self.tip_err_max.max(e);
            self.tip_err_n += 1;
            if dh < PINCH_HUMAN_M {
                self.pinch_frames += 1;
                self.pinch_gap_sum += dr;
                if dr < PINCH_ROBOT_M {
                    self.pinch_ok += 1;
                }
            }
        }
    }

    pub fn finish(&self) -> ClipMetrics {
        let mean = |s: f64, n: usize| if n == 0 { 0.0 } else { s / n as f64 };
        ClipMetrics {
            hand_frames: self.frames,
            skipped_hand_frames: self.skipped,
            thumb_tip_err_cm: 100.0 * mean(self.tip_err_sum, self.tip_err_n),
            thumb_tip_err_max_cm: 100.0 * self.tip_err_max,
            tip_direction_err_deg: mean(self.dir_err_sum, self.dir_err_n),
            pinch_frames: self.pinch_frames,
            pinch_success: (self.pinch_frames > 0).then(|| self.pinch_ok as f64 / self.pinch_frames as f64),
            pinch_robot_gap_cm: (self.pinch_frames > 0).then(|| 100.0 * self.pinch_gap_sum / self.pinch_frames as f64),
        }
    }
}
