//! The one place the workspace touches MuJoCo through raw pointers.
//!
//! In: a loaded [`MjModel`] (or an `MjData` made from one). Out: safe slices over the
//! state (qpos, qvel, ctrl, applied wrenches, warm start), site and body poses, the
//! model parameters domain randomization rescales, contacts, stage timers and warnings,
//! and the calls that advance or re-derive the state (step, forward, kinematics,
//! Jacobians). Every accessor returns a slice of the length MuJoCo allocated, so the
//! per-step paths built on it allocate nothing; callers outside this crate need no
//! `unsafe`.

use mujoco_rs::mujoco_c::{
    mjContact, mjData, mjModel, mj_copyModel, mj_deleteData, mj_deleteModel, mj_forward, mj_jacSite, mj_makeData, mj_step, mj_step1,
    mj_step2, mjcb_time, mjtNum, mjtTimer, mjtWarning, mju_mat2Quat,
};
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::traits::ModelType;

/// A private copy of a model with its own data: what a simulated environment owns, so
/// its model parameters (friction, masses, gains) can change without touching anyone
/// else's.
pub struct Physics {
    m: *mut mjModel,
    d: *mut mjData,
}

// The pointers are owned exclusively by this struct (created in `new`, freed in Drop)
// and never shared, so moving it to another thread moves sole ownership.
unsafe impl Send for Physics {}

impl Drop for Physics {
    fn drop(&mut self) {
        // SAFETY: both were made in `new` and are freed exactly once, data first.
        unsafe {
            mj_deleteData(self.d);
            mj_deleteModel(self.m);
        }
    }
}

/// A slice over `len` MuJoCo-owned values.
///
/// SAFETY (of every use below): the pointer is one of the model's or data's arrays,
/// allocated by MuJoCo with at least `len` entries for the sizes read from the same
/// model; the lifetime is tied to `&self` / `&mut self` of the owning [`Physics`].
macro_rules! view {
    ($ptr:expr, $len:expr) => {
        unsafe { std::slice::from_raw_parts($ptr, $len as usize) }
    };
}
macro_rules! view_mut {
    ($ptr:expr, $len:expr) => {
        unsafe { std::slice::from_raw_parts_mut($ptr, $len as usize) }
    };
}

static TIMER_CLOCK: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();

extern "C" fn timer_now_us() -> mjtNum {
    TIMER_CLOCK.get_or_init(std::time::Instant::now).elapsed().as_secs_f64() * 1e6
}

/// Turns MuJoCo's stage timers on for the whole process (they cost a clock read per
/// stage, so only benchmarks do this).
pub fn enable_stage_timers() {
    TIMER_CLOCK.get_or_init(std::time::Instant::now);
    // SAFETY: a process-wide callback MuJoCo reads at every timed stage; set once,
    // before any timed step, to a function that only reads a monotonic clock.
    unsafe { mjcb_time = Some(timer_now_us as unsafe extern "C" fn() -> mjtNum) };
}

impl Physics {
    /// Copies `model` and makes data for the copy.
    pub fn new(model: &MjModel) -> Physics {
        // SAFETY: `model.ffi()` is a valid model; a null destination asks MuJoCo to allocate.
        let m = unsafe { mj_copyModel(std::ptr::null_mut(), model.ffi()) };
        assert!(!m.is_null(), "mj_copyModel failed (out of memory)");
        // SAFETY: `m` is the valid model just made.
        let d = unsafe { mj_makeData(m) };
        assert!(!d.is_null(), "mj_makeData failed (out of memory)");
        Physics { m, d }
    }

