//! One environment's private MuJoCo model and data.
//!
//! Domain randomization changes model parameters (friction, link masses, PD gains), so
//! every environment owns a copy of the model made with `mj_copyModel`; the nominal
//! values are kept to rescale from on every reset. Arrays are read and written through
//! the slices of [`bodyhand_robot::physics::Physics`], so the per-step path allocates
//! nothing.

use bodyhand_robot::mj::{mjtTimer, mjtWarning};
pub use bodyhand_robot::physics::enable_stage_timers;
use bodyhand_robot::physics::Physics;
use bodyhand_robot::Robot;
use rand::Rng;

/// Domain-randomization ranges (multiplicative, uniform in [1−r, 1+r]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Randomization {
    pub friction: f64,
    pub link_mass: f64,
    pub pd_gains: f64,
}

impl Randomization {
    pub const OFF: Randomization = Randomization { friction: 0.0, link_mass: 0.0, pd_gains: 0.0 };
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SimState {
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    pub ctrl: Vec<f64>,
    pub xfrc: Vec<f64>,
    pub warmstart: Vec<f64>,
}

pub struct Sim {
    physics: Physics,
    nominal_friction: Vec<f64>,
    nominal_mass: Vec<f64>,
    nominal_inertia: Vec<f64>,
    nominal_gain: Vec<f64>,
    nominal_bias: Vec<[f64; 2]>,
}

/// MuJoCo's per-stage timers, summed over the steps since the last reset (µs, calls).
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct StageTimes {
    pub steps: u64,
    pub step_us: f64,
    pub position_us: f64,
    pub kinematics_us: f64,
    pub inertia_us: f64,
    pub collision_us: f64,
    pub broadphase_us: f64,
    pub narrowphase_us: f64,
    pub make_constraints_us: f64,
    pub project_us: f64,
    pub velocity_us: f64,
    pub actuation_us: f64,
    pub constraint_solver_us: f64,
    pub advance_us: f64,
    /// Means per step: solver iterations, contacts, constraint rows.
    pub solver_iterations: f64,
    pub contacts: f64,
    pub constraint_rows: f64,
}

impl Sim {
    /// Zeroes the stage timers and the per-step statistics sums.
    pub fn reset_stage_times(&mut self) {
        self.physics.reset_timers();
    }

    /// The stage timers since the last reset (MuJoCo fills them only after
    /// [`enable_stage_timers`]).
    pub fn stage_times(&self) -> StageTimes {
        use mjtTimer as T;
        let p = &self.physics;
        let t = |k: T| p.timer(k).0;
        StageTimes {
            steps: p.timer(T::mjTIMER_STEP).1.max(0) as u64,
            step_us: t(T::mjTIMER_STEP),
            position_us: t(T::mjTIMER_POSITION),
            kinematics_us: t(T::mjTIMER_POS_KINEMATICS),
            inertia_us: t(T::mjTIMER_POS_INERTIA),
            collision_us: t(T::mjTIMER_POS_COLLISION),
            broadphase_us: t(T::mjTIMER_COL_BROAD),
            narrowphase_us: t(T::mjTIMER_COL_NARROW),
            make_constraints_us: t(T::mjTIMER_POS_MAKE),
            project_us: t(T::mjTIMER_POS_PROJECT),
            velocity_us: t(T::mjTIMER_VELOCITY),
            actuation_us: t(T::mjTIMER_ACTUATION),
            constraint_solver_us: t(T::mjTIMER_CONSTRAINT),
            advance_us: t(T::mjTIMER_ADVANCE),
            solver_iterations: p.solver_iterations() as f64,
            contacts: p.contacts().len() as f64,
            constraint_rows: p.nefc() as f64,
        }
    }

