//! One human clip through calibration targets and body IK into a [`RetargetedClip`].

use crate::clip::{RetargetMeta, RetargetedClip};
use crate::error::SetupError;
use crate::ik::{BodyIk, IkConfig};
use bodyhand_calibrate::{Calibration, TargetGenerator};
use bodyhand_motion::canonical::HumanClip;
use bodyhand_robot::Robot;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Everything needed to retarget clips for one robot and calibration; one
/// [`BodyIk`] per worker thread comes from [`Retargeter::solver`].
pub struct Retargeter<'a> {
    pub robot: &'a Robot,
    pub calibration: &'a Calibration,
    generator: TargetGenerator,
    cfg: IkConfig,
    effector_names: Vec<String>,
    /// Root effector site pose in the root body frame (to place the base from a target).
    site_in_root: (Vector3<f64>, UnitQuaternion<f64>),
}

fn uq(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
}

impl<'a> Retargeter<'a> {
    /// What the outputs of this retargeter depend on — robot, its model's sizes,
    /// calibration, IK settings — as a SHA-256 hex digest. A batch folder records it, so a
    /// rerun never mixes clips made another way.
    pub fn fingerprint(&self) -> String {
        bodyhand_fileio::Fingerprint::new().part(self.robot.signature()).json(self.calibration).json(&self.cfg).hex()
    }

    pub fn new(robot: &'a Robot, calibration: &'a Calibration, cfg: IkConfig) -> Result<Self, SetupError> {
        if calibration.robot != robot.name {
            return Err(SetupError::OtherRobot { calibration: calibration.robot.clone(), robot: robot.name.clone() });
        }
        let root = robot.effector("root").ok_or(SetupError::NoRoot)?;
        if root.body_id != robot.root_body {
            return Err(SetupError::RootOffBody { robot: robot.name.clone() });
        }
        let site_in_root = (Vector3::from(robot.model.site_pos()[root.site_id]), uq(robot.model.site_quat()[root.site_id]));
        let mut effector_names = vec!["root".to_string()];
        effector_names.extend(calibration.effectors.iter().map(|e| e.name.clone()));
        Ok(Retargeter { robot, calibration, generator: calibration.target_generator()?, cfg, effector_names, site_in_root })
    }

    pub fn solver(&self) -> BodyIk {
        BodyIk::new(self.robot, self.calibration, self.cfg.clone()).expect("validated in Retargeter::new")
    }

    pub fn effector_names(&self) -> &[String] {
        &self.effector_names
    }

