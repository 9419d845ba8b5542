//! Per-frame body IK: Levenberg–Marquardt over the floating base and the body joints.

use crate::error::SetupError;
use crate::linalg::cholesky_solve;
use bodyhand_calibrate::{CalibratedTargets, Calibration};
use bodyhand_robot::mj::*;
use bodyhand_robot::physics::jac_site_into;
use bodyhand_robot::Robot;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Solver settings (a `[ik]` table of the retarget config).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IkConfig {
    pub max_iterations: usize,
    /// Stop when the step's norm falls below this (rad / m).
    pub step_tolerance: f64,
    /// Initial Levenberg–Marquardt damping.
    pub initial_damping: f64,
    /// Pull of the body joints toward the default pose.
    pub posture_weight: f64,
    /// Pull of every variable toward the previous frame's solution, at
    /// `smoothness_reference_fps`. The solver scales it by frame rate / reference rate
    /// ([`BodyIk::set_frame_rate`]): the steady lag behind a moving target is about
    /// weight × per-frame motion, and per-frame motion shrinks as the rate grows, so a
    /// weight proportional to the rate keeps the lag (in seconds and radians) the same
    /// whether a clip is solved at 120 Hz offline or at 50 Hz live.
    pub smoothness_weight: f64,
    pub smoothness_reference_fps: f64,
    /// Iteration cap of a cold start (a clip's first frame, solved without the
    /// smoothness term, to convergence).
    pub cold_start_iterations: usize,
    /// Offline clips ([`BodyIk::solve_clip_frame`]): stop once an accepted step lowers the
    /// cost by less than this fraction of it (the last iterations of a converged frame
    /// move the errors by micrometres). [`BodyIk::solve`] (the live loop) keeps the
    /// step-size test only.
    pub relative_cost_tolerance: f64,
    /// With `relative_cost_tolerance`: the relative test stops a frame only once the last
    /// accepted step also moved every effector site by less than this (m). The cost is
    /// a sum over effectors, so a 1% total change can hide a wrist still converging by
    /// millimetres while root and ankles have settled; 0 turns the check off.
    pub effector_step_tolerance: f64,
    /// Hold a body joint that sits at a limit, with the cost's gradient pushing it past
    /// the limit, out of the step (a projected Newton step on the box constraints).
    /// Without it the step keeps proposing to cross the limit and the projection undoes
    /// it, so frames whose solution rests on limits (common on real mocap) converge
    /// slowly and take the iteration cap.
    pub hold_joints_at_limits: bool,
    /// Warm-start each frame from a constant-velocity prediction of the last two
    /// solutions instead of the last one (offline clips; see `Retargeter::retarget`).
    /// Off by default: on real 30 fps clips it lands in worse solutions (wrist errors
    /// 18.8 -> 32 mm at the same iteration count).
    pub predict_warm_start: bool,
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig {
            max_iterations: 25,
            step_tolerance: 1e-5,
            initial_damping: 1e-3,
            posture_weight: 2e-4,
            smoothness_weight: 6e-3,
            smoothness_reference_fps: 120.0,
            cold_start_iterations: 500,
            relative_cost_tolerance: 1e-2,
            effector_step_tolerance: 0.0,
            hold_joints_at_limits: true,
            predict_warm_start: false,
        }
    }
}

/// What one frame's solve did, and how close it got.
#[derive(Debug, Clone, Copy, Default)]
pub struct IkStats {
    pub iterations: usize,
    pub cost: f64,
}

struct IkEffector {
    site: i32,
    position_weight: f64,
    orientation_weight: f64,
}

struct JointVar {
    col: usize,
    dof: usize,
    qpos: usize,
    range: [f64; 2],
    default: f64,
}