    pub fn new(robot: &Robot) -> Sim {
        let physics = Physics::new(&robot.model);
        let nominal_friction = physics.geom_friction().to_vec();
        let nominal_mass = physics.body_mass().to_vec();
        let nominal_inertia = physics.body_inertia().to_vec();
        let (gain, bias) = physics.actuator_gain_bias();
        let nominal_gain = (0..physics.nu()).map(|a| gain[10 * a]).collect();
        let nominal_bias = (0..physics.nu()).map(|a| [bias[10 * a + 1], bias[10 * a + 2]]).collect();
        Sim { physics, nominal_friction, nominal_mass, nominal_inertia, nominal_gain, nominal_bias }
    }

    /// Draws new model parameters around the nominal ones (or restores them with OFF).
    pub fn randomize(&mut self, r: &Randomization, rng: &mut impl Rng) {
        let mut draw = |range: f64| if range > 0.0 { 1.0 + rng.gen_range(-range..=range) } else { 1.0 };
        let fr = self.physics.geom_friction_mut();
        let k = draw(r.friction);
        for (g, n) in fr.chunks_mut(3).zip(self.nominal_friction.chunks(3)) {
            g[0] = n[0] * k;
            g[1] = n[1];
            g[2] = n[2];
        }
        let (mass, inertia) = self.physics.body_mass_inertia_mut();
        for b in 0..mass.len() {
            let k = draw(r.link_mass);
            mass[b] = self.nominal_mass[b] * k;
            for i in 0..3 {
                inertia[3 * b + i] = self.nominal_inertia[3 * b + i] * k;
            }
        }
        let (gain, bias) = self.physics.actuator_gain_bias_mut();
        for a in 0..self.nominal_gain.len() {
            let kp = draw(r.pd_gains);
            let kd = draw(r.pd_gains);
            gain[10 * a] = self.nominal_gain[a] * kp;
            bias[10 * a + 1] = self.nominal_bias[a][0] * kp;
            bias[10 * a + 2] = self.nominal_bias[a][1] * kd;
        }
    }

    pub fn nq(&self) -> usize {
        self.physics.nq()
    }
    pub fn nv(&self) -> usize {
        self.physics.nv()
    }
    pub fn nu(&self) -> usize {
        self.physics.nu()
    }
    pub fn timestep(&self) -> f64 {
        self.physics.timestep()
    }

    pub fn qpos(&self) -> &[f64] {
        self.physics.qpos()
    }
    pub fn qvel(&self) -> &[f64] {
        self.physics.qvel()
    }
    pub fn qpos_mut(&mut self) -> &mut [f64] {
        self.physics.qpos_mut()
    }
    pub fn qvel_mut(&mut self) -> &mut [f64] {
        self.physics.qvel_mut()
    }
    pub fn ctrl(&self) -> &[f64] {
        self.physics.ctrl()
    }
    pub fn ctrl_mut(&mut self) -> &mut [f64] {
        self.physics.ctrl_mut()
    }
    pub fn ctrl_range(&self, actuator: usize) -> [f64; 2] {
        self.physics.ctrl_range(actuator)
    }
    /// Sets the (implicitly integrated) damping of one DoF.
    pub fn set_dof_damping(&mut self, dof: usize, value: f64) {
        self.physics.dof_damping_mut()[dof] = value;
    }
    pub fn qfrc_applied_mut(&mut self) -> &mut [f64] {
        self.physics.qfrc_applied_mut()
    }
    pub fn xfrc_applied_mut(&mut self, body: usize) -> &mut [f64] {
        &mut self.physics.xfrc_applied_mut()[6 * body..6 * body + 6]
    }
    pub fn site_pos(&self, site: usize) -> [f64; 3] {
        let p = self.physics.site_xpos();
        [p[3 * site], p[3 * site + 1], p[3 * site + 2]]
    }
    /// Row-major 3×3 site orientation.
    pub fn site_mat(&self, site: usize) -> [f64; 9] {
        let p = self.physics.site_xmat();
        let mut out = [0.0; 9];
        out.copy_from_slice(&p[9 * site..9 * site + 9]);
        out
    }
    /// World positions of every body's origin (index = MuJoCo body id; 0 is the world).
    pub fn body_positions(&self, out: &mut Vec<[f64; 3]>) {
        let p = self.physics.xpos();
        out.clear();
        out.extend(p.chunks_exact(3).map(|b| [b[0], b[1], b[2]]));
    }
    /// Each body's parent body, None for the world and the bodies attached to it.
    pub fn body_parents(&self) -> Vec<Option<usize>> {
        self.physics.body_parentid().iter().enumerate().map(|(b, &p)| (b > 0 && p > 0).then_some(p as usize)).collect()
    }
    pub fn body_mass_total(&self) -> f64 {
        self.physics.body_mass().iter().sum()
    }
    pub fn time(&self) -> f64 {
        self.physics.time()
    }
    pub fn set_time(&mut self, t: f64) {
        self.physics.set_time(t);
    }
    /// Contacts whose two geoms both belong to the robot (not the world body).
    pub fn self_contacts(&self) -> usize {
        let geom_body = self.physics.geom_bodyid();
        self.physics
            .contacts()
            .iter()
            .filter(|c| c.dist < 0.0 && geom_body[c.geom[0] as usize] != 0 && geom_body[c.geom[1] as usize] != 0)
            .count()
    }

