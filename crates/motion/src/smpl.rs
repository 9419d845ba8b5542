//! SMPL-family parameter files -> canonical clips, joint positions only.
//! In: a body-model `.npz` the user supplies (SMPL, SMPL+H or SMPL-X; never shipped, it is
//! licensed) and a parameter file. Out: a [`HumanClip`].
//!
//! Body model keys: `v_template` (V,3), `shapedirs` (V,3,B), `J_regressor` (J,V) dense,
//! `kintree_table` (2,J) whose first row holds the parents (root: -1 or 2^32-1). Any float or
//! integer dtype. Joints: J_regressor · (v_template + shapedirs · betas), then rigid forward
//! kinematics with the axis-angle poses (no pose blend shapes, no skinning).
//!
//! Parameter layouts:
//! - AMASS: `poses` (N, 3J), `trans` (N,3), `betas` (B) or (1,B), `mocap_framerate` or
//!   `mocap_frame_rate` (scalar). J = 52 for SMPL+H (156 values), 55 for SMPL-X (165).
//! - GRAB: GRAB's `.npz` keeps `body` / `lhand` / `rhand` as pickled dicts (object arrays),
//!   which only Python can read. Flatten the body's parameter dict first:
//!   `np.savez(out, framerate=d['framerate'], **{'body.params.'+k: v for k, v in d['body'].item()['params'].items()})`.
//!   Read keys (each also accepted without the `body.params.` prefix): `fullpose` (N,165),
//!   or `global_orient` (N,3) + `body_pose` (N,63) + `left_hand_pose` (N,45) +
//!   `right_hand_pose` (N,45) (jaw and eyes zero); `transl` (N,3); optional `betas`;
//!   `framerate` (scalar). The lhand/rhand MANO dicts are not needed: the body's SMPL-X
//!   hand poses carry the same articulation.
//!
//! Hand poses are taken as full axis-angle rotations (the flat-hand-mean convention AMASS
//! and GRAB store); a model's `hands_mean` is not added.
//!
//! Hands: the MANO keypoints are the model's finger joints (wrist, 3 per finger); the
//! fingertips, which are vertices rather than joints in SMPL-H/X, are extrapolated past the
//! last finger joint by [`TIP_EXTENSION`] of the last phalanx length, along that joint's
//! rotation. A model without hand joints gives the neutral open hand (flagged).
//! World frame: SMPL bodies are Y-up, facing +Z in their rest frame; the parameter file's
//! world is Z-up (AMASS) or Y-up, detected from the head-above-ankles direction over the
//! clip and reported.

use crate::canonical::{ClipFlags, HandFrame, HumanClip, HumanFrame};
use crate::error::{MotionError, Result};
use crate::rig::neutral_open_hand;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use std::path::Path;

/// Distal phalanx length as a fraction of the previous phalanx (finger joint 2 -> 3).
pub const TIP_EXTENSION: f64 = 0.9;

/// A body model reduced to what joint positions need.
#[derive(Debug, Clone)]
pub struct BodyModel {
    pub path: String,
    pub parents: Vec<Option<usize>>,
    /// Rest joints of the mean shape (J×3) and their shape directions (J×3×B).
    joint_template: Vec<[f64; 3]>,
    joint_shapedirs: Vec<f64>,
    pub num_betas: usize,
    /// For the subject height: vertex extent along the model's up axis (Y) for any betas.
    v_template: Vec<f64>,
    shapedirs: Vec<f64>,
}

fn read_array(
    arch: &mut bodyhand_fileio::npz::NpzArchive<std::io::BufReader<std::fs::File>>,
    name: &str,
) -> std::io::Result<Option<(Vec<f64>, Vec<u64>)>> {
    use npyz::{DType, TypeChar};
    let Some(f) = arch.by_name(name)? else { return Ok(None) };
    let shape = f.shape().to_vec();
    let bad = |m: String| std::io::Error::new(std::io::ErrorKind::InvalidData, format!("array {name:?}: {m}"));
    let DType::Plain(ts) = f.dtype() else {
        return Err(bad("is not a plain numeric array (object arrays need Python to read)".into()));
    };
    let v: Vec<f64> = match (ts.type_char(), ts.size_field()) {
        (TypeChar::Float, 8) => f.into_vec::<f64>()?,
        (TypeChar::Float, 4) => f.into_vec::<f32>()?.into_iter().map(f64::from).collect(),
        (TypeChar::Int, 8) => f.into_vec::<i64>()?.into_iter().map(|x| x as f64).collect(),
        (TypeChar::Int, 4) => f.into_vec::<i32>()?.into_iter().map(f64::from).collect(),
        (TypeChar::Uint, 8) => f.into_vec::<u64>()?.into_iter().map(|x| x as f64).collect(),
        (TypeChar::Uint, 4) => f.into_vec::<u32>()?.into_iter().map(f64::from).collect(),
        (c, s) => return Err(bad(format!("unsupported dtype {c:?}{s}"))),
    };
    Ok(Some((v, shape)))
}

