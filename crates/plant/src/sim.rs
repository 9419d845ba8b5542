//! One environment's private MuJoCo model and data.
//!
//! Domain randomization changes model parameters (friction, link masses, PD gains), so
//! every environment owns a copy of the model made with `mj_copyModel`; the nominal
//! values are kept to rescale from on every reset. Arrays are read and written through
//! the raw C structs so the per-step path allocates nothing.

use bodyhand_robot::mujoco_rs::mujoco_c::{
    mjData, mjModel, mjcb_time, mjtNum as MjNum, mjtWarning, mj_copyModel, mj_deleteData, mj_deleteModel, mj_forward, mj_makeData, mj_step, mj_step1, mj_step2,
    mjtNum,
};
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
    m: *mut mjModel,
    d: *mut mjData,
    nominal_friction: Vec<f64>,
    nominal_mass: Vec<f64>,
    nominal_inertia: Vec<f64>,
    nominal_gain: Vec<f64>,
    nominal_bias: Vec<[f64; 2]>,
}

// The pointers are owned exclusively by this struct (created here, freed in Drop).
unsafe impl Send for Sim {}

impl Drop for Sim {
    fn drop(&mut self) {
        unsafe {
            mj_deleteData(self.d);
            mj_deleteModel(self.m);
        }
    }
}