/// A reusable solver for one robot and calibration (one per thread: it owns MjData).
pub struct BodyIk {
    model: Arc<MjModel>,
    data: MjData<Arc<MjModel>>,
    cfg: IkConfig,
    /// The smoothness weight of the solve under way (0 for a cold start).
    smoothness: f64,
    /// The smoothness weight at the current frame rate.
    frame_smoothness: f64,
    /// Effector 0 is the root; then the calibration's effectors in order.
    effectors: Vec<IkEffector>,
    joints: Vec<JointVar>,
    root_dof: usize,
    root_qpos: usize,
    n: usize,
    nv: usize,
    // scratch, sized once
    jacp: Vec<f64>,
    jacr: Vec<f64>,
    h: Vec<f64>,
    g: Vec<f64>,
    dq_full: Vec<f64>,
    q_save: Vec<f64>,
    cold_anchor: Vec<f64>,
    target_rot: Vec<[f64; 9]>,
    target_pos: Vec<[f64; 3]>,
    site_before: Vec<[f64; 3]>,
}

fn quat_to_rowmajor(q: [f64; 4]) -> [f64; 9] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let (w, x, y, z) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
    [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    ]
}

/// log(R·R̂ᵀ) as a world-frame rotation vector.
pub(crate) fn rotation_error(r: &[f64; 9], t: &[f64; 9]) -> [f64; 3] {
    // E = R Tᵀ, row-major
    let mut e = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            e[i * 3 + j] = r[i * 3] * t[j * 3] + r[i * 3 + 1] * t[j * 3 + 1] + r[i * 3 + 2] * t[j * 3 + 2];
        }
    }
    let cos = ((e[0] + e[4] + e[8] - 1.0) * 0.5).clamp(-1.0, 1.0);
    let angle = cos.acos();
    let v = [e[7] - e[5], e[2] - e[6], e[3] - e[1]];
    let s = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if s < 1e-9 {
        if angle < 1e-6 {
            return [0.5 * v[0], 0.5 * v[1], 0.5 * v[2]];
        }
        // angle ≈ π: axis from the diagonal of (E + I)/2
        let axis = [((e[0] + 1.0) * 0.5).max(0.0).sqrt(), ((e[4] + 1.0) * 0.5).max(0.0).sqrt(), ((e[8] + 1.0) * 0.5).max(0.0).sqrt()];
        return [axis[0] * angle, axis[1] * angle, axis[2] * angle];
    }
    let k = angle / s;
    [v[0] * k, v[1] * k, v[2] * k]
}

impl BodyIk {
    pub fn new(robot: &Robot, calibration: &Calibration, cfg: IkConfig) -> Result<BodyIk, SetupError> {
        let mut effectors = Vec::new();
        let root = robot.effector("root").ok_or(SetupError::NoRoot)?;
        effectors.push(IkEffector {
            site: root.site_id as i32,
            position_weight: root.position_weight,
            orientation_weight: root.orientation_weight,
        });
        for e in &calibration.effectors {
            let r = robot
                .effector(&e.name)
                .ok_or_else(|| SetupError::UnknownEffector { effector: e.name.clone(), robot: robot.name.clone() })?;
            effectors.push(IkEffector {
                site: r.site_id as i32,
                position_weight: r.position_weight,
                orientation_weight: r.orientation_weight,
            });
        }
        let joints: Vec<JointVar> = robot
            .body_joints
            .iter()
            .enumerate()
            .map(|(i, j)| JointVar { col: 6 + i, dof: j.dof_adr, qpos: j.qpos_adr, range: j.range, default: j.default_pos })
            .collect();
        let n = 6 + joints.len();
        if n > 64 {
            return Err(SetupError::TooManyJoints { robot: robot.name.clone(), joints: joints.len(), max: 58 });
        }
        let nv = robot.nv();
        let ne = effectors.len();
        Ok(BodyIk {
            model: robot.model.clone(),
            data: MjData::new(robot.model.clone()),
            smoothness: cfg.smoothness_weight,
            frame_smoothness: cfg.smoothness_weight,
            cfg,
            effectors,
            joints,
            root_dof: robot.root_dof_adr,
            root_qpos: robot.root_qpos_adr,
            n,
            nv,
            jacp: vec![0.0; 3 * nv],
            jacr: vec![0.0; 3 * nv],
            h: vec![0.0; n * n],
            g: vec![0.0; n],
            dq_full: vec![0.0; nv],
            q_save: vec![0.0; robot.nq()],
            cold_anchor: vec![0.0; robot.nq()],
            target_rot: vec![[0.0; 9]; ne],
            target_pos: vec![[0.0; 3]; ne],
            site_before: vec![[0.0; 3]; ne],
        })
    }

