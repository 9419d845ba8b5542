//! The calibration fit: root calibration, orientation offsets, and the per-effector
//! (or per bilateral pair) linear least squares with its identifiability check.

use crate::error::UnknownMode;
use crate::pairs::PairSet;
use crate::rotation::{mat_to_quat, mean_rotation, quat_to_mat};
use bodyhand_motion::canonical::body_joint_index;
use bodyhand_robot::Robot;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct CalibError {
    pub file: PathBuf,
    pub message: String,
}

impl CalibError {
    pub fn new(file: &Path, message: impl Into<String>) -> Self {
        CalibError { file: file.to_path_buf(), message: message.into() }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Root-frame triaxial scales and effector offsets from all paired poses.
    Triaxial,
    /// One height-ratio scale, offsets from the T-pose alone (the baseline, design.md §5.6).
    Scalar,
}

impl std::str::FromStr for Mode {
    type Err = UnknownMode;
    fn from_str(s: &str) -> Result<Self, UnknownMode> {
        match s {
            "triaxial" => Ok(Mode::Triaxial),
            "scalar" => Ok(Mode::Scalar),
            _ => Err(UnknownMode(s.to_string())),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RootCalibration {
    /// Robot root height = height_ratio × human root height.
    pub height_ratio: f64,
    /// Robot horizontal root displacement = horizontal_scale × human displacement.
    pub horizontal_scale: f64,
    /// R^r_root = R^h_root · orientation_offset (w,x,y,z).
    pub orientation_offset: [f64; 4],
    /// RMS of the root height fit over the poses (mm).
    pub height_residual_mm: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EffectorCalibration {
    pub name: String,
    pub human_joint: String,
    /// Diagonal of S_j, along the human root frame's x (forward), y (left), z (up).
    /// For a ground-contact effector the axes are the world's horizontal and vertical
    /// ones and the horizontal entries are the root's `horizontal_scale`.
    pub scale: [f64; 3],
    /// d_j in the effector frame (m).
    pub offset: [f64; 3],
    /// R^off_j (w,x,y,z): R̂_j = R^h_j · R^off_j.
    pub orientation_offset: [f64; 4],
    /// A ground-contact effector (the profile's `ground_contact`): its target is
    /// horizontal_scale × the human joint's world horizontal position, and the root
    /// target's height plus the fitted vertical scale × the joint's height relative
    /// to the human root, plus R̂_j d_j. A planted human foot gives a planted robot
    /// foot whatever the pelvis does. Calibrations written before the field load as
    /// false (the plain root-frame model).
    #[serde(default)]
    pub ground_contact: bool,
    /// Effectors fitted jointly with this one (shared scales).
    pub fitted_with: Vec<String>,
    pub rank: usize,
    pub unknowns: usize,
    pub condition_number: f64,
    /// Position fit residual over the poses, RMS (mm).
    pub residual_rms_mm: f64,
    /// Position fit residual per pose (mm), in pair-file order.
    pub residual_per_pose_mm: Vec<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Calibration {
    pub robot: String,
    pub mode: Mode,
    pub poses: Vec<String>,
    pub subject_height: f64,
    pub root: RootCalibration,
    pub effectors: Vec<EffectorCalibration>,
    /// Smallest rank over the fitted design matrices, and the largest condition number.
    pub rank: usize,
    pub condition_number: f64,
}

/// One effector in one pose, everything the fit needs, in the shared world frame.
#[derive(Debug, Clone)]
pub struct EffectorSample {
    /// Human root orientation R^h_r.
    pub human_root_rot: Matrix3<f64>,
    /// Human effector position relative to the human root, Δp^h.
    pub human_rel: Vector3<f64>,
    /// Human effector orientation R^h_j.
    pub human_rot: Matrix3<f64>,
    /// Robot effector position relative to the robot root.
    pub robot_rel: Vector3<f64>,
    pub robot_rot: Matrix3<f64>,
}

/// Result of fitting one group (one effector, or a bilateral pair with shared scales).
#[derive(Debug, Clone)]
pub struct GroupFit {
    pub scale: Vector3<f64>,
    pub offsets: Vec<Vector3<f64>>,
    pub orientation_offsets: Vec<Matrix3<f64>>,
    pub rank: usize,
    pub unknowns: usize,
    pub condition_number: f64,
    /// residual[member][pose] (m)
    pub residuals: Vec<Vec<f64>>,
}

/// R^off = mean over poses of (R^h)ᵀ R^r.
fn orientation_offset(samples: &[EffectorSample]) -> Matrix3<f64> {
    let rs: Vec<_> = samples.iter().map(|s| s.human_rot.transpose() * s.robot_rot).collect();
    mean_rotation(&rs)
}

fn predict(s: &EffectorSample, scale: &Vector3<f64>, offset: &Vector3<f64>, r_off: &Matrix3<f64>) -> Vector3<f64> {
    let local = s.human_root_rot.transpose() * s.human_rel;
    s.human_root_rot * local.component_mul(scale) + s.human_rot * r_off * offset
}

/// Triaxial fit of one group: `members[m][k]` is member m in pose k. Shared scales,
/// one offset per member. Refuses a rank-deficient design.
pub fn fit_triaxial(members: &[Vec<EffectorSample>]) -> Result<GroupFit, (usize, usize, f64)> {
    let m_count = members.len();
    let k_count = members[0].len();
    let unknowns = 3 + 3 * m_count;
    let r_offs: Vec<_> = members.iter().map(|s| orientation_offset(s)).collect();
    let mut a = DMatrix::<f64>::zeros(3 * k_count * m_count, unknowns);
    let mut b = DVector::<f64>::zeros(3 * k_count * m_count);
    for (m, samples) in members.iter().enumerate() {
        for (k, s) in samples.iter().enumerate() {
            let row = 3 * (m * k_count + k);
            let local = s.human_root_rot.transpose() * s.human_rel;
            let rhat = s.human_rot * r_offs[m];
            for r in 0..3 {
                for c in 0..3 {
                    a[(row + r, c)] = s.human_root_rot[(r, c)] * local[c];
                    a[(row + r, 3 + 3 * m + c)] = rhat[(r, c)];
                }
                b[row + r] = s.robot_rel[r];
            }
        }
    }
    let svd = a.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    let rank = svd.singular_values.iter().filter(|&&v| v > smax * 1e-7).count();
    let cond = if smin > 0.0 { smax / smin } else { f64::INFINITY };
    if rank < unknowns {
        return Err((rank, unknowns, cond));
    }
    let x = svd.solve(&b, smax * 1e-12).expect("U and V were computed");
    let scale = Vector3::new(x[0], x[1], x[2]);
    let offsets: Vec<_> = (0..m_count).map(|m| Vector3::new(x[3 + 3 * m], x[4 + 3 * m], x[5 + 3 * m])).collect();
    let residuals = members
        .iter()
        .enumerate()
        .map(|(m, ss)| ss.iter().map(|s| (predict(s, &scale, &offsets[m], &r_offs[m]) - s.robot_rel).norm()).collect())
        .collect();
    Ok(GroupFit { scale, offsets, orientation_offsets: r_offs, rank, unknowns, condition_number: cond, residuals })
}

/// Residual (m) above which a pose is down-weighted in the ground-contact fit.
const HUBER_DELTA_M: f64 = 0.02;
const HUBER_ITERATIONS: usize = 20;

fn predict_ground_contact(s: &EffectorSample, scale: &Vector3<f64>, offset: &Vector3<f64>, r_off: &Matrix3<f64>) -> Vector3<f64> {
    s.human_rel.component_mul(scale) + s.human_rot * r_off * offset
}

/// Fit of a ground-contact group: horizontal scale fixed to the root's
/// `horizontal_scale` (world x, y), a shared vertical scale and one offset per member,
/// from `members[m][k]` as in [`fit_triaxial`]. Refuses a rank-deficient design.
pub fn fit_ground_contact(members: &[Vec<EffectorSample>], horizontal_scale: f64) -> Result<GroupFit, (usize, usize, f64)> {
    let m_count = members.len();
    let k_count = members[0].len();
    let unknowns = 1 + 3 * m_count;
    let r_offs: Vec<_> = members.iter().map(|s| orientation_offset(s)).collect();
    let mut a = DMatrix::<f64>::zeros(3 * k_count * m_count, unknowns);
    let mut b = DVector::<f64>::zeros(3 * k_count * m_count);
    for (m, samples) in members.iter().enumerate() {
        for (k, s) in samples.iter().enumerate() {
            let row = 3 * (m * k_count + k);
            let rhat = s.human_rot * r_offs[m];
            for r in 0..3 {
                for c in 0..3 {
                    a[(row + r, 1 + 3 * m + c)] = rhat[(r, c)];
                }
                b[row + r] = s.robot_rel[r];
            }
            b[row] -= horizontal_scale * s.human_rel.x;
            b[row + 1] -= horizontal_scale * s.human_rel.y;
            a[(row + 2, 0)] = s.human_rel.z;
        }
    }
    let svd = a.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    let rank = svd.singular_values.iter().filter(|&&v| v > smax * 1e-7).count();
    let cond = if smin > 0.0 { smax / smin } else { f64::INFINITY };
    if rank < unknowns {
        return Err((rank, unknowns, cond));
    }
    let mut x = svd.solve(&b, smax * 1e-12).expect("U and V were computed");
    // The horizontal scale is fixed, so a pose whose robot posture differs from the
    // human's (a squat with the robot's pelvis over its feet) cannot be absorbed by a
    // scale and would shift the offsets of every other pose: reweight poses by their
    // residual (Huber, iteratively reweighted) so the offsets come from the poses the
    // model represents; the outlying pose keeps its honest residual in the report.
    for _ in 0..HUBER_ITERATIONS {
        let r = &b - &a * &x;
        let mut wa = a.clone();
        let mut wb = b.clone();
        for block in 0..k_count * m_count {
            let row = 3 * block;
            let norm = (r[row].powi(2) + r[row + 1].powi(2) + r[row + 2].powi(2)).sqrt();
            let w = if norm > HUBER_DELTA_M { (HUBER_DELTA_M / norm).sqrt() } else { 1.0 };
            for rr in row..row + 3 {
                wa.row_mut(rr).scale_mut(w);
                wb[rr] *= w;
            }
        }
        let wsvd = wa.svd(true, true);
        let wmax = wsvd.singular_values.max();
        if wsvd.singular_values.iter().filter(|&&v| v > wmax * 1e-7).count() < unknowns {
            break;
        }
        x = wsvd.solve(&wb, wmax * 1e-12).expect("U and V were computed");
    }
    let scale = Vector3::new(horizontal_scale, horizontal_scale, x[0]);
    let offsets: Vec<_> = (0..m_count).map(|m| Vector3::new(x[1 + 3 * m], x[2 + 3 * m], x[3 + 3 * m])).collect();
    let residuals = members
        .iter()
        .enumerate()
        .map(|(m, ss)| ss.iter().map(|s| (predict_ground_contact(s, &scale, &offsets[m], &r_offs[m]) - s.robot_rel).norm()).collect())
        .collect();
    Ok(GroupFit { scale, offsets, orientation_offsets: r_offs, rank, unknowns, condition_number: cond, residuals })
}

/// Scalar baseline: isotropic scale `s`, offsets and orientation offsets from pose `t`.
/// (The ground-contact model with an isotropic scale equal to the root's is the same
/// model, so ground-contact effectors share this fit.)
pub fn fit_scalar(members: &[Vec<EffectorSample>], s: f64, t: usize) -> GroupFit {
    let scale = Vector3::repeat(s);
    let r_offs: Vec<_> = members.iter().map(|ss| ss[t].human_rot.transpose() * ss[t].robot_rot).collect();
    let offsets: Vec<_> = members
        .iter()
        .zip(&r_offs)
        .map(|(ss, r_off)| {
            let p = &ss[t];
            (p.human_rot * r_off).transpose() * (p.robot_rel - p.human_rel * s)
        })
        .collect();
    let residuals = members
        .iter()
        .enumerate()
        .map(|(m, ss)| ss.iter().map(|p| (predict(p, &scale, &offsets[m], &r_offs[m]) - p.robot_rel).norm()).collect())
        .collect();
    GroupFit { scale, offsets, orientation_offsets: r_offs, rank: 3, unknowns: 3, condition_number: 1.0, residuals }
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
    }
}

/// Calibrates `robot` from `pairs` (read from `path`, named in errors).
pub fn calibrate(robot: &Robot, pairs: &PairSet, mode: Mode, path: &Path) -> Result<Calibration, CalibError> {
    let e = |m: String| CalibError::new(path, m);
    let root = robot.effector("root").ok_or_else(|| e(format!("robot '{}' has no effector named 'root'", robot.name)))?;
    let root_idx = robot.effectors.iter().position(|x| x.name == "root").expect("found above");
    let human_root = body_joint_index(&root.human_joint)
        .ok_or_else(|| e(format!("effector 'root' names unknown human joint '{}'", root.human_joint)))?;
    let fks = pairs
        .poses
        .iter()
        .map(|p| p.robot.forward(robot).map_err(|m| e(format!("pose '{}': {m}", p.name))))
        .collect::<Result<Vec<_>, _>>()?;
    let t_pose = pairs
        .poses
        .iter()
        .position(|p| {
            let n = p.name.to_ascii_lowercase().replace(['-', '_', ' '], "");
            n == "tpose"
        })
        .unwrap_or(0);

    // Root: orientation offset, height ratio.
    let root_rot_h: Vec<Matrix3<f64>> = pairs.poses.iter().map(|p| quat_to_mat(p.human.body_quat[human_root])).collect();
    let root_pos_h: Vec<Vector3<f64>> = pairs.poses.iter().map(|p| Vector3::from(p.human.body_pos[human_root])).collect();
    let (root_off, height_ratio) = match mode {
        Mode::Triaxial => {
            let offs: Vec<_> = (0..fks.len()).map(|k| root_rot_h[k].transpose() * fks[k].site_rot[root_idx]).collect();
            let num: f64 = (0..fks.len()).map(|k| fks[k].site_pos[root_idx].z * root_pos_h[k].z).sum();
            let den: f64 = root_pos_h.iter().map(|p| p.z * p.z).sum();
            if !(den > 0.0) {
                return Err(e("human root heights are all zero; cannot calibrate the root height".into()));
            }
            (mean_rotation(&offs), num / den)
        }
        Mode::Scalar => {
            let s = bodyhand_robot::standing_height(robot) / pairs.subject_height;
            (root_rot_h[t_pose].transpose() * fks[t_pose].site_rot[root_idx], s)
        }
    };
    let height_res: Vec<f64> = (0..fks.len()).map(|k| fks[k].site_pos[root_idx].z - height_ratio * root_pos_h[k].z).collect();
    let scalar_s = bodyhand_robot::standing_height(robot) / pairs.subject_height;
    if !(scalar_s.is_finite() && scalar_s > 0.0) {
        return Err(e(format!("subject_height {} must be positive", pairs.subject_height)));
    }

    // Effector groups: bilateral pairs (left_X, right_X) share scales.
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (i, eff) in robot.effectors.iter().enumerate() {
        if i == root_idx || groups.iter().flatten().any(|&g| g == i) {
            continue;
        }
        let partner =
            eff.name.strip_prefix("left_").and_then(|rest| robot.effectors.iter().position(|o| o.name == format!("right_{rest}")));
        groups.push(match partner {
            Some(p) => vec![i, p],
            None => vec![i],
        });
    }

    let mut effectors = Vec::new();
    let (mut min_rank, mut max_cond) = (usize::MAX, 1.0f64);
    for g in &groups {
        let members: Vec<Vec<EffectorSample>> = g
            .iter()
            .map(|&i| {
                let hj = body_joint_index(&robot.effectors[i].human_joint).ok_or_else(|| {
                    e(format!("effector '{}' names unknown human joint '{}'", robot.effectors[i].name, robot.effectors[i].human_joint))
                })?;
                Ok(pairs
                    .poses
                    .iter()
                    .enumerate()
                    .map(|(k, p)| EffectorSample {
                        human_root_rot: root_rot_h[k],
                        human_rel: Vector3::from(p.human.body_pos[hj]) - root_pos_h[k],
                        human_rot: quat_to_mat(p.human.body_quat[hj]),
                        robot_rel: fks[k].site_pos[i] - fks[k].site_pos[root_idx],
                        robot_rot: fks[k].site_rot[i],
                    })
                    .collect())
            })
            .collect::<Result<_, CalibError>>()?;
        let names: Vec<String> = g.iter().map(|&i| robot.effectors[i].name.clone()).collect();
        let ground_contact = robot.effectors[g[0]].ground_contact;
        if g.iter().any(|&i| robot.effectors[i].ground_contact != ground_contact) {
            return Err(e(format!("bilateral effectors {} must agree on ground_contact in the robot profile", names.join(" and "))));
        }
        let rank_error = |(rank, n, cond): (usize, usize, f64)| {
            e(format!(
                "pose set is rank-deficient for effector(s) {}: design matrix has rank {rank} of {n} (condition number {cond:.3e}); add poses with distinct root-relative configurations",
                names.join("+")
            ))
        };
        let fit = match mode {
            Mode::Triaxial if ground_contact => fit_ground_contact(&members, height_ratio).map_err(rank_error)?,
            Mode::Triaxial => fit_triaxial(&members).map_err(rank_error)?,
            Mode::Scalar => fit_scalar(&members, scalar_s, t_pose),
        };
        min_rank = min_rank.min(fit.rank);
        max_cond = max_cond.max(fit.condition_number);
        for (m, &i) in g.iter().enumerate() {
            let res_mm: Vec<f64> = fit.residuals[m].iter().map(|r| r * 1e3).collect();
            effectors.push(EffectorCalibration {
                name: robot.effectors[i].name.clone(),
                human_joint: robot.effectors[i].human_joint.clone(),
                scale: fit.scale.into(),
                offset: fit.offsets[m].into(),
                orientation_offset: mat_to_quat(&fit.orientation_offsets[m]),
                ground_contact,
                fitted_with: names.iter().filter(|n| **n != robot.effectors[i].name).cloned().collect(),
                rank: fit.rank,
                unknowns: fit.unknowns,
                condition_number: fit.condition_number,
                residual_rms_mm: rms(&res_mm),
                residual_per_pose_mm: res_mm,
            });
        }
    }
    Ok(Calibration {
        robot: robot.name.clone(),
        mode,
        poses: pairs.poses.iter().map(|p| p.name.clone()).collect(),
        subject_height: pairs.subject_height,
        root: RootCalibration {
            height_ratio,
            horizontal_scale: height_ratio,
            orientation_offset: mat_to_quat(&root_off),
            height_residual_mm: rms(&height_res) * 1e3,
        },
        effectors,
        rank: if min_rank == usize::MAX { 0 } else { min_rank },
        condition_number: max_cond,
    })
}
