//! A reference clip made ready for the plant: everything the frozen command generators
//! and the action gate produce from the human reference, computed once per clip at the
//! 50 Hz control rate.
//!
//! In: a retargeted (usually curated) clip, the robot, the hand and gate configurations.
//! Out: per control frame the human frame, the retargeted robot posture q_ref and its
//! velocity, the DexPilot hand command q^H, the
//! action-gate multipliers, the reward gates, and the task-space reference geometry
//! (root, calibrated wrist targets, fingertip targets at the calibrated wrists, FK of the
//! reference posture).
//!
//! The generators are frozen and depend on the human reference alone, so running them
//! here once is exactly what running them inside every control step from the clip's
//! first frame would produce; the live runtime builds the same frames online
//! (`live_reference`). The body tracker reads the robot's state, so it runs in the
//! controller (`control`), not here.

use crate::error::PlantError;
use crate::geometry::{dist, quat_to_mat, FingerSet, Mat3, V3};
use bodyhand_calibrate::EffectorTarget;
use bodyhand_coordination::{gate_clip, reward_gates, GateConfig, GateMultipliers, RewardGates};
use bodyhand_hands::{BimanualRetargeter, HandsConfig, StepReport};
use bodyhand_motion::canonical::{HandFrame, HumanFrame, FINGERTIPS};
use bodyhand_motion::ops;
use bodyhand_motion::timing::{CONTROL_DT, CONTROL_HZ};
use bodyhand_retarget::RetargetedClip;
use bodyhand_robot::mj::{MjData, MjModel};
use bodyhand_robot::{Robot, NO_SITE};
use std::sync::Arc;

/// The robot sites the plant reads every step, resolved once from the profile.
#[derive(Debug, Clone)]
pub struct PlantSites {
    pub head: usize,
    pub left_wrist: usize,
    pub right_wrist: usize,
    pub left_ankle: usize,
    pub right_ankle: usize,
    /// [hand][finger]: thumb, index, middle, ring, little; hand 0 = left.
    /// [`bodyhand_robot::NO_SITE`] where the robot has no such hand or finger.
    pub tips: [[usize; 5]; 2],
    /// Which fingertips the robot has (from `tips`).
    pub fingers: FingerSet,
}

impl PlantSites {
    pub fn new(robot: &Robot) -> Result<PlantSites, PlantError> {
        let eff = |name: &str| {
            robot
                .effectors
                .iter()
                .find(|e| e.name == name)
                .map(|e| e.site_id)
                .ok_or_else(|| PlantError::Effector { profile: robot.profile_path.clone(), name: name.to_string() })
        };
        // Any hands the profile declares (none, one or two; 3 to 5 fingers each): the
        // fingertip terms run over the fingers that are there.
        let hand = |side: &str| robot.hands.iter().find(|h| h.side == side).map(|h| h.tip_sites).unwrap_or([NO_SITE; 5]);
        let tips = [hand("left"), hand("right")];
        Ok(PlantSites {
            head: eff("head")?,
            left_wrist: eff("left_wrist")?,
            right_wrist: eff("right_wrist")?,
            left_ankle: eff("left_ankle")?,
            right_ankle: eff("right_ankle")?,
            fingers: FingerSet::of_sites(&tips),
            tips,
        })
    }

    /// The distal sites whose height errors terminate an episode.
    pub fn distal(&self) -> [usize; 5] {
        [self.head, self.left_wrist, self.right_wrist, self.left_ankle, self.right_ankle]
    }
}

/// Task-space reference of one control frame.
#[derive(Debug, Clone, Copy)]
pub struct FrameGeometry {
    pub root_pos: V3,
    pub root_rot: Mat3,
    /// Calibrated wrist targets (robot-site conventions: the calibration's fixed
    /// orientation offsets are the frame alignment between human and robot wrists).
    pub wrist_pos: [V3; 2],
    pub wrist_rot: [Mat3; 2],
    /// Fingertip targets (world), [hand][finger]: the human's wrist-to-fingertip
    /// offsets scaled by the hand-size ratio β and placed at the calibrated wrist
    /// targets. They put the inter-hand fingertip relation in the same calibrated space
    /// as the inter-wrist one; against the raw human fingertips, tracking the calibrated
    /// (compressed) wrists better would make the fingertip relation worse.
    pub tip_targets: [[V3; 5]; 2],
    /// Distal sites of the reference posture (FK of q_ref with q^H): head, wrists, ankles.
    pub ref_distal: [V3; 5],
}

