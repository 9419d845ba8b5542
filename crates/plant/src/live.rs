//! The plant driven live (`bodyhand teleop --sim`): joint position targets in from the
//! runtime each 50 Hz tick, the same actuation step as the training environment
//! (`control::actuate`: PD targets, harness, substeps), with the harness anchored at the
//! tick's reference frame by the same rule ([`Anchor::of_frame`]); the robot's state
//! out. The targets arrive through the safety filter, which applies the command rate
//! limit the offline episodes apply in `actuate`. Each tick is measured against its reference with the eval metrics and
//! terminations, so a live run and an offline `bodyhand eval` read the same numbers.

use crate::config::{PlantConfig, TerminationCause};
use crate::control::{actuate, hold_placed_pose, Anchor, HandCouplings, ReferenceFrame, RobotState};
use crate::error::PlantError;
use crate::geometry::{quat_to_mat, RobotGeometry};
use crate::harness::Harness;
use crate::metrics::{EpisodeMetrics, MetricAccumulator};
use crate::reference::PlantSites;
use crate::sim::Sim;
use bodyhand_robot::Robot;
use nalgebra::Vector3;
use std::sync::Arc;

pub struct LivePlant {
    robot: Arc<Robot>,
    pub sim: Sim,
    harness: Harness,
    couplings: HandCouplings,
    substeps: usize,
    sites: PlantSites,
    cfg: PlantConfig,
    height: f64,
    metrics: MetricAccumulator,
    /// The first termination condition a measured tick met (None: none yet).
    termination: Option<TerminationCause>,
    state: RobotState,
}

impl LivePlant {
    pub fn new(robot: Arc<Robot>, cfg: &PlantConfig) -> Result<LivePlant, PlantError> {
        let mut sim = Sim::new(&robot);
        sim.qpos_mut().copy_from_slice(&robot.default_qpos);
        let height = bodyhand_robot::standing_height(&robot);
        let harness = Harness::new(&cfg.harness, sim.body_mass_total(), height);
        let sites = PlantSites::new(&robot)?;
        let state = RobotState::new(&robot);
        let mut p = LivePlant {
            robot,
            sim,
            harness,
            couplings: HandCouplings::default(),
            substeps: cfg.substeps,
            sites,
            cfg: cfg.clone(),
            height,
            metrics: MetricAccumulator::default(),
            termination: None,
            state,
        };
        p.harness.set_damping(&mut p.sim, p.robot.root_dof_adr);
        hold_placed_pose(&mut p.sim, &p.robot);
        p.sim.forward();
        p.state.copy_from_sim(&p.sim);
        Ok(p)
    }

    /// The hand config's declared couplings to simulate (as the training plant does).
    pub fn with_couplings(mut self, couplings: HandCouplings) -> LivePlant {
        self.couplings = couplings;
        self
    }

    pub fn harness_strength(&self) -> f64 {
        self.harness.strength
    }

    /// Scores the state after the last [`step`](Self::step) against that tick's reference.
    pub fn measure(&mut self, reference: &ReferenceFrame) {
        let g = self.geometry();
        self.metrics.add(&g, reference.geometry, reference.human_thumb_dist, self.height);
        if self.termination.is_none() {
            self.termination = self.cfg.termination.cause(&g, reference.geometry, self.height);
        }
    }

    /// The robot's task-space state now.
    pub fn geometry(&self) -> RobotGeometry {
        RobotGeometry::read(&self.sim, &self.sites, self.robot.root_qpos_adr)
    }

    /// The eval metrics over every measured tick; success means no termination
    /// condition was ever met.
    pub fn metrics(&self) -> EpisodeMetrics {
        self.metrics.finish(self.termination.is_none(), self.termination.is_some(), self.termination)
    }

    /// Places the robot at a full posture (e.g. the first reference frame), at rest.
    pub fn place(&mut self, qpos: &[f64]) {
        self.place_moving(qpos, None);
    }

    /// Places the robot at a posture moving with `qvel` (the offline reset's state: a
    /// reference frame's posture and velocity); `None` at rest.
    pub fn place_moving(&mut self, qpos: &[f64], qvel: Option<&[f64]>) {
        self.sim.clear_dynamics();
        self.sim.qpos_mut().copy_from_slice(qpos);
        if let Some(v) = qvel {
            self.sim.qvel_mut().copy_from_slice(v);
        }
        hold_placed_pose(&mut self.sim, &self.robot);
        self.sim.forward();
        self.state.copy_from_sim(&self.sim);
    }

    /// One control tick: body and hand position targets (profile order), the harness
    /// pulling the root to `anchor`.
    pub fn step(&mut self, body: &[f64], hand: &[f64], anchor: &Anchor) {
        actuate(&mut self.sim, &self.robot, &self.harness, &self.couplings, anchor, body, hand, None, self.substeps);
        self.state.copy_from_sim(&self.sim);
    }

    /// One control tick with the harness holding the root where it stands (before the
    /// operator's stream is live).
    pub fn step_in_place(&mut self, body: &[f64], hand: &[f64]) {
        let a = self.robot.root_qpos_adr;
        let q = self.sim.qpos();
        let pos = [q[a], q[a + 1], q[a + 2]];
        let rot = quat_to_mat([q[a + 3], q[a + 4], q[a + 5], q[a + 6]]);
        let anchor = Anchor { pos, rot: &rot, vel: Vector3::zeros(), ang_vel: Vector3::zeros() };
        actuate(&mut self.sim, &self.robot, &self.harness, &self.couplings, &anchor, body, hand, None, self.substeps);
        self.state.copy_from_sim(&self.sim);
    }

    pub fn state(&self) -> &RobotState {
        &self.state
    }

    pub fn qpos(&self) -> &[f64] {
        self.sim.qpos()
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }
}
