//! The live command path (SPEC §10): the same frozen generators and merge the plant
//! composes offline, run online on one tick's 25-frame human window (15 past, current,
//! 9 future): calibrated targets → body IK (warm-started, the reference tracker's
//! q_ref) → a^B; DexPilot → q^H; the action gate; the merge with the residual heads
//! (zero until a trained residual is plugged in: the same path with u = 0); body and
//! hand joint position targets out.
//!
//! Allocation-free per tick: every buffer is sized in `new`.

use crate::reference::{FrameGeometry, PlantSites, ReferenceKinematics};
use anyhow::{anyhow, Result};
use bodyhand_calibrate::{CalibratedTargets, Calibration, TargetGenerator};
use bodyhand_coordination::{merge_commands, ActionGate, GateConfig, GateMultipliers, MergeLayout, PAST, WINDOW};
use bodyhand_hands::{BimanualRetargeter, HandsConfig, StepReport};
use bodyhand_motion::canonical::HumanFrame;
use bodyhand_retarget::{BodyIk, IkConfig};
use bodyhand_robot::Robot;
use nalgebra::{UnitQuaternion, Vector3};
use std::sync::Arc;

/// One tick's output.
#[derive(Debug, Clone)]
pub struct MergedCommands {
    /// Body joint position targets (rad), profile order: q0 + ã^B ⊙ action_scale.
    pub body: Vec<f64>,
    /// Hand joint position targets (rad), left hand first.
    pub hand: Vec<f64>,
    /// The normalized merged body action ã^B.
    pub body_action: Vec<f64>,
    pub gate: GateMultipliers,
    /// Body-IK iterations of this tick.
    pub ik_iterations: usize,
}

pub struct CommandPipeline {
    robot: Arc<Robot>,
    generator: TargetGenerator,
    ik: BodyIk,
    hands: BimanualRetargeter,
    reports: Vec<StepReport>,
    gate: ActionGate,
    layout: MergeLayout,
    targets: CalibratedTargets,
    q: Vec<f64>,
    prev: Vec<f64>,
    pos_err: Vec<f64>,
    ori_err: Vec<f64>,
    a_body: Vec<f64>,
    q_hand: Vec<f64>,
    u_body: Vec<f64>,
    u_hand: Vec<f64>,
    out: MergedCommands,
    started: bool,
    site_in_root: (Vector3<f64>, UnitQuaternion<f64>),
    reference: ReferenceKinematics,
    wrist_targets: [usize; 2],
    beta: f64,
}