pub struct PlantReference {
    pub name: String,
    pub regime: Option<String>,
    pub seed_source: String,
    pub human: Vec<HumanFrame>,
    pub q_ref: Vec<Vec<f64>>,
    pub qvel_ref: Vec<Vec<f64>>,
    pub q_hand: Vec<Vec<f64>>,
    pub gate: Vec<GateMultipliers>,
    pub reward_gates: Vec<RewardGates>,
    pub geometry: Vec<FrameGeometry>,
    /// Human within-hand thumb-to-finger distances scaled to the robot hand (β), [hand][finger-1].
    pub human_thumb_dist: Vec<[[f64; 4]; 2]>,
}

impl PlantReference {
    pub fn frames(&self) -> usize {
        self.q_ref.len()
    }

    pub fn build(
        robot: &Robot,
        sites: &PlantSites,
        hands_cfg: Option<&HandsConfig>,
        gate_cfg: &GateConfig,
        clip: &RetargetedClip,
    ) -> Result<PlantReference, PlantError> {
        let human50 =
            ops::resample(&clip.human, CONTROL_HZ).map_err(|source| PlantError::Resample { clip: clip.meta.name.clone(), source })?;
        let t = clip.qpos_50hz.len().min(human50.frames.len());
        if t < 30 {
            return Err(PlantError::ClipTooShort { clip: clip.meta.name.clone(), frames: t });
        }
        let human: Vec<HumanFrame> = human50.frames[..t].to_vec();
        let q_ref: Vec<Vec<f64>> = clip.qpos_50hz[..t].to_vec();
        let qvel_ref = finite_difference_qvel(robot, &q_ref, CONTROL_DT);
        let q_hand = hand_commands(robot, hands_cfg, &human)?;
        let gate = gate_clip(gate_cfg, &human).iter().map(|g| g.multipliers()).collect();
        let rg = human.iter().map(|f| reward_gates(&gate_cfg.reward_gates, f)).collect();

        // Calibrated wrist targets, sampled at the control times.
        // `meta.effectors` names the root row too; `CalibratedTargets::effectors` does not.
        let skip = clip.meta.effectors.len() - clip.targets.first().map(|t| t.effectors.len()).unwrap_or(0);
        let wi = |name: &str| {
            clip.meta
                .effectors
                .iter()
                .position(|e| e == name)
                .and_then(|i| i.checked_sub(skip))
                .ok_or_else(|| PlantError::ClipEffector { clip: clip.meta.name.clone(), name: name.to_string() })
        };
        let (lw, rw) = (wi("left_wrist")?, wi("right_wrist")?);
        let beta = mean_beta(hand_retargeter(robot, hands_cfg)?.as_ref());
        let mut fk = ReferenceKinematics::new(robot, sites)?;
        let mut geometry = Vec::with_capacity(t);
        let mut human_thumb_dist = Vec::with_capacity(t);
        for k in 0..t {
            let src = (k as f64 * clip.meta.fps / CONTROL_HZ).round() as usize;
            let tg = &clip.targets[src.min(clip.targets.len() - 1)];
            let wrists = [&tg.effectors[lw], &tg.effectors[rw]];
            let (g, thumb) = fk.frame(&q_ref[k], &q_hand[k], wrists, &human[k], beta);
            geometry.push(g);
            human_thumb_dist.push(thumb);
        }
        Ok(PlantReference {
            name: clip.meta.name.clone(),
            regime: clip.meta.regime.clone(),
            seed_source: clip.meta.source.clone(),
            human,
            q_ref,
            qvel_ref,
            q_hand,
            gate,
            reward_gates: rg,
            geometry,
            human_thumb_dist,
        })
    }
}

/// Builds the task-space reference of one control frame: the eval metrics' and the
/// reward's reference. Shared by the offline reference (every frame of a clip) and the
/// live pipeline (each tick), so both measure against the same thing.
pub struct ReferenceKinematics {
    sites: PlantSites,
    data: MjData<Arc<MjModel>>,
    hand_adr: Vec<usize>,
    root_adr: usize,
    qfull: Vec<f64>,
}

impl ReferenceKinematics {
    pub fn new(robot: &Robot, sites: &PlantSites) -> Result<ReferenceKinematics, PlantError> {
        Ok(ReferenceKinematics {
            sites: sites.clone(),
            data: robot.make_data(),
            hand_adr: robot.hand_joints.iter().map(|j| j.qpos_adr).collect(),
            root_adr: robot.root_qpos_adr,
            qfull: robot.default_qpos.clone(),
        })
    }