struct Npz {
    path: String,
    arch: bodyhand_fileio::npz::NpzArchive<std::io::BufReader<std::fs::File>>,
}

impl Npz {
    fn open(path: &Path) -> Result<Npz> {
        let arch =
            bodyhand_fileio::npz::NpzArchive::open(path).map_err(|e| MotionError::file(path, format!("not a readable .npz: {e}")))?;
        Ok(Npz { path: path.display().to_string(), arch })
    }
    fn err(&self, m: impl Into<String>) -> MotionError {
        MotionError::File { path: self.path.clone(), message: m.into() }
    }
    fn get(&mut self, name: &str) -> Result<Option<(Vec<f64>, Vec<u64>)>> {
        let r = read_array(&mut self.arch, name).map_err(|e| self.err(e.to_string()))?;
        if let Some((v, _)) = &r {
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(self.err(format!("array {name:?} has a non-finite value at flat index {k}")));
            }
        }
        Ok(r)
    }
    fn need(&mut self, name: &str) -> Result<(Vec<f64>, Vec<u64>)> {
        self.get(name)?.ok_or_else(|| {
            let have: Vec<&str> = self.arch.array_names().collect();
            self.err(format!("has no array {name:?} (it has: {})", have.join(", ")))
        })
    }
    fn names(&self) -> Vec<String> {
        self.arch.array_names().map(str::to_string).collect()
    }
}

impl BodyModel {
    pub fn load(path: &Path) -> Result<BodyModel> {
        let mut z = Npz::open(path)?;
        let (vt, vs) = z.need("v_template")?;
        let (sd, ss) = z.need("shapedirs")?;
        let (jr, js) = z.need("J_regressor")?;
        let (kt, ks) = z.need("kintree_table")?;
        if vs.len() != 2 || vs[1] != 3 || vs[0] == 0 {
            return Err(z.err(format!("v_template has shape {vs:?}, expected (V, 3)")));
        }
        let nv = vs[0] as usize;
        if ss.len() != 3 || ss[0] as usize != nv || ss[1] != 3 {
            return Err(z.err(format!("shapedirs has shape {ss:?}, expected ({nv}, 3, B)")));
        }
        let nb = ss[2] as usize;
        if js.len() != 2 || js[1] as usize != nv || js[0] == 0 {
            return Err(z.err(format!("J_regressor has shape {js:?}, expected (J, {nv}) dense")));
        }
        let nj = js[0] as usize;
        if ks.len() != 2 || ks[0] != 2 || ks[1] as usize != nj {
            return Err(z.err(format!("kintree_table has shape {ks:?}, expected (2, {nj})")));
        }
        let mut parents = Vec::with_capacity(nj);
        for j in 0..nj {
            let p = kt[j];
            if j == 0 {
                parents.push(None);
            } else if p >= 0.0 && (p as usize) < j && p.fract() == 0.0 {
                parents.push(Some(p as usize));
            } else {
                return Err(z.err(format!("kintree_table: joint {j} has parent {p}, expected an earlier joint")));
            }
        }
        if nj < 22 {
            return Err(z.err(format!("{nj} joints: an SMPL-family model has at least the 22 body joints")));
        }
        let mut joint_template = vec![[0.0; 3]; nj];
        let mut joint_shapedirs = vec![0.0; nj * 3 * nb];
        for j in 0..nj {
            for v in 0..nv {
                let w = jr[j * nv + v];
                if w == 0.0 {
                    continue;
                }
                for a in 0..3 {
                    joint_template[j][a] += w * vt[v * 3 + a];
                    for b in 0..nb {
                        joint_shapedirs[(j * 3 + a) * nb + b] += w * sd[(v * 3 + a) * nb + b];
                    }
                }
            }
        }
        Ok(BodyModel { path: z.path, parents, joint_template, joint_shapedirs, num_betas: nb, v_template: vt, shapedirs: sd })
    }