    fn model(&self) -> &mjModel {
        // SAFETY: valid from `new` to Drop.
        unsafe { &*self.m }
    }
    fn data(&self) -> &mjData {
        // SAFETY: valid from `new` to Drop.
        unsafe { &*self.d }
    }
    fn model_mut(&mut self) -> &mut mjModel {
        // SAFETY: valid from `new` to Drop; `&mut self` makes the borrow exclusive.
        unsafe { &mut *self.m }
    }
    fn data_mut(&mut self) -> &mut mjData {
        // SAFETY: as in `model_mut`.
        unsafe { &mut *self.d }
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
    pub fn nbody(&self) -> usize {
        self.model().nbody as usize
    }
    pub fn ngeom(&self) -> usize {
        self.model().ngeom as usize
    }
    pub fn timestep(&self) -> f64 {
        self.model().opt.timestep
    }

    // --- model parameters ---

    /// Per geom (slide, spin, roll) friction, 3 values a geom.
    pub fn geom_friction(&self) -> &[f64] {
        view!(self.model().geom_friction, 3 * self.model().ngeom)
    }
    pub fn geom_friction_mut(&mut self) -> &mut [f64] {
        let n = 3 * self.model().ngeom;
        view_mut!(self.model_mut().geom_friction, n)
    }
    pub fn geom_bodyid(&self) -> &[i32] {
        view!(self.model().geom_bodyid, self.model().ngeom)
    }
    pub fn body_mass(&self) -> &[f64] {
        view!(self.model().body_mass, self.model().nbody)
    }
    /// Masses and diagonal inertias (3 a body) together, as a mass rescale changes both.
    pub fn body_mass_inertia_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        let n = self.model().nbody;
        let m = self.model_mut();
        (view_mut!(m.body_mass, n), view_mut!(m.body_inertia, 3 * n))
    }
    pub fn body_inertia(&self) -> &[f64] {
        view!(self.model().body_inertia, 3 * self.model().nbody)
    }
    pub fn body_parentid(&self) -> &[i32] {
        view!(self.model().body_parentid, self.model().nbody)
    }
    /// Actuator gain and bias parameters, 10 a actuator each (MuJoCo's mjNGAIN/mjNBIAS).
    pub fn actuator_gain_bias(&self) -> (&[f64], &[f64]) {
        let (m, n) = (self.model(), 10 * self.model().nu);
        (view!(m.actuator_gainprm, n), view!(m.actuator_biasprm, n))
    }
    pub fn actuator_gain_bias_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        let n = 10 * self.model().nu;
        let m = self.model_mut();
        (view_mut!(m.actuator_gainprm, n), view_mut!(m.actuator_biasprm, n))
    }
    /// Control range of one actuator.
    pub fn ctrl_range(&self, actuator: usize) -> [f64; 2] {
        let r = view!(self.model().actuator_ctrlrange, 2 * self.model().nu);
        [r[2 * actuator], r[2 * actuator + 1]]
    }
    pub fn dof_damping_mut(&mut self) -> &mut [f64] {
        let n = self.model().nv;
        view_mut!(self.model_mut().dof_damping, n)
    }

    // --- state ---

    pub fn qpos(&self) -> &[f64] {
        view!(self.data().qpos, self.model().nq)
    }
    pub fn qpos_mut(&mut self) -> &mut [f64] {
        let n = self.model().nq;
        view_mut!(self.data_mut().qpos, n)
    }
    pub fn qvel(&self) -> &[f64] {
        view!(self.data().qvel, self.model().nv)
    }
    pub fn qvel_mut(&mut self) -> &mut [f64] {
        let n = self.model().nv;
        view_mut!(self.data_mut().qvel, n)
    }
    pub fn ctrl(&self) -> &[f64] {
        view!(self.data().ctrl, self.model().nu)
    }
    pub fn ctrl_mut(&mut self) -> &mut [f64] {
        let n = self.model().nu;
        view_mut!(self.data_mut().ctrl, n)
    }
    /// Applied Cartesian wrenches, 6 a body (force, torque).
    pub fn xfrc_applied(&self) -> &[f64] {
        view!(self.data().xfrc_applied, 6 * self.model().nbody)
    }
    pub fn xfrc_applied_mut(&mut self) -> &mut [f64] {
        let n = 6 * self.model().nbody;
        view_mut!(self.data_mut().xfrc_applied, n)
    }
    pub fn qfrc_applied_mut(&mut self) -> &mut [f64] {
        let n = self.model().nv;
        view_mut!(self.data_mut().qfrc_applied, n)
    }
    /// The solver's warm start (accelerations of the previous step).
    pub fn qacc_warmstart(&self) -> &[f64] {
        view!(self.data().qacc_warmstart, self.model().nv)
    }
    pub fn qacc_warmstart_mut(&mut self) -> &mut [f64] {
        let n = self.model().nv;
        view_mut!(self.data_mut().qacc_warmstart, n)
    }
    pub fn time(&self) -> f64 {
        self.data().time
    }
    pub fn set_time(&mut self, t: f64) {
        self.data_mut().time = t;
    }

    // --- derived quantities (current after step1 / forward / step) ---

    /// Site world positions, 3 a site.
    pub fn site_xpos(&self) -> &[f64] {
        view!(self.data().site_xpos, 3 * self.model().nsite)
    }
    /// Site orientations, row-major 3×3, 9 a site.
    pub fn site_xmat(&self) -> &[f64] {
        view!(self.data().site_xmat, 9 * self.model().nsite)
    }
    /// Body origins in world, 3 a body (index 0 is the world).
    pub fn xpos(&self) -> &[f64] {
        view!(self.data().xpos, 3 * self.model().nbody)
    }
    /// The contacts of the last collision pass.
    pub fn contacts(&self) -> &[mjContact] {
        view!(self.data().contact, self.data().ncon)
    }
    /// Constraint rows of the last step.
    pub fn nefc(&self) -> usize {
        self.data().nefc as usize
    }
    /// Solver iterations of the last step (first island).
    pub fn solver_iterations(&self) -> usize {
        self.data().solver_niter[0].max(0) as usize
    }

    // --- diagnostics ---

    /// One stage timer: accumulated duration (µs, with [`enable_stage_timers`]) and calls.
    pub fn timer(&self, stage: mjtTimer) -> (f64, i32) {
        let t = &self.data().timer[stage as usize];
        (t.duration, t.number)
    }
    pub fn reset_timers(&mut self) {
        for t in self.data_mut().timer.iter_mut() {
            t.duration = 0.0;
            t.number = 0;
        }
    }
    /// How often MuJoCo raised `warning` since the last [`Self::clear_warnings`].
    pub fn warning_count(&self, warning: mjtWarning) -> i32 {
        self.data().warning[warning as usize].number
    }
    pub fn clear_warnings(&mut self) {
        for w in self.data_mut().warning.iter_mut() {
            w.number = 0;
        }
    }

    // --- computation ---

    pub fn forward(&mut self) {
        // SAFETY: model and data belong together (data was made from this model).
        unsafe { mj_forward(self.m, self.d) }
    }
    pub fn step(&mut self) {
        // SAFETY: as in `forward`.
        unsafe { mj_step(self.m, self.d) }
    }
    /// Position- and velocity-dependent computations of a step (kinematics, collisions,
    /// constraints).
    pub fn step1(&mut self) {
        // SAFETY: as in `forward`.
        unsafe { mj_step1(self.m, self.d) }
    }
    /// The rest of a step: actuation, acceleration, integration.
    pub fn step2(&mut self) {
        // SAFETY: as in `forward`.
        unsafe { mj_step2(self.m, self.d) }
    }
}