    /// The reference of a frame from the retargeted posture `q_ref`, the hand command
    /// `q_hand`, the calibrated wrist targets (left, right), the human frame and the
    /// hand-size ratio β; also the β-scaled human thumb-to-finger distances.
    pub fn frame(
        &mut self,
        q_ref: &[f64],
        q_hand: &[f64],
        wrists: [&EffectorTarget; 2],
        human: &HumanFrame,
        beta: f64,
    ) -> (FrameGeometry, [[f64; 4]; 2]) {
        self.qfull.copy_from_slice(q_ref);
        for (&a, v) in self.hand_adr.iter().zip(q_hand) {
            self.qfull[a] = *v;
        }
        self.data.qpos_mut().copy_from_slice(&self.qfull);
        self.data.kinematics();
        let ref_distal = self.sites.distal().map(|s| self.data.site_xpos()[s]);
        let tips = |h: &HandFrame| FINGERTIPS.map(|i| h.keypoints[i]);
        let human_tips = [tips(&human.hands[0]), tips(&human.hands[1])];
        let mut thumb = [[0.0; 4]; 2];
        for h in 0..2 {
            for f in 1..5 {
                thumb[h][f - 1] = beta * dist(human_tips[h][0], human_tips[h][f]);
            }
        }
        let tip_targets: [[V3; 5]; 2] = std::array::from_fn(|h| {
            let wrist = human.hands[h].keypoints[0];
            human_tips[h].map(|tip| std::array::from_fn(|a| wrists[h].pos[a] + beta * (tip[a] - wrist[a])))
        });
        let (q, ra) = (q_ref, self.root_adr);
        let g = FrameGeometry {
            root_pos: [q[ra], q[ra + 1], q[ra + 2]],
            root_rot: quat_to_mat([q[ra + 3], q[ra + 4], q[ra + 5], q[ra + 6]]),
            wrist_pos: [wrists[0].pos, wrists[1].pos],
            wrist_rot: [quat_to_mat(wrists[0].quat), quat_to_mat(wrists[1].quat)],
            tip_targets,
            ref_distal,
        };
        (g, thumb)
    }
}

/// The hand retargeter of `robot` (None for a hand-less robot, which needs no config).
pub fn hand_retargeter(robot: &Robot, cfg: Option<&HandsConfig>) -> Result<Option<BimanualRetargeter>, PlantError> {
    if robot.hands.is_empty() {
        return Ok(None);
    }
    let cfg = cfg.ok_or_else(|| PlantError::NoHandsConfig { profile: robot.profile_path.clone() })?;
    Ok(Some(BimanualRetargeter::new(robot, cfg)?))
}

/// The hand-size ratio β of the fingertip references: the mean over the robot's hands;
/// 1 without hands (it then scales nothing the plant compares).
pub fn mean_beta(hands: Option<&BimanualRetargeter>) -> f64 {
    match hands {
        Some(bi) => bi.hands.iter().map(|h| h.beta()).sum::<f64>() / bi.hands.len().max(1) as f64,
        None => 1.0,
    }
}

/// The DexPilot hand commands for a 50 Hz human sequence, run from its first frame
/// (hand size calibrated to the subject as `bodyhand hands` does); empty rows for a
/// hand-less robot.
pub fn hand_commands(robot: &Robot, cfg: Option<&HandsConfig>, human: &[HumanFrame]) -> Result<Vec<Vec<f64>>, PlantError> {
    let Some(mut bi) = hand_retargeter(robot, cfg)? else {
        return Ok(vec![Vec::new(); human.len()]);
    };
    let hands: Vec<[HandFrame; 2]> = human.iter().map(|f| f.hands).collect();
    bi.calibrate_to_subject(&hands);
    let idle = StepReport { held: None, iterations: 0, accepted: 0, initial_cost: 0.0, final_cost: 0.0, close: [false; 5] };
    let mut reports = vec![idle; bi.hands.len()];
    let mut out = vec![0.0; bi.ndof()];
    Ok(hands
        .iter()
        .map(|pair| {
            bi.step(pair, &mut out, &mut reports);
            out.clone()
        })
        .collect())
}

/// Generalized velocities of a qpos trajectory by central differences (free joint:
/// world linear velocity and body-frame angular velocity, as MuJoCo stores them).
pub fn finite_difference_qvel(robot: &Robot, q: &[Vec<f64>], dt: f64) -> Vec<Vec<f64>> {
    let mut out = Vec::with_capacity(q.len());
    for k in 0..q.len() {
        let (a, b) = (k.saturating_sub(1), (k + 1).min(q.len() - 1));
        let mut v = vec![0.0; robot.nv()];
        differentiate(robot, &q[a], &q[b], dt * (b - a).max(1) as f64, &mut v);
        out.push(v);
    }
    out
}

/// The generalized velocity that moves posture `a` to `b` in `h` seconds (MuJoCo's
/// `mj_differentiatePos`: quaternion joints differentiate on the sphere).
pub fn differentiate(robot: &Robot, a: &[f64], b: &[f64], h: f64, out: &mut [f64]) {
    debug_assert!(a.len() == robot.default_qpos.len() && b.len() == a.len() && out.len() == robot.nv());
    robot.model.differentiate_pos_into(h, a, b, out);
}