macro_rules! slice {
    ($ptr:expr, $len:expr) => {
        unsafe { std::slice::from_raw_parts($ptr, $len as usize) }
    };
}
macro_rules! slice_mut {
    ($ptr:expr, $len:expr) => {
        unsafe { std::slice::from_raw_parts_mut($ptr, $len as usize) }
    };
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

static TIMER_CLOCK: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();

extern "C" fn timer_now_us() -> MjNum {
    TIMER_CLOCK.get_or_init(std::time::Instant::now).elapsed().as_secs_f64() * 1e6
}

/// Turns MuJoCo's stage timers on for the whole process (they cost a clock read per
/// stage, so only benchmarks do this).
pub fn enable_stage_timers() {
    TIMER_CLOCK.get_or_init(std::time::Instant::now);
    // A process-wide callback MuJoCo reads at every timed stage; set once, before any
    // timed step, to a function that only reads a monotonic clock.
    unsafe { mjcb_time = Some(timer_now_us as unsafe extern "C" fn() -> MjNum) };
}

impl Sim {
    /// Zeroes the stage timers and the per-step statistics sums.
    pub fn reset_stage_times(&mut self) {
        let d = unsafe { &mut *self.d };
        for t in d.timer.iter_mut() {
            t.duration = 0.0;
            t.number = 0;
        }
    }

    /// The stage timers since the last reset (MuJoCo fills them only after
    /// [`enable_stage_timers`]).
    pub fn stage_times(&self) -> StageTimes {
        use bodyhand_robot::mujoco_rs::mujoco_c::mjtTimer as T;
        let d = self.data();
        let t = |k: T| d.timer[k as usize].duration;
        StageTimes {
            steps: d.timer[T::mjTIMER_STEP as usize].number.max(0) as u64,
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
            solver_iterations: d.solver_niter[0] as f64,
            contacts: d.ncon as f64,
            constraint_rows: d.nefc as f64,
        }
    }

    pub fn new(robot: &Robot) -> Sim {
        let m = unsafe { mj_copyModel(std::ptr::null_mut(), robot.model.ffi()) };
        assert!(!m.is_null(), "mj_copyModel failed (out of memory)");
        let d = unsafe { mj_makeData(m) };
        assert!(!d.is_null(), "mj_makeData failed (out of memory)");
        let mr = unsafe { &*m };
        let nominal_friction = slice!(mr.geom_friction, 3 * mr.ngeom).to_vec();
        let nominal_mass = slice!(mr.body_mass, mr.nbody).to_vec();
        let nominal_inertia = slice!(mr.body_inertia, 3 * mr.nbody).to_vec();
        let gain = slice!(mr.actuator_gainprm, 10 * mr.nu);
        let bias = slice!(mr.actuator_biasprm, 10 * mr.nu);
        let nominal_gain = (0..mr.nu as usize).map(|a| gain[10 * a]).collect();
        let nominal_bias = (0..mr.nu as usize).map(|a| [bias[10 * a + 1], bias[10 * a + 2]]).collect();
        Sim { m, d, nominal_friction, nominal_mass, nominal_inertia, nominal_gain, nominal_bias }
    }

    fn model(&self) -> &mjModel {
        unsafe { &*self.m }
    }
    fn data(&self) -> &mjData {
        unsafe { &*self.d }
    }

    /// Draws new model parameters around the nominal ones (or restores them with OFF).
    pub fn randomize(&mut self, r: &Randomization, rng: &mut impl Rng) {
        let mut draw = |range: f64| if range > 0.0 { 1.0 + rng.gen_range(-range..=range) } else { 1.0 };
        let m = unsafe { &mut *self.m };
        let fr = slice_mut!(m.geom_friction, 3 * m.ngeom);
        let k = draw(r.friction);
        for (g, n) in fr.chunks_mut(3).zip(self.nominal_friction.chunks(3)) {
            g[0] = n[0] * k;
            g[1] = n[1];
            g[2] = n[2];
        }
        let mass = slice_mut!(m.body_mass, m.nbody);
        let inertia = slice_mut!(m.body_inertia, 3 * m.nbody);
        for b in 0..mass.len() {
            let k = draw(r.link_mass);
            mass[b] = self.nominal_mass[b] * k;
            for i in 0..3 {
                inertia[3 * b + i] = self.nominal_inertia[3 * b + i] * k;
            }
        }
        let gain = slice_mut!(m.actuator_gainprm, 10 * m.nu);
        let bias = slice_mut!(m.actuator_biasprm, 10 * m.nu);
        for a in 0..self.nominal_gain.len() {
            let kp = draw(r.pd_gains);
            let kd = draw(r.pd_gains);
            gain[10 * a] = self.nominal_gain[a] * kp;
            bias[10 * a + 1] = self.nominal_bias[a][0] * kp;
            bias[10 * a + 2] = self.nominal_bias[a][1] * kd;
        }
    }

    pub fn nq(&self) -> usize {
        self.model().nq as usize
    }
    pub fn nv(&self) -> usize {
        self.model().nv as usize
    }
    pub fn nu(&self) -> usize {
        self.model().nu as usize
    }
    pub fn timestep(&self) -> f64 {
        self.model().opt.timestep
    }

    pub fn qpos(&self) -> &[f64] {
        slice!(self.data().qpos, self.model().nq)
    }
    pub fn qvel(&self) -> &[f64] {
        slice!(self.data().qvel, self.model().nv)
    }
    pub fn qpos_mut(&mut self) -> &mut [f64] {
        slice_mut!(self.data().qpos, self.model().nq)
    }
    pub fn qvel_mut(&mut self) -> &mut [f64] {
        slice_mut!(self.data().qvel, self.model().nv)
    }
    pub fn ctrl_mut(&mut self) -> &mut [f64] {
        slice_mut!(self.data().ctrl, self.model().nu)
    }
    pub fn ctrl_range(&self, actuator: usize) -> [f64; 2] {
        let r = slice!(self.model().actuator_ctrlrange, 2 * self.model().nu);
        [r[2 * actuator], r[2 * actuator + 1]]
    }
    /// Sets the (implicitly integrated) damping of one DoF.
    pub fn set_dof_damping(&mut self, dof: usize, value: f64) {
        let m = unsafe { &mut *self.m };
        slice_mut!(m.dof_damping, m.nv)[dof] = value;
    }
    pub fn xfrc_applied_mut(&mut self, body: usize) -> &mut [f64] {
        let all = slice_mut!(self.data().xfrc_applied, 6 * self.model().nbody);
        &mut all[6 * body..6 * body + 6]
    }
    pub fn site_pos(&self, site: usize) -> [f64; 3] {
        let p = slice!(self.data().site_xpos, 3 * self.model().nsite);
        [p[3 * site], p[3 * site + 1], p[3 * site + 2]]
    }
    /// Row-major 3×3 site orientation.
    pub fn site_mat(&self, site: usize) -> [f64; 9] {
        let p = slice!(self.data().site_xmat, 9 * self.model().nsite);
        let mut out = [0.0; 9];
        out.copy_from_slice(&p[9 * site..9 * site + 9]);
        out
    }
    /// World positions of every body's origin (index = MuJoCo body id; 0 is the world).
    pub fn body_positions(&self, out: &mut Vec<[f64; 3]>) {
        let n = self.model().nbody as usize;
        let p = slice!(self.data().xpos, 3 * n);
        out.clear();
        out.extend((0..n).map(|b| [p[3 * b], p[3 * b + 1], p[3 * b + 2]]));
    }
    /// Each body's parent body, None for the world and the bodies attached to it.
    pub fn body_parents(&self) -> Vec<Option<usize>> {
        let n = self.model().nbody as usize;
        slice!(self.model().body_parentid, n).iter().enumerate().map(|(b, &p)| (b > 0 && p > 0).then_some(p as usize)).collect()
    }
    pub fn body_mass_total(&self) -> f64 {
        slice!(self.model().body_mass, self.model().nbody).iter().sum()
    }
    pub fn time(&self) -> f64 {
        self.data().time
    }
    pub fn set_time(&mut self, t: mjtNum) {
        unsafe { (*self.d).time = t };
    }
    /// Contacts whose two geoms both belong to the robot (not the world body).
    pub fn self_contacts(&self) -> usize {
        let d = self.data();
        let m = self.model();
        let geom_body = slice!(m.geom_bodyid, m.ngeom);
        let contacts = slice!(d.contact, d.ncon);
        contacts.iter().filter(|c| c.dist < 0.0 && geom_body[c.geom[0] as usize] != 0 && geom_body[c.geom[1] as usize] != 0).count()
    }

    /// Clears velocities, actuator state and applied forces; positions are set by the caller.
    pub fn clear_dynamics(&mut self) {
        let m = self.model();
        let (nv, nbody, nu) = (m.nv as usize, m.nbody as usize, m.nu as usize);
        slice_mut!(self.data().qvel, nv).fill(0.0);
        slice_mut!(self.data().qacc_warmstart, nv).fill(0.0);
        slice_mut!(self.data().xfrc_applied, 6 * nbody).fill(0.0);
        slice_mut!(self.data().qfrc_applied, nv).fill(0.0);
        slice_mut!(self.data().ctrl, nu).fill(0.0);
        for w in unsafe { (*self.d).warning.iter_mut() } {
            w.number = 0;
        }
    }

    /// The dynamic state an `mj_step` reads: positions, velocities, controls, applied
    /// wrenches and the solver warm start.
    pub fn snapshot(&self) -> SimState {
        let (m, d) = (self.model(), self.data());
        SimState {
            qpos: self.qpos().to_vec(),
            qvel: self.qvel().to_vec(),
            ctrl: slice!(d.ctrl, m.nu).to_vec(),
            xfrc: slice!(d.xfrc_applied, 6 * m.nbody).to_vec(),
            warmstart: slice!(d.qacc_warmstart, m.nv).to_vec(),
        }
    }

    pub fn restore(&mut self, s: &SimState) {
        let (nq, nv, nu, nb) = (self.nq(), self.nv(), self.nu(), self.model().nbody as usize);
        slice_mut!(self.data().qpos, nq).copy_from_slice(&s.qpos);
        slice_mut!(self.data().qvel, nv).copy_from_slice(&s.qvel);
        slice_mut!(self.data().ctrl, nu).copy_from_slice(&s.ctrl);
        slice_mut!(self.data().xfrc_applied, 6 * nb).copy_from_slice(&s.xfrc);
        slice_mut!(self.data().qacc_warmstart, nv).copy_from_slice(&s.warmstart);
    }

    pub fn forward(&mut self) {
        unsafe { mj_forward(self.m, self.d) }
    }
    pub fn step(&mut self) {
        unsafe { mj_step(self.m, self.d) }
    }
    /// Position- and velocity-dependent computations of a step (kinematics, collisions,
    /// constraints): after it, site poses describe the current state.
    pub fn step1(&mut self) {
        unsafe { mj_step1(self.m, self.d) }
    }
    /// The rest of a step: actuation from the controls set after `step1`, acceleration,
    /// integration. `step2` then `step1` is one `mj_step` that leaves kinematics current.
    pub fn step2(&mut self) {
        unsafe { mj_step2(self.m, self.d) }
    }
    /// True when the state has blown up: non-finite, or MuJoCo found a bad position,
    /// velocity or acceleration since the last `clear_dynamics` (it then resets the data
    /// to the model's qpos0 by itself, which would otherwise pass for a finite state).
    pub fn diverged(&self) -> bool {
        let w = &self.data().warning;
        let bad = [mjtWarning::mjWARN_BADQPOS, mjtWarning::mjWARN_BADQVEL, mjtWarning::mjWARN_BADQACC].iter().any(|k| w[*k as usize].number > 0);
        bad || self.qpos().iter().chain(self.qvel()).any(|x| !x.is_finite())
    }
}
