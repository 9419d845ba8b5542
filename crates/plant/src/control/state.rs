//! The robot's state as a controller sees it: MuJoCo's generalized positions and
//! velocities of the robot's model (free-joint base: world position, world orientation
//! quaternion; world linear and body-frame angular velocity). From the plant it is copied
//! from the simulation; from a real robot it is filled from its state packets, which may
//! omit the base position.

use crate::geometry::{quat_to_mat, Mat3, V3};
use crate::sim::Sim;
use bodyhand_robot::Robot;
use nalgebra::Vector3;

#[derive(Debug, Clone, PartialEq)]
pub struct RobotState {
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    /// False when the base position in `qpos` is not measured (a robot that reports its
    /// orientation only): observations then take the reference root's position instead.
    pub base_position_known: bool,
    root_qpos_adr: usize,
    root_dof_adr: usize,
}

impl RobotState {
    /// The robot at its default pose, at rest.
    pub fn new(robot: &Robot) -> RobotState {
        RobotState {
            qpos: robot.default_qpos.clone(),
            qvel: vec![0.0; robot.nv()],
            base_position_known: true,
            root_qpos_adr: robot.root_qpos_adr,
            root_dof_adr: robot.root_dof_adr,
        }
    }

    pub fn root_qpos_adr(&self) -> usize {
        self.root_qpos_adr
    }
    pub fn root_dof_adr(&self) -> usize {
        self.root_dof_adr
    }

    pub fn copy_from_sim(&mut self, sim: &Sim) {
        self.qpos.copy_from_slice(sim.qpos());
        self.qvel.copy_from_slice(sim.qvel());
        self.base_position_known = true;
    }

    pub fn root_pos(&self) -> V3 {
        let a = self.root_qpos_adr;
        [self.qpos[a], self.qpos[a + 1], self.qpos[a + 2]]
    }

    pub fn root_quat(&self) -> [f64; 4] {
        let a = self.root_qpos_adr + 3;
        [self.qpos[a], self.qpos[a + 1], self.qpos[a + 2], self.qpos[a + 3]]
    }

    pub fn root_rot(&self) -> Mat3 {
        quat_to_mat(self.root_quat())
    }

    /// Base angular velocity in the base frame (MuJoCo's free-joint convention).
    pub fn base_ang_vel(&self) -> Vector3<f64> {
        let d = self.root_dof_adr + 3;
        Vector3::new(self.qvel[d], self.qvel[d + 1], self.qvel[d + 2])
    }

    /// Base linear velocity in the world frame.
    pub fn base_lin_vel_world(&self) -> Vector3<f64> {
        let d = self.root_dof_adr;
        Vector3::new(self.qvel[d], self.qvel[d + 1], self.qvel[d + 2])
    }

    /// Gravity's direction in the base frame.
    pub fn projected_gravity(&self) -> Vector3<f64> {
        self.root_rot().transpose() * Vector3::new(0.0, 0.0, -1.0)
    }
}