/// Translational and rotational Jacobians of `site` at the current kinematics (after
/// `kinematics` and `com_pos`) into caller-owned buffers of 3·nv values each, row-major.
/// Unlike `MjData::jac_site` it allocates nothing.
pub fn jac_site_into<M: ModelType>(data: &MjData<M>, site: usize, jacp: &mut [f64], jacr: &mut [f64]) {
    let model = data.model();
    let nv = model.ffi().nv as usize;
    assert!(jacp.len() == 3 * nv && jacr.len() == 3 * nv, "Jacobian buffers must hold 3·nv values");
    assert!(site < model.ffi().nsite as usize, "site {site} out of range");
    // SAFETY: both buffers hold 3·nv values and the site id is in range, as checked;
    // data was made from this model.
    unsafe { mj_jacSite(model.ffi(), data.ffi(), jacp.as_mut_ptr(), jacr.as_mut_ptr(), site as i32) }
}

/// The robot-robot penetrations among the contacts of `data`'s last collision pass:
/// (body a, body b, depth in metres) for every contact between two bodies other than the
/// world whose signed distance is below -0.1 mm, in MuJoCo's contact order. The one walk
/// over MuJoCo's contact array for `robot init` and `robot lint`.
pub fn self_penetrations<M: ModelType>(model: &MjModel, data: &MjData<M>) -> Vec<(usize, usize, f64)> {
    let d = data.ffi();
    let n = d.ncon.max(0) as usize;
    if n == 0 || d.contact.is_null() {
        return Vec::new();
    }
    // SAFETY: after a collision pass `contact` holds `ncon` valid entries owned by
    // `data`, which the borrow keeps alive and unchanged while the slice is read.
    let contacts = unsafe { std::slice::from_raw_parts(d.contact, n) };
    let body = model.geom_bodyid();
    contacts
        .iter()
        .filter_map(|c| {
            let (b1, b2) = (body[c.geom[0] as usize] as usize, body[c.geom[1] as usize] as usize);
            (b1 != 0 && b2 != 0 && c.dist <= -1e-4).then_some((b1, b2, -c.dist))
        })
        .collect()
}