    /// Retargets a whole clip: the first frame solved to convergence from the default
    /// pose placed on the root target, every later one warm-started from the last
    /// solution (or, with `predict_warm_start`, from a constant-velocity prediction of the
    /// last two; the smoothness term pulls toward the last solution either way) and
    /// stopped on the relative cost tolerance.
    pub fn retarget(&self, ik: &mut BodyIk, clip: &HumanClip) -> RetargetedClip {
        let robot = self.robot;
        let nq = robot.nq();
        let ne = ik.effector_count();
        let mut q = robot.default_qpos.clone();
        // the calibration applies to its own subject: scale this clip's performer to it
        let generator = self.generator.for_subject(clip.subject_height);
        let mut targets = generator.new_targets();
        let (mut pe, mut oe) = (vec![0.0; ne], vec![0.0; ne]);
        let mut out = RetargetedClip {
            meta: RetargetMeta {
                name: clip.name.clone(),
                robot: robot.name.clone(),
                calibration_mode: self.calibration.mode,
                fps: clip.fps,
                nq,
                effectors: self.effector_names.clone(),
                source: clip.source.clone(),
                mapping: clip.mapping.clone(),
                regime: clip.regime.clone(),
                subject_height: clip.subject_height,
                flags: clip.flags.clone(),
                mirror_of: clip.mirror_of.clone(),
                mean_iterations: 0.0,
            },
            qpos: Vec::with_capacity(clip.frames.len()),
            qpos_50hz: Vec::new(),
            targets: Vec::with_capacity(clip.frames.len()),
            pos_err: Vec::with_capacity(clip.frames.len()),
            ori_err: Vec::with_capacity(clip.frames.len()),
            human: clip.clone(),
        };
        let mut prev = q.clone();
        let mut prev2 = q.clone();
        let mut iterations = 0usize;
        ik.set_frame_rate(clip.fps);
        for (f, frame) in clip.frames.iter().enumerate() {
            generator.targets_into(frame, &mut targets);
            if f == 0 {
                // place the base on the root target, then converge from the default pose
                let rot = uq(targets.root.quat) * self.site_in_root.1.inverse();
                let pos = Vector3::from(targets.root.pos) - rot * self.site_in_root.0;
                let a = robot.root_qpos_adr;
                q[a..a + 3].copy_from_slice(pos.as_slice());
                q[a + 3..a + 7].copy_from_slice(&[rot.w, rot.i, rot.j, rot.k]);
                iterations += ik.solve_cold(&targets, &mut q, &mut pe, &mut oe).iterations;
            } else {
                if f >= 2 && self.cfg.predict_warm_start {
                    self.predict(&prev2, &prev, &mut q);
                }
                iterations += ik.solve_clip_frame(&targets, &mut q, &prev, &mut pe, &mut oe).iterations;
            }
            prev2.copy_from_slice(&prev);
            prev.copy_from_slice(&q);
            out.qpos.push(q.clone());
            out.targets.push(targets.clone());
            out.pos_err.push(pe.clone());
            out.ori_err.push(oe.clone());
        }
        out.meta.mean_iterations = iterations as f64 / clip.frames.len().max(1) as f64;
        out.qpos_50hz = resample_qpos(&out.qpos, clip.fps, bodyhand_motion::timing::CONTROL_HZ, robot.root_qpos_adr);
        out
    }
}

impl Retargeter<'_> {
    /// `q = b + (b - a)` for the root position and the body joints (within their ranges),
    /// `R_b (R_a^-1 R_b)` for the root orientation; other coordinates (hands) stay `b`.
    fn predict(&self, a: &[f64], b: &[f64], q: &mut [f64]) {
        let robot = self.robot;
        q.copy_from_slice(b);
        let r = robot.root_qpos_adr;
        for k in 0..3 {
            q[r + k] = 2.0 * b[r + k] - a[r + k];
        }
        let (ra, rb) = (uq([a[r + 3], a[r + 4], a[r + 5], a[r + 6]]), uq([b[r + 3], b[r + 4], b[r + 5], b[r + 6]]));
        let rp = rb * (ra.inverse() * rb);
        q[r + 3..r + 7].copy_from_slice(&[rp.w, rp.i, rp.j, rp.k]);
        for j in &robot.body_joints {
            let i = j.qpos_adr;
            q[i] = (2.0 * b[i] - a[i]).clamp(j.range[0], j.range[1]);
        }
    }
}

/// Resamples a qpos trajectory: linear for positions and joints, slerp for the base
/// quaternion.
pub fn resample_qpos(qpos: &[Vec<f64>], fps: f64, target_fps: f64, root_qpos_adr: usize) -> Vec<Vec<f64>> {
    if qpos.is_empty() {
        return Vec::new();
    }
    let duration = (qpos.len() - 1) as f64 / fps;
    let n = (duration * target_fps + 1e-9).floor() as usize + 1;
    let a = root_qpos_adr;
    (0..n)
        .map(|k| {
            let s = (k as f64 / target_fps * fps).min((qpos.len() - 1) as f64);
            let i = (s.floor() as usize).min(qpos.len() - 1);
            let j = (i + 1).min(qpos.len() - 1);
            let w = s - i as f64;
            let mut q: Vec<f64> = qpos[i].iter().zip(&qpos[j]).map(|(x, y)| x + w * (y - x)).collect();
            let qa = uq([qpos[i][a + 3], qpos[i][a + 4], qpos[i][a + 5], qpos[i][a + 6]]);
            let qb = uq([qpos[j][a + 3], qpos[j][a + 4], qpos[j][a + 5], qpos[j][a + 6]]);
            let r = qa.slerp(&qb, w);
            q[a + 3..a + 7].copy_from_slice(&[r.w, r.i, r.j, r.k]);
            q
        })
        .collect()
}