    pub fn num_joints(&self) -> usize {
        self.parents.len()
    }

    /// Rest joint positions (model frame, Y-up) for shape `betas` (extra betas ignored,
    /// missing ones zero).
    pub fn rest_joints(&self, betas: &[f64]) -> Vec<Vector3<f64>> {
        let nb = self.num_betas.min(betas.len());
        (0..self.num_joints())
            .map(|j| {
                Vector3::from_fn(|a, _| {
                    let base = (j * 3 + a) * self.num_betas;
                    self.joint_template[j][a] + (0..nb).map(|b| self.joint_shapedirs[base + b] * betas[b]).sum::<f64>()
                })
            })
            .collect()
    }

    /// Standing height of the shaped mesh: its extent along the model's Y axis.
    pub fn height(&self, betas: &[f64]) -> f64 {
        let nb = self.num_betas.min(betas.len());
        let nv = self.v_template.len() / 3;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in 0..nv {
            let base = (v * 3 + 1) * self.num_betas;
            let y = self.v_template[v * 3 + 1] + (0..nb).map(|b| self.shapedirs[base + b] * betas[b]).sum::<f64>();
            lo = lo.min(y);
            hi = hi.max(y);
        }
        hi - lo
    }

    /// Indices of the 15 hand joints per side (left, right) in MANO joint order
    /// (index, middle, little, ring, thumb; 3 each), or `None` for a body-only model.
    fn hand_joints(&self) -> Option<[usize; 2]> {
        match self.num_joints() {
            52 => Some([22, 37]),
            55 => Some([25, 40]),
            _ => None,
        }
    }
}

/// Axis-angle parameters of a clip.
#[derive(Debug, Clone)]
pub struct SmplParams {
    pub fps: f64,
    /// N × (3 · joints) axis-angle values.
    pub poses: Vec<f64>,
    pub joints_per_frame: usize,
    /// N × 3 root translations (model units: metres).
    pub trans: Vec<f64>,
    pub betas: Vec<f64>,
    /// "amass" or "grab".
    pub layout: &'static str,
}

impl SmplParams {
    pub fn num_frames(&self) -> usize {
        self.trans.len() / 3
    }

    /// Reads an AMASS or (flattened) GRAB file, telling them apart by their keys.
    pub fn load(path: &Path) -> Result<SmplParams> {
        let mut z = Npz::open(path)?;
        let names = z.names();
        let has = |n: &str| names.iter().any(|x| x == n);
        let params = if has("poses") {
            let (poses, ps) = z.need("poses")?;
            let (trans, ts) = z.need("trans")?;
            let betas = z.get("betas")?.map(|b| b.0).unwrap_or_default();
            let fps = match z.get("mocap_framerate")?.or(z.get("mocap_frame_rate")?) {
                Some((v, _)) if v.len() == 1 => v[0],
                _ => return Err(z.err("has no scalar mocap_framerate / mocap_frame_rate")),
            };
            check_frames(&z, &ps, &ts)?;
            SmplParams { fps, joints_per_frame: ps[1] as usize / 3, poses, trans, betas, layout: "amass" }
        } else {
            let mut grab = |k: &str| -> Result<Option<(Vec<f64>, Vec<u64>)>> {
                match z.get(&format!("body.params.{k}"))? {
                    Some(v) => Ok(Some(v)),
                    None => z.get(k),
                }
            };
            let trans = grab("transl")?;
            let fullpose = grab("fullpose")?;
            let parts = if fullpose.is_none() {
                let mut v = Vec::new();
                for k in ["global_orient", "body_pose", "left_hand_pose", "right_hand_pose"] {
                    v.push(grab(k)?);
                }
                Some(v)
            } else {
                None
            };
            let betas = grab("betas")?.map(|b| b.0).unwrap_or_default();
            let fps = grab("framerate")?;
            let Some((trans, ts)) = trans else {
                let hint =
                    if has("body") { " (its `body` entry is a pickled dict; flatten it as the smpl module's doc shows)" } else { "" };
                return Err(z.err(format!("neither AMASS (poses, trans) nor flattened GRAB (transl, fullpose) parameters{hint}")));
            };
            let fps = match fps {
                Some((v, _)) if v.len() == 1 => v[0],
                _ => return Err(z.err("has no scalar framerate")),
            };
            let (poses, ps) = match (fullpose, parts) {
                (Some(fp), _) => fp,
                (None, Some(parts)) => {
                    let n = ts.first().copied().unwrap_or(0) as usize;
                    let widths = [3usize, 63, 45, 45];
                    let mut out = vec![0.0; n * 165];
                    for ((p, w), name) in parts.iter().zip(widths).zip(["global_orient", "body_pose", "left_hand_pose", "right_hand_pose"])
                    {
                        let Some((v, s)) = p else { return Err(z.err(format!("GRAB layout without fullpose needs {name}"))) };
                        if s.len() != 2 || s[0] as usize != n || s[1] as usize != w {
                            return Err(z.err(format!("{name} has shape {s:?}, expected ({n}, {w})")));
                        }
                        // SMPL-X joint slots: root 0, body 1-21, jaw/eyes 22-24, hands 25-54.
                        let start = match name {
                            "global_orient" => 0,
                            "body_pose" => 3,
                            "left_hand_pose" => 75,
                            _ => 120,
                        };
                        for f in 0..n {
                            out[f * 165 + start..f * 165 + start + w].copy_from_slice(&v[f * w..(f + 1) * w]);
                        }
                    }
                    (out, vec![n as u64, 165])
                }
                _ => unreachable!("parts is Some whenever fullpose is None"),
            };
            check_frames(&z, &ps, &ts)?;
            SmplParams { fps, joints_per_frame: ps[1] as usize / 3, poses, trans, betas, layout: "grab" }
        };
        if !(params.fps.is_finite() && params.fps > 0.0) {
            return Err(z.err(format!("frame rate {} is not positive", params.fps)));
        }
        Ok(params)
    }
}