/// Unit quaternion (w, x, y, z) of a row-major rotation matrix.
pub fn mat_to_quat(mat: &[f64; 9]) -> [f64; 4] {
    let mut quat = [0.0; 4];
    // SAFETY: both are fixed-size arrays of the sizes MuJoCo reads and writes.
    unsafe { mju_mat2Quat(&mut quat, mat) };
    quat
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Robot;

    fn robot() -> Robot {
        Robot::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/robots/ao29/ao29.toml")).expect("ao29 loads")
    }

    /// A posture away from the default: every body joint a fifth of its range off centre.
    fn posture(robot: &Robot) -> Vec<f64> {
        let mut q = robot.default_qpos.clone();
        for j in &robot.body_joints {
            q[j.qpos_adr] = 0.5 * (j.range[0] + j.range[1]) + 0.2 * (j.range[1] - j.range[0]);
        }
        q
    }

    #[test]
    fn slices_and_jacobians_agree_with_mujoco_rs() {
        let robot = robot();
        let q = posture(&robot);
        let mut p = Physics::new(&robot.model);
        p.qpos_mut().copy_from_slice(&q);
        p.forward();
        let mut d = robot.make_data();
        d.qpos_mut().copy_from_slice(&q);
        d.forward();
        assert_eq!(p.qpos(), d.qpos());
        assert_eq!(p.site_xpos(), d.site_xpos().as_flattened());
        assert_eq!(p.site_xmat(), d.site_xmat().as_flattened());
        assert_eq!(p.xpos(), d.xpos().as_flattened());
        assert_eq!(p.contacts().len(), d.contact().len());

        let nv = p.nv();
        let site = robot.effectors[1].site_id;
        let (mut jacp, mut jacr) = (vec![f64::NAN; 3 * nv], vec![f64::NAN; 3 * nv]);
        jac_site_into(&d, site, &mut jacp, &mut jacr);
        let (ep, er) = d.jac_site(true, true, site);
        assert_eq!((jacp, jacr), (ep, er));
        assert!(d.jac_site(true, false, site).0.iter().any(|v| *v != 0.0), "the site moves with some joint");
    }

    #[test]
    fn parameters_belong_to_the_private_copy() {
        let robot = robot();
        let mut p = Physics::new(&robot.model);
        let nominal = robot.model.body_mass()[1];
        let (mass, inertia) = p.body_mass_inertia_mut();
        mass[1] *= 2.0;
        inertia[3] *= 2.0;
        assert_eq!(p.body_mass()[1], 2.0 * nominal);
        assert_eq!(robot.model.body_mass()[1], nominal, "the robot's model is untouched");
        assert_eq!(p.body_inertia()[3], 2.0 * robot.model.body_inertia()[1][0]);
    }

    #[test]
    fn stepping_advances_time_and_clearing_warnings_resets_them() {
        let robot = robot();
        let mut p = Physics::new(&robot.model);
        p.qpos_mut().copy_from_slice(&robot.default_qpos);
        p.step();
        assert!((p.time() - p.timestep()).abs() < 1e-15);
        p.set_time(0.0);
        assert_eq!(p.time(), 0.0);
        p.qvel_mut().fill(f64::NAN);
        p.step();
        assert!(p.warning_count(mjtWarning::mjWARN_BADQVEL) > 0, "MuJoCo flags a NaN velocity");
        p.clear_warnings();
        assert_eq!(p.warning_count(mjtWarning::mjWARN_BADQVEL), 0);
    }

    #[test]
    fn matrix_to_quaternion() {
        assert_eq!(mat_to_quat(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]), [1.0, 0.0, 0.0, 0.0]);
        // A quarter turn about z (row-major [[0, -1, 0], [1, 0, 0], [0, 0, 1]]).
        let q = mat_to_quat(&[0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let h = 0.5f64.sqrt();
        assert!((q[0] - h).abs() < 1e-12 && q[1].abs() < 1e-12 && q[2].abs() < 1e-12 && (q[3] - h).abs() < 1e-12, "{q:?}");
    }
}
