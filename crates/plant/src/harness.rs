//! The support harness (design.md §9.5): a soft weld of the pelvis to a reference root pose.
//! Its springs and velocity feed-forward act as a wrench on the pelvis; its dampers act
//! through the root DoFs' damping, which MuJoCo integrates implicitly (an explicit
//! damper on the light pelvis body is unstable at a 5 ms step).

use crate::config::HarnessConfig;
use crate::geometry::{quat_to_mat, Mat3};
use crate::sim::Sim;
use nalgebra::Vector3;

#[derive(Debug, Clone, Copy)]
pub struct Harness {
    /// Translational stiffness and damping, rotational stiffness and damping, at strength 1.
    k: f64,
    c: f64,
    kr: f64,
    cr: f64,
    /// 1 when the weld holds the horizontal position too, else 0 (HarnessConfig::horizontal).
    horizontal: f64,
    pub strength: f64,
}

/// Where the pelvis is pulled to, and how fast that target moves (world frame).
pub struct Anchor<'a> {
    pub pos: [f64; 3],
    pub rot: &'a Mat3,
    pub vel: Vector3<f64>,
    pub ang_vel: Vector3<f64>,
}

impl Harness {
    /// Gains from the configured frequencies about the robot's mass and an effective
    /// rotational inertia m·h²/12.
    pub fn new(cfg: &HarnessConfig, mass: f64, height: f64) -> Harness {
        let inertia = mass * height * height / 12.0;
        let w = 2.0 * std::f64::consts::PI * cfg.frequency_hz;
        let wr = 2.0 * std::f64::consts::PI * cfg.rotational_frequency_hz;
        Harness {
            k: mass * w * w,
            c: 2.0 * cfg.damping_ratio * mass * w,
            kr: inertia * wr * wr,
            cr: 2.0 * cfg.damping_ratio * inertia * wr,
            horizontal: if cfg.horizontal { 1.0 } else { 0.0 },
            strength: cfg.strength,
        }
    }

    /// Writes the root DoFs' damping for the current strength.
    pub fn set_damping(&self, sim: &mut Sim, root_dof_adr: usize) {
        for k in 0..3 {
            let axis = if k < 2 { self.horizontal } else { 1.0 };
            sim.set_dof_damping(root_dof_adr + k, axis * self.strength * self.c);
            sim.set_dof_damping(root_dof_adr + 3 + k, self.strength * self.cr);
        }
    }

    /// Writes the pelvis wrench for the current state into `xfrc_applied`.
    pub fn apply(&self, sim: &mut Sim, root_body: usize, root_qpos_adr: usize, anchor: &Anchor) {
        if self.strength == 0.0 {
            sim.xfrc_applied_mut(root_body).fill(0.0);
            return;
        }
        let s = self.strength;
        let a = root_qpos_adr;
        let q = sim.qpos();
        let p = Vector3::new(q[a], q[a + 1], q[a + 2]);
        let rot: Mat3 = quat_to_mat([q[a + 3], q[a + 4], q[a + 5], q[a + 6]]);
        let mut force = s * (self.k * (Vector3::from(anchor.pos) - p) + self.c * anchor.vel);
        force.x *= self.horizontal;
        force.y *= self.horizontal;
        let err = nalgebra::Rotation3::from_matrix_unchecked(anchor.rot * rot.transpose()).scaled_axis();
        let torque = s * (self.kr * err + self.cr * anchor.ang_vel);
        let x = sim.xfrc_applied_mut(root_body);
        x[..3].copy_from_slice(force.as_slice());
        x[3..].copy_from_slice(torque.as_slice());
    }
}