fn check_frames(z: &Npz, ps: &[u64], ts: &[u64]) -> Result<()> {
    if ps.len() != 2 || !ps[1].is_multiple_of(3) || ps[1] == 0 {
        return Err(z.err(format!("poses have shape {ps:?}, expected (N, 3·joints)")));
    }
    if ts.len() != 2 || ts[1] != 3 || ts[0] != ps[0] {
        return Err(z.err(format!("translations have shape {ts:?}, expected ({}, 3)", ps[0])));
    }
    if ps[0] == 0 {
        return Err(z.err("zero frames"));
    }
    Ok(())
}

/// A converted SMPL clip and the world up axis found in the parameter file.
#[derive(Debug, Clone)]
pub struct SmplConversion {
    pub clip: HumanClip,
    /// "+z" (AMASS) or "+y".
    pub world_up: String,
}

fn exp_map(v: &[f64]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(Vector3::new(v[0], v[1], v[2]))
}

/// World joint positions and rotations of one frame (model units, file world frame).
fn fk_frame(
    model: &BodyModel,
    rest: &[Vector3<f64>],
    pose: &[f64],
    trans: &[f64],
    pos: &mut [Vector3<f64>],
    rot: &mut [UnitQuaternion<f64>],
) {
    for j in 0..model.num_joints() {
        let r = exp_map(&pose[j * 3..j * 3 + 3]);
        match model.parents[j] {
            None => {
                pos[j] = rest[j] + Vector3::new(trans[0], trans[1], trans[2]);
                rot[j] = r;
            }
            Some(p) => {
                pos[j] = pos[p] + rot[p] * (rest[j] - rest[p]);
                rot[j] = rot[p] * r;
            }
        }
    }
}