    /// Clears velocities, actuator state and applied forces; positions are set by the caller.
    pub fn clear_dynamics(&mut self) {
        let p = &mut self.physics;
        p.qvel_mut().fill(0.0);
        p.qacc_warmstart_mut().fill(0.0);
        p.xfrc_applied_mut().fill(0.0);
        p.qfrc_applied_mut().fill(0.0);
        p.ctrl_mut().fill(0.0);
        p.clear_warnings();
    }

    /// The dynamic state an `mj_step` reads: positions, velocities, controls, applied
    /// wrenches and the solver warm start.
    pub fn snapshot(&self) -> SimState {
        let p = &self.physics;
        SimState {
            qpos: p.qpos().to_vec(),
            qvel: p.qvel().to_vec(),
            ctrl: p.ctrl().to_vec(),
            xfrc: p.xfrc_applied().to_vec(),
            warmstart: p.qacc_warmstart().to_vec(),
        }
    }

    pub fn restore(&mut self, s: &SimState) {
        let p = &mut self.physics;
        p.qpos_mut().copy_from_slice(&s.qpos);
        p.qvel_mut().copy_from_slice(&s.qvel);
        p.ctrl_mut().copy_from_slice(&s.ctrl);
        p.xfrc_applied_mut().copy_from_slice(&s.xfrc);
        p.qacc_warmstart_mut().copy_from_slice(&s.warmstart);
    }

    pub fn forward(&mut self) {
        self.physics.forward()
    }
    pub fn step(&mut self) {
        self.physics.step()
    }
    /// Position- and velocity-dependent computations of a step (kinematics, collisions,
    /// constraints): after it, site poses describe the current state.
    pub fn step1(&mut self) {
        self.physics.step1()
    }
    /// The rest of a step: actuation from the controls set after `step1`, acceleration,
    /// integration. `step2` then `step1` is one `mj_step` that leaves kinematics current.
    pub fn step2(&mut self) {
        self.physics.step2()
    }
    /// True when the state has blown up: non-finite, or MuJoCo found a bad position,
    /// velocity or acceleration since the last `clear_dynamics` (it then resets the data
    /// to the model's qpos0 by itself, which would otherwise pass for a finite state).
    pub fn diverged(&self) -> bool {
        let bad = [mjtWarning::mjWARN_BADQPOS, mjtWarning::mjWARN_BADQVEL, mjtWarning::mjWARN_BADQACC]
            .iter()
            .any(|k| self.physics.warning_count(*k) > 0);
        bad || self.qpos().iter().chain(self.qvel()).any(|x| !x.is_finite())
    }
}
