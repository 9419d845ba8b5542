//! One actuation step of the plant, the same for the training environment and the live
//! plant: joint position targets into the position actuators (clamped to their control
//! ranges), then the physics substeps, with the support harness's wrench and the hand
//! config's joint couplings ([`HandCouplings`]) rewritten before each.
//!
//! MuJoCo's split step: the state is always left after `step1`, so the controls and the
//! harness wrench set here feed `step2`, and after the last substep the kinematics (site
//! poses, contacts) already describe the new state without another pass.

use crate::control::command_rate::{rate_limited, CommandRateLimit};
use crate::control::window::ReferenceFrame;
pub use crate::harness::Anchor;
use crate::harness::Harness;
use crate::sim::Sim;
use bodyhand_robot::Robot;
use nalgebra::Vector3;

impl<'a> Anchor<'a> {
    /// The harness anchor of a reference frame: its root pose, and the root's velocity
    /// from the frame's generalized velocity (world linear; MuJoCo's body-frame angular
    /// velocity turned into the world frame).
    pub fn of_frame(frame: &ReferenceFrame<'a>, root_dof_adr: usize) -> Anchor<'a> {
        let (g, v, d) = (frame.geometry, frame.qvel_ref, root_dof_adr);
        Anchor {
            pos: g.root_pos,
            rot: &g.root_rot,
            vel: Vector3::new(v[d], v[d + 1], v[d + 2]),
            ang_vel: g.root_rot * Vector3::new(v[d + 3], v[d + 4], v[d + 5]),
        }
    }
}

/// The hand config's declared couplings (`[[coupling]]`: q_joint = offset + ratio ·
/// q_source, for passive joints the MJCF ties by no joint equality), simulated: before
/// each substep a spring-damper τ = k_p e − k_d ė on e = q_joint − (offset + ratio ·
/// q_source) acts on the passive joint, and −ratio · τ on its source — the generalized
/// forces a joint equality's constraint would exert, so the fingertips move as the
/// hand retargeter's kinematic model says. k_p = I ω², k_d = 2 I ω (critically damped),
/// I the pair's effective inertia at the model's reference pose, 1 / (w_joint + ratio² ·
/// w_source) with w MuJoCo's diagonal inverse inertia (`dof_invweight0`), and ω = 2π ·
/// 10 Hz, which explicit 5 ms substeps integrate stably (ω·dt ≈ 0.31).
#[derive(Debug, Clone, Default)]
pub struct HandCouplings {
    joints: Vec<CoupledJoint>,
}

#[derive(Debug, Clone, Copy)]
struct CoupledJoint {
    qpos: usize,
    dof: usize,
    source_qpos: usize,
    source_dof: usize,
    ratio: f64,
    offset: f64,
    kp: f64,
    kd: f64,
}

/// Natural frequency of the simulated couplings (Hz).
pub const COUPLING_HZ: f64 = 10.0;

impl HandCouplings {
    /// Resolves the couplings by joint name (the hands crate has checked them against the
    /// hand chains); a joint or source the model lacks is skipped.
    pub fn new(robot: &Robot, couplings: &[bodyhand_hands::Coupling]) -> HandCouplings {
        use bodyhand_robot::mj::MjtObjBase;
        let m = &robot.model;
        let omega = 2.0 * std::f64::consts::PI * COUPLING_HZ;
        let joints = couplings
            .iter()
            .filter_map(|c| {
                let j = m.name_to_id(MjtObjBase::mjOBJ_JOINT, &c.joint)?;
                let s = m.name_to_id(MjtObjBase::mjOBJ_JOINT, &c.source)?;
                let (dof, source_dof) = (m.jnt_dofadr()[j] as usize, m.jnt_dofadr()[s] as usize);
                let w = m.dof_invweight0()[dof] + c.ratio * c.ratio * m.dof_invweight0()[source_dof];
                let inertia = if w > 0.0 { 1.0 / w } else { 0.0 };
                Some(CoupledJoint {
                    qpos: m.jnt_qposadr()[j] as usize,
                    dof,
                    source_qpos: m.jnt_qposadr()[s] as usize,
                    source_dof,
                    ratio: c.ratio,
                    offset: c.offset,
                    kp: inertia * omega * omega,
                    kd: 2.0 * inertia * omega,
                })
            })
            .collect();
        HandCouplings { joints }
    }

    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// Writes the coupling forces of the current state into `qfrc_applied`.
    fn apply(&self, sim: &mut Sim) {
        if self.joints.is_empty() {
            return;
        }
        for c in &self.joints {
            let f = sim.qfrc_applied_mut();
            f[c.dof] = 0.0;
            f[c.source_dof] = 0.0;
        }
        for c in &self.joints {
            let (q, v) = (sim.qpos(), sim.qvel());
            let e = q[c.qpos] - (c.offset + c.ratio * q[c.source_qpos]);
            let de = v[c.dof] - c.ratio * v[c.source_dof];
            let tau = -c.kp * e - c.kd * de;
            let f = sim.qfrc_applied_mut();
            f[c.dof] += tau;
            f[c.source_dof] -= c.ratio * tau;
        }
    }
}

/// Writes the body and hand joint position targets (rad, profile order) into the
/// actuators and advances the physics by `substeps`, the harness pulling the root to
/// `anchor` and the couplings holding the passive hand joints. With `rate`, each target
/// moves at most its step from the actuator's last control (the offline stand-in for
/// the live safety filter, which limits what reaches the live plant itself).
#[allow(clippy::too_many_arguments)]
pub fn actuate(
    sim: &mut Sim,
    robot: &Robot,
    harness: &Harness,
    couplings: &HandCouplings,
    anchor: &Anchor,
    body_targets: &[f64],
    hand_targets: &[f64],
    rate: Option<&CommandRateLimit>,
    substeps: usize,
) {
    let joints = robot.body_joints.iter().zip(body_targets).chain(robot.hand_joints.iter().zip(hand_targets));
    for (i, (j, &t)) in joints.enumerate() {
        let r = sim.ctrl_range(j.actuator_id);
        let c = &mut sim.ctrl_mut()[j.actuator_id];
        let t = match rate {
            Some(l) => rate_limited(*c, t, l.max_step()[i]),
            None => t,
        };
        *c = t.clamp(r[0], r[1]);
    }
    for _ in 0..substeps {
        harness.apply(sim, robot.root_body, robot.root_qpos_adr, anchor);
        couplings.apply(sim);
        sim.step2();
        sim.step1();
    }
}

/// Holds the robot where it was placed: every command joint's actuator controls its
/// current position (the last command a rate limit then starts from).
pub fn hold_placed_pose(sim: &mut Sim, robot: &Robot) {
    for j in robot.body_joints.iter().chain(&robot.hand_joints) {
        let q = sim.qpos()[j.qpos_adr];
        sim.ctrl_mut()[j.actuator_id] = q;
    }
}