/// Converts parameters to canonical frames with `model`.
pub fn smpl_to_canonical(params: &SmplParams, model: &BodyModel, source: &str) -> Result<SmplConversion> {
    let nj = model.num_joints();
    if params.joints_per_frame != nj {
        return Err(MotionError::Invalid(format!(
            "{source}: {} pose joints per frame, but body model {} has {nj} joints (SMPL+H: 52, SMPL-X: 55)",
            params.joints_per_frame, model.path
        )));
    }
    let rest = model.rest_joints(&params.betas);
    let n = params.num_frames();
    let frame = |f: usize, pos: &mut [Vector3<f64>], rot: &mut [UnitQuaternion<f64>]| {
        fk_frame(model, &rest, &params.poses[f * nj * 3..(f + 1) * nj * 3], &params.trans[f * 3..f * 3 + 3], pos, rot)
    };
    // World up: the mean head-above-ankles direction.
    let mut pos = vec![Vector3::zeros(); nj];
    let mut rot = vec![UnitQuaternion::identity(); nj];
    let mut up_sum = Vector3::zeros();
    for f in (0..n).step_by((n / 50).max(1)) {
        frame(f, &mut pos, &mut rot);
        up_sum += (pos[15] - (pos[7] + pos[8]) * 0.5).normalize();
    }
    let a = up_sum.iamax();
    if up_sum[a] <= 0.0 || a == 0 {
        return Err(MotionError::Invalid(format!(
            "{source}: cannot tell the world up axis (head-above-ankles direction {up_sum:?} is not along +y or +z)"
        )));
    }
    // Model frame (Y-up, facing +Z, left +X) -> canonical (Z-up, X forward, Y left).
    let c_model = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        1.0, 0.0, 0.0, //
        0.0, 1.0, 0.0,
    )));
    let world = if a == 2 { UnitQuaternion::identity() } else { c_model };
    let c_inv = c_model.inverse();
    let height = model.height(&params.betas);
    let hands = model.hand_joints();
    let frames: Vec<HumanFrame> = (0..n)
        .into_par_iter()
        .map_init(
            || (vec![Vector3::zeros(); nj], vec![UnitQuaternion::identity(); nj]),
            |(pos, rot), f| {
                frame(f, pos, rot);
                let mut body_pos = [[0.0; 3]; 22];
                let mut body_quat = [[1.0, 0.0, 0.0, 0.0]; 22];
                for k in 0..22 {
                    let p = world * pos[k];
                    let q = (world * rot[k] * c_inv).into_inner();
                    body_pos[k] = [p.x, p.y, p.z];
                    body_quat[k] = [q.w, q.i, q.j, q.k];
                }
                let hands: [HandFrame; 2] = std::array::from_fn(|side| {
                    let wrist = 20 + side;
                    let wq = world * rot[wrist] * c_inv;
                    match hands {
                        None => neutral_open_hand(side, &(world * pos[wrist]), &wq, height),
                        Some(h) => {
                            let h0 = h[side];
                            let mut keypoints = [[0.0; 3]; 21];
                            let put = |kp: &mut [[f64; 3]; 21], k: usize, p: Vector3<f64>| {
                                let p = world * p;
                                kp[k] = [p.x, p.y, p.z];
                            };
                            put(&mut keypoints, 0, pos[wrist]);
                            // MANO keypoint finger order thumb, index, middle, ring, little;
                            // model joint order index, middle, little, ring, thumb.
                            for (finger, model_finger) in [4usize, 0, 1, 3, 2].into_iter().enumerate() {
                                let j = h0 + model_finger * 3;
                                for s in 0..3 {
                                    put(&mut keypoints, 1 + finger * 4 + s, pos[j + s]);
                                }
                                let tip = pos[j + 2] + rot[j + 2] * ((rest[j + 2] - rest[j + 1]) * TIP_EXTENSION);
                                put(&mut keypoints, 4 + finger * 4, tip);
                            }
                            let q = wq.into_inner();
                            HandFrame { keypoints, wrist_quat: [q.w, q.i, q.j, q.k] }
                        }
                    }
                });
                HumanFrame { body_pos, body_quat, hands }
            },
        )
        .collect();
    let name = Path::new(source)
        .file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".npz").to_string())
        .unwrap_or_else(|| source.to_string());
    let clip = HumanClip {
        name,
        fps: params.fps,
        frames,
        subject_height: height,
        source: source.to_string(),
        mapping: format!("{} body model {}", params.layout, model.path),
        regime: None,
        flags: ClipFlags { no_fingers_in_source: hands.is_none(), mirrored: false, finger_mask: [hands.is_some(); 10] },
        mirror_of: None,
    };
    Ok(SmplConversion { clip, world_up: if a == 2 { "+z".into() } else { "+y".into() } })
}

/// Loads a parameter file and converts it with the body model at `model_path`.
pub fn load_smpl_clip(params_path: &Path, model_path: &Path) -> Result<SmplConversion> {
    let model = BodyModel::load(model_path)?;
    let params = SmplParams::load(params_path)?;
    smpl_to_canonical(&params, &model, &params_path.display().to_string())
}