impl CommandPipeline {
    pub fn new(robot: Arc<Robot>, calibration: &Calibration, hands_cfg: &HandsConfig, gate_cfg: &GateConfig, layout: MergeLayout) -> Result<CommandPipeline> {
        let generator = calibration.target_generator().map_err(|e| anyhow!(e))?;
        // The solver keeps its per-frame smoothness weight (not `set_frame_rate(50)`): the
        // rate-scaled, lighter weight made the warm-started solve take more iterations
        // (bench teleop p99 1.32 ms against 0.57 ms) for no measurable tracking gain
        // (end-to-end test: wrist rotation 3.07 vs 3.09 deg).
        let ik = BodyIk::new(&robot, calibration, IkConfig::default()).map_err(|e| anyhow!(e))?;
        let hands = BimanualRetargeter::new(&robot, hands_cfg)?;
        let idle = StepReport { held: None, iterations: 0, accepted: 0, initial_cost: 0.0, final_cost: 0.0, close: [false; 5] };
        let root = robot.effector("root").ok_or_else(|| anyhow!("{}: no 'root' effector", robot.profile_path.display()))?;
        let site_in_root = (Vector3::from(robot.model.site_pos()[root.site_id]), {
            let s = robot.model.site_quat()[root.site_id];
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(s[0], s[1], s[2], s[3]))
        });
        let (nb, nh) = (robot.body_joints.len(), robot.hand_joints.len());
        let wrist = |name: &str| {
            calibration.effectors.iter().position(|e| e.name == name).ok_or_else(|| anyhow!("the calibration has no '{name}' effector"))
        };
        let wrist_targets = [wrist("left_wrist")?, wrist("right_wrist")?];
        let beta = hands.hands.iter().map(|h| h.beta()).sum::<f64>() / hands.hands.len().max(1) as f64;
        let reference = ReferenceKinematics::new(&robot, &PlantSites::new(&robot)?)?;
        let targets = generator.new_targets();
        let ne = ik.effector_count();
        let q = robot.default_qpos.clone();
        Ok(CommandPipeline {
            reports: vec![idle; hands.hands.len()],
            gate: ActionGate::new(gate_cfg),
            prev: q.clone(),
            q,
            pos_err: vec![0.0; ne],
            ori_err: vec![0.0; ne],
            a_body: vec![0.0; nb],
            q_hand: vec![0.0; nh],
            u_body: vec![0.0; nb],
            u_hand: vec![0.0; nh],
            out: MergedCommands { body: vec![0.0; nb], hand: vec![0.0; nh], body_action: vec![0.0; nb], gate: GateMultipliers { manip: 0.5, loco: 0.5 }, ik_iterations: 0 },
            started: false,
            site_in_root,
            reference,
            wrist_targets,
            beta,
            robot,
            generator,
            ik,
            hands,
            layout,
            targets,
        })
    }

    /// Scales the operator's positions for a subject `height` m tall (the calibration's
    /// own subject needs none): the same per-clip scaling the offline retargeting applies.
    pub fn set_subject_height(&mut self, height: f64) {
        self.generator = self.generator.for_subject(height);
    }

    /// Starts over (a new operator session): the next tick solves its IK from cold.
    pub fn reset(&mut self) {
        self.started = false;
        self.gate.reset();
        self.hands.reset();
        self.q.copy_from_slice(&self.robot.default_qpos);
    }

    /// One 50 Hz tick on `window` (25 frames at 50 Hz, index 15 the current one) with
    /// residual authority α ∈ [0, 1].
    pub fn tick(&mut self, window: &[HumanFrame], authority: f64) -> &MergedCommands {
        debug_assert_eq!(window.len(), WINDOW);
        let frame = &window[PAST];
        self.generator.targets_into(frame, &mut self.targets);
        let stats = if !self.started {
            let rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(self.targets.root.quat[0], self.targets.root.quat[1], self.targets.root.quat[2], self.targets.root.quat[3])) * self.site_in_root.1.inverse();
            let pos = Vector3::from(self.targets.root.pos) - rot * self.site_in_root.0;
            let a = self.robot.root_qpos_adr;
            self.q[a..a + 3].copy_from_slice(pos.as_slice());
            self.q[a + 3..a + 7].copy_from_slice(&[rot.w, rot.i, rot.j, rot.k]);
            self.started = true;
            self.ik.solve_cold(&self.targets, &mut self.q, &mut self.pos_err, &mut self.ori_err)
        } else {
            self.ik.solve(&self.targets, &mut self.q, &self.prev, &mut self.pos_err, &mut self.ori_err)
        };
        self.prev.copy_from_slice(&self.q);
        for (a, j) in self.a_body.iter_mut().zip(&self.robot.body_joints) {
            *a = (self.q[j.qpos_adr] - j.default_pos) / j.action_scale;
        }
        self.hands.step(&frame.hands, &mut self.q_hand, &mut self.reports);
        let g = self.gate.step(window);
        let gate = GateMultipliers { manip: g.m_manip, loco: g.m_loco };
        merge_commands(&self.layout, gate, authority.clamp(0.0, 1.0), &self.a_body, &self.q_hand, &self.u_body, &self.u_hand, &mut self.out.body_action, &mut self.out.hand);
        for ((t, a), j) in self.out.body.iter_mut().zip(&self.out.body_action).zip(&self.robot.body_joints) {
            *t = j.default_pos + a * j.action_scale;
        }
        self.out.gate = gate;
        self.out.ik_iterations = stats.iterations;
        &self.out
    }

    /// This tick's retargeted posture (the reference tracker's q_ref; its root is the
    /// support harness's anchor).
    pub fn reference_qpos(&self) -> &[f64] {
        &self.q
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The task-space reference of the last tick, built as the offline plant builds it
    /// (retargeted root, calibrated wrist targets, fingertip targets, FK of the reference
    /// posture) so live runs are measured with the eval metrics. `frame` is the tick's
    /// current human frame. One FK pass: called by the `--sim` plant, not on the command path.
    pub fn reference_geometry(&mut self, frame: &HumanFrame) -> (FrameGeometry, [[f64; 4]; 2]) {
        let [l, r] = self.wrist_targets;
        let wrists = [&self.targets.effectors[l], &self.targets.effectors[r]];
        self.reference.frame(&self.q, &self.q_hand, wrists, frame, self.beta)
    }
}