    pub fn effector_count(&self) -> usize {
        self.effectors.len()
    }

    fn kinematics(&mut self, with_com: bool) {
        self.data.kinematics();
        if with_com {
            self.data.com_pos();
        }
    }

    /// Weighted cost at the current kinematics.
    fn cost(&self, prev: &[f64]) -> f64 {
        let sx = self.data.site_xpos();
        let sm = self.data.site_xmat();
        let mut c = 0.0;
        for (k, e) in self.effectors.iter().enumerate() {
            let p = sx[e.site as usize];
            let t = self.target_pos[k];
            let dp = [(p[0] - t[0]), (p[1] - t[1]), (p[2] - t[2])];
            c += e.position_weight * e.position_weight * (dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2]);
            if e.orientation_weight > 0.0 {
                let r = rotation_error(&sm[e.site as usize], &self.target_rot[k]);
                c += e.orientation_weight * e.orientation_weight * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
            }
        }
        let q = self.data.qpos();
        for j in &self.joints {
            let d0 = q[j.qpos] - j.default;
            let d1 = q[j.qpos] - prev[j.qpos];
            c += self.cfg.posture_weight * d0 * d0 + self.smoothness * d1 * d1;
        }
        for a in 0..3 {
            let d1 = q[self.root_qpos + a] - prev[self.root_qpos + a];
            c += self.smoothness * d1 * d1;
        }
        c
    }

    /// Solves one frame. `qpos` is the warm start on entry and the solution on exit;
    /// `prev` is the previous frame's solution (the smoothness anchor; pass the warm
    /// start for the first frame). Writes per-effector position error (m) and
    /// orientation error (rad) into `pos_err` / `ori_err` (effector 0 = root).
    /// Sets the rate the next frames arrive at (Hz): the smoothness weight becomes
    /// `smoothness_weight × fps / smoothness_reference_fps`.
    pub fn set_frame_rate(&mut self, fps: f64) {
        let r = self.cfg.smoothness_reference_fps;
        self.frame_smoothness =
            if fps.is_finite() && fps > 0.0 && r > 0.0 { self.cfg.smoothness_weight * fps / r } else { self.cfg.smoothness_weight };
    }

    pub fn solve(
        &mut self,
        targets: &CalibratedTargets,
        qpos: &mut [f64],
        prev: &[f64],
        pos_err: &mut [f64],
        ori_err: &mut [f64],
    ) -> IkStats {
        self.solve_with(targets, qpos, prev, pos_err, ori_err, self.frame_smoothness, self.cfg.max_iterations, 0.0)
    }

    /// [`Self::solve`] for a frame of an offline clip: also stops on
    /// `relative_cost_tolerance`.
    pub fn solve_clip_frame(
        &mut self,
        targets: &CalibratedTargets,
        qpos: &mut [f64],
        prev: &[f64],
        pos_err: &mut [f64],
        ori_err: &mut [f64],
    ) -> IkStats {
        let tol = self.cfg.relative_cost_tolerance;
        self.solve_with(targets, qpos, prev, pos_err, ori_err, self.frame_smoothness, self.cfg.max_iterations, tol)
    }

    /// Solves a frame with no previous solution (a clip's first frame) to convergence:
    /// no smoothness term, up to `cold_start_iterations`. `qpos` is the initial guess
    /// on entry and the solution on exit; errors as in [`Self::solve`].
    pub fn solve_cold(&mut self, targets: &CalibratedTargets, qpos: &mut [f64], pos_err: &mut [f64], ori_err: &mut [f64]) -> IkStats {
        // prev only feeds the smoothness term, which is off here
        let mut anchor = std::mem::take(&mut self.cold_anchor);
        anchor.copy_from_slice(qpos);
        let stats = self.solve_with(targets, qpos, &anchor, pos_err, ori_err, 0.0, self.cfg.cold_start_iterations, 0.0);
        self.cold_anchor = anchor;
        stats
    }

    fn solve_with(
        &mut self,
        targets: &CalibratedTargets,
        qpos: &mut [f64],
        prev: &[f64],
        pos_err: &mut [f64],
        ori_err: &mut [f64],
        smoothness: f64,
        max_iterations: usize,
        relative_cost_tolerance: f64,
    ) -> IkStats {
        self.smoothness = smoothness;
        self.target_pos[0] = targets.root.pos;
        self.target_rot[0] = quat_to_rowmajor(targets.root.quat);
        for (k, t) in targets.effectors.iter().enumerate() {
            self.target_pos[k + 1] = t.pos;
            self.target_rot[k + 1] = quat_to_rowmajor(t.quat);
        }
        self.data.qpos_mut().copy_from_slice(qpos);
        self.kinematics(true);
        let mut cost = self.cost(prev);
        let mut lambda = self.cfg.initial_damping;
        let n = self.n;
        let mut iterations = 0;
        for _ in 0..max_iterations {
            iterations += 1;
            self.build_normal_equations(prev);
            if self.cfg.hold_joints_at_limits {
                self.hold_bound_joints();
            }
            for i in 0..n {
                self.h[i * n + i] += lambda * (1.0 + self.h[i * n + i]);
            }
            for v in self.g.iter_mut() {
                *v = -*v;
            }
            if !cholesky_solve(&mut self.h, &mut self.g, n) {
                lambda *= 10.0;
                continue;
            }
            let step = self.g.iter().map(|v| v * v).sum::<f64>().sqrt();
            // trial step
            self.q_save.copy_from_slice(self.data.qpos());
            let check_effectors = relative_cost_tolerance > 0.0 && self.cfg.effector_step_tolerance > 0.0;
            if check_effectors {
                let sx = self.data.site_xpos();
                for (k, e) in self.effectors.iter().enumerate() {
                    self.site_before[k] = sx[e.site as usize];
                }
            }
            self.dq_full.iter_mut().for_each(|v| *v = 0.0);
            for a in 0..6 {
                self.dq_full[self.root_dof + a] = self.g[a];
            }
            for j in &self.joints {
                self.dq_full[j.dof] = self.g[j.col];
            }
            self.model.integrate_pos(self.data.qpos_mut(), &self.dq_full, 1.0);
            {
                let q = self.data.qpos_mut();
                for j in &self.joints {
                    q[j.qpos] = q[j.qpos].clamp(j.range[0], j.range[1]);
                }
            }
            self.kinematics(false);
            let trial = self.cost(prev);
            if trial < cost {
                let improvement = cost - trial;
                cost = trial;
                lambda = (lambda * 0.3).max(1e-7);
                self.data.com_pos();
                let relative_stop = improvement < relative_cost_tolerance * cost
                    && (!check_effectors || self.max_effector_move() < self.cfg.effector_step_tolerance);
                if step < self.cfg.step_tolerance || improvement < 1e-12 * (1.0 + cost) || relative_stop {
                    break;
                }
            } else {
                self.data.qpos_mut().copy_from_slice(&self.q_save);
                self.kinematics(true);
                lambda *= 10.0;
                if lambda > 1e6 || step < self.cfg.step_tolerance {
                    break;
                }
            }
        }
        qpos.copy_from_slice(self.data.qpos());
        let sx = self.data.site_xpos();
        let sm = self.data.site_xmat();
        for (k, e) in self.effectors.iter().enumerate() {
            let p = sx[e.site as usize];
            let t = self.target_pos[k];
            pos_err[k] = ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2)).sqrt();
            let r = rotation_error(&sm[e.site as usize], &self.target_rot[k]);
            ori_err[k] = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        }
        IkStats { iterations, cost }
    }

    /// Removes from the normal equations every body joint at a limit whose descent
    /// direction (-g) points past it: its row and column become the identity's, its
    /// gradient 0, so the step leaves it where it is.
    fn hold_bound_joints(&mut self) {
        let n = self.n;
        let q = self.data.qpos();
        for j in &self.joints {
            let (v, g) = (q[j.qpos], self.g[j.col]);
            let span = 1e-9 * (1.0 + j.range[1].abs().max(j.range[0].abs()));
            if (v <= j.range[0] + span && g > 0.0) || (v >= j.range[1] - span && g < 0.0) {
                let c = j.col;
                for a in 0..n {
                    self.h[a * n + c] = 0.0;
                    self.h[c * n + a] = 0.0;
                }
                self.h[c * n + c] = 1.0;
                self.g[c] = 0.0;
            }
        }
    }

    /// The largest distance an effector site moved from `site_before` (m).
    fn max_effector_move(&self) -> f64 {
        let sx = self.data.site_xpos();
        let mut m2: f64 = 0.0;
        for (k, e) in self.effectors.iter().enumerate() {
            let (p, b) = (sx[e.site as usize], self.site_before[k]);
            m2 = m2.max((p[0] - b[0]).powi(2) + (p[1] - b[1]).powi(2) + (p[2] - b[2]).powi(2));
        }
        m2.sqrt()
    }

    /// H = Σ w² JᵀJ + regularizers, g = Σ w² Jᵀe + regularizer gradients, at the
    /// current kinematics (comPos done).
    fn build_normal_equations(&mut self, prev: &[f64]) {
        let n = self.n;
        let nv = self.nv;
        self.h.iter_mut().for_each(|v| *v = 0.0);
        self.g.iter_mut().for_each(|v| *v = 0.0);
        let cols: [usize; 6] = std::array::from_fn(|a| self.root_dof + a);
        for k in 0..self.effectors.len() {
            let e = &self.effectors[k];
            jac_site_into(&self.data, e.site as usize, &mut self.jacp, &mut self.jacr);
            let p = self.data.site_xpos()[e.site as usize];
            let t = self.target_pos[k];
            let ep = [p[0] - t[0], p[1] - t[1], p[2] - t[2]];
            let eo = if e.orientation_weight > 0.0 {
                rotation_error(&self.data.site_xmat()[e.site as usize], &self.target_rot[k])
            } else {
                [0.0; 3]
            };
            for (jac, err, w) in [(&self.jacp, ep, e.position_weight), (&self.jacr, eo, e.orientation_weight)] {
                if w == 0.0 {
                    continue;
                }
                let w2 = w * w;
                for r in 0..3 {
                    let row = &jac[r * nv..(r + 1) * nv];
                    // gather the active columns of this row
                    let mut jr = [0.0f64; 64];
                    for (c, &dof) in cols.iter().enumerate() {
                        jr[c] = row[dof];
                    }
                    for jv in &self.joints {
                        jr[jv.col] = row[jv.dof];
                    }
                    for a in 0..n {
                        if jr[a] == 0.0 {
                            continue;
                        }
                        let wa = w2 * jr[a];
                        self.g[a] += wa * err[r];
                        for b in a..n {
                            self.h[a * n + b] += wa * jr[b];
                        }
                    }
                }
            }
        }
        let q = self.data.qpos();
        for jv in &self.joints {
            let i = jv.col;
            self.h[i * n + i] += self.cfg.posture_weight + self.smoothness;
            self.g[i] += self.cfg.posture_weight * (q[jv.qpos] - jv.default) + self.smoothness * (q[jv.qpos] - prev[jv.qpos]);
        }
        for a in 0..3 {
            self.h[a * n + a] += self.smoothness;
            self.g[a] += self.smoothness * (q[self.root_qpos + a] - prev[self.root_qpos + a]);
        }
        for a in 0..n {
            for b in 0..a {
                self.h[a * n + b] = self.h[b * n + a];
            }
        }
    }
}
