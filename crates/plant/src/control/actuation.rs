//! One actuation step of the plant, the same for the training environment and the live
//! plant: joint position targets into the position actuators (clamped to their control
//! ranges), then the physics substeps, with the support harness's wrench rewritten
//! before each.
//!
//! MuJoCo's split step: the state is always left after `step1`, so the controls and the
//! harness wrench set here feed `step2`, and after the last substep the kinematics (site
//! poses, contacts) already describe the new state without another pass.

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

/// Writes the body and hand joint position targets (rad, profile order) into the
/// actuators and advances the physics by `substeps`, the harness pulling the root to
/// `anchor`.
pub fn actuate(
    sim: &mut Sim,
    robot: &Robot,
    harness: &Harness,
    anchor: &Anchor,
    body_targets: &[f64],
    hand_targets: &[f64],
    substeps: usize,
) {
    for (j, t) in robot.body_joints.iter().zip(body_targets).chain(robot.hand_joints.iter().zip(hand_targets)) {
        let r = sim.ctrl_range(j.actuator_id);
        sim.ctrl_mut()[j.actuator_id] = t.clamp(r[0], r[1]);
    }
    for _ in 0..substeps {
        harness.apply(sim, robot.root_body, robot.root_qpos_adr, anchor);
        sim.step2();
        sim.step1();
    }
}
