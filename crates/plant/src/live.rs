//! The plant driven live (`bodyhand teleop --sim`): joint position targets in from the
//! runtime each 50 Hz tick, 4 physics substeps with the support harness anchored at the
//! tick's retargeted root, the robot's state out; measured each tick against the tick's
//! reference with the eval metrics (`crate::metrics`) and terminations, so a live run and
//! an offline `bodyhand eval` of the same clip read the same numbers.

use crate::config::{HarnessConfig, TerminationConfig};
use crate::geometry::RobotGeometry;
use crate::metrics::{EpisodeMetrics, MetricAccumulator};
use crate::reference::{FrameGeometry, PlantSites};
use crate::geometry::quat_to_mat;
use crate::harness::{Anchor, Harness};
use crate::reward::CONTROL_DT;
use crate::sim::Sim;
use bodyhand_robot::Robot;
use nalgebra::Vector3;
use anyhow::Result;
use std::sync::Arc;

pub struct LivePlant {
    robot: Arc<Robot>,
    pub sim: Sim,
    harness: Harness,
    substeps: usize,
    anchor: [f64; 7],
    prev_anchor: Option<[f64; 7]>,
    sites: PlantSites,
    termination: TerminationConfig,
    height: f64,
    metrics: MetricAccumulator,
    failed: bool,
}

impl LivePlant {
    pub fn new(robot: Arc<Robot>, harness: HarnessConfig, termination: TerminationConfig, substeps: usize) -> Result<LivePlant> {
        let mut sim = Sim::new(&robot);
        sim.qpos_mut().copy_from_slice(&robot.default_qpos);
        let height = bodyhand_robot::standing_height(&robot);
        let harness = Harness::new(&harness, sim.body_mass_total(), height);
        let sites = PlantSites::new(&robot)?;
        let a = robot.root_qpos_adr;
        let mut anchor = [0.0; 7];
        anchor.copy_from_slice(&robot.default_qpos[a..a + 7]);
        let mut p = LivePlant { robot, sim, harness, substeps, anchor, prev_anchor: None, sites, termination, height, metrics: MetricAccumulator::default(), failed: false };
        p.harness.set_damping(&mut p.sim, p.robot.root_dof_adr);
        p.hold_current();
        p.sim.forward();
        Ok(p)
    }

    /// Scores the state after the last [`step`](Self::step) against that tick's reference
    /// (`human_thumb_dist`: β-scaled human thumb-to-finger distances).
    pub fn measure(&mut self, reference: &FrameGeometry, human_thumb_dist: &[[f64; 4]; 2]) {
        let g = self.geometry();
        self.metrics.add(&g, reference, human_thumb_dist, self.height);
        self.failed |= self.termination.failed(&g, reference, self.height);
    }

    /// The robot's task-space state now.
    pub fn geometry(&self) -> RobotGeometry {
        RobotGeometry::read(&self.sim, &self.sites, self.robot.root_qpos_adr)
    }

    /// The eval metrics over every measured tick; success means no termination
    /// condition was ever met.
    pub fn metrics(&self) -> EpisodeMetrics {
        self.metrics.finish(!self.failed)
    }

    /// Places the robot at a full posture (e.g. the first retargeted frame), at rest.
    pub fn place(&mut self, qpos: &[f64]) {
        self.sim.clear_dynamics();
        self.sim.qpos_mut().copy_from_slice(qpos);
        let a = self.robot.root_qpos_adr;
        self.anchor.copy_from_slice(&qpos[a..a + 7]);
        self.prev_anchor = None;
        self.hold_current();
        self.sim.forward();
    }

    fn hold_current(&mut self) {
        let robot = self.robot.clone();
        for j in robot.body_joints.iter().chain(&robot.hand_joints) {
            let q = self.sim.qpos()[j.qpos_adr];
            self.sim.ctrl_mut()[j.actuator_id] = q;
        }
    }

    /// One control tick: body and hand position targets (profile order), the harness
    /// anchor (root position + quaternion of the tick's reference).
    pub fn step(&mut self, body: &[f64], hand: &[f64], anchor: &[f64]) {
        let robot = self.robot.clone();
        for (j, t) in robot.body_joints.iter().zip(body).chain(robot.hand_joints.iter().zip(hand)) {
            let r = self.sim.ctrl_range(j.actuator_id);
            self.sim.ctrl_mut()[j.actuator_id] = t.clamp(r[0], r[1]);
        }
        self.prev_anchor = Some(self.anchor);
        self.anchor.copy_from_slice(&anchor[..7]);
        for _ in 0..self.substeps {
            self.apply_harness();
            self.sim.step2();
            self.sim.step1();
        }
    }

    fn apply_harness(&mut self) {
        let rot = quat_to_mat([self.anchor[3], self.anchor[4], self.anchor[5], self.anchor[6]]);
        // Anchor velocity by finite difference over the tick (the dampers' feed-forward).
        let vel = match self.prev_anchor {
            Some(pa) => Vector3::new(self.anchor[0] - pa[0], self.anchor[1] - pa[1], self.anchor[2] - pa[2]) / CONTROL_DT,
            None => Vector3::zeros(),
        };
        let anchor = Anchor { pos: [self.anchor[0], self.anchor[1], self.anchor[2]], rot: &rot, vel, ang_vel: Vector3::zeros() };
        self.harness.apply(&mut self.sim, self.robot.root_body, self.robot.root_qpos_adr, &anchor);
    }

    pub fn qpos(&self) -> &[f64] {
        self.sim.qpos()
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }
}
