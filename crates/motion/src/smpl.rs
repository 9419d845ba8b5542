//! SMPL-family parameter files -> canonical clips, joint positions only.
//! In: a body-model `.npz` the user supplies (SMPL, SMPL+H or SMPL-X; never shipped, it is
//! licensed) and a parameter file. Out: a [`HumanClip`].
//!
//! Body model keys: `v_template` (V,3), `shapedirs` (V,3,B), `J_regressor` (J,V) dense,
//! `kintree_table` (2,J) whose first row holds the parents (root: -1 or 2^32-1). Any float or
//! integer dtype. Joints: J_regressor · (v_template + shapedirs · betas), then rigid forward
//! kinematics with the axis-angle poses (no pose blend shapes, no skinning).
//!
//! Parameter layouts (told apart by their keys):
//! - AMASS SMPL+H / SMPL-X: `poses` (N, 3J), `trans` (N,3), `betas` (B), (1,B) or
//!   (N,B), `mocap_framerate` or `mocap_frame_rate` (scalar); optional `gender` (`<U` or
//!   `|S` string), `surface_model_type` (checked against J), `num_betas`. J = 52 for
//!   SMPL+H (156 values), 55 for SMPL-X (165), 24 for SMPL (72).
//! - AMASS split keys (SMPL-X stage-ii files, and SMPL+H files processed that way):
//!   `root_orient` (N,3), `pose_body` (N,63), `pose_hand` (N,90), `pose_jaw` (N,3),
//!   `pose_eye` (N,6), `trans`; SMPL-X when `surface_model_type` says so or jaw/eye poses
//!   are present, else SMPL+H. A missing hand/jaw/eye block is the rest pose.
//! - GRAB: GRAB's `.npz` keeps `body` / `lhand` / `rhand` as pickled dicts (object arrays),
//!   which only Python can read. Flatten the body's parameter dict first:
//!   `np.savez(out, framerate=d['framerate'], gender=d['gender'], **{'body.params.'+k: v for k, v in d['body'].item()['params'].items()})`.
//!   Read keys (each also accepted without the `body.params.` prefix): `fullpose` (N,165),
//!   or `global_orient` (N,3) + `body_pose` (N,63) + `left_hand_pose` (N,45) +
//!   `right_hand_pose` (N,45) (jaw and eyes zero; 24-value PCA hand poses are refused:
//!   `fullpose` carries them decoded); `transl` (N,3); optional `betas`; `framerate`
//!   (scalar). The lhand/rhand MANO dicts are not needed: the body's SMPL-X hand poses
//!   carry the same articulation.
//!
//! The body model: a file, or a directory holding one per gender ([`find_body_model`]).
//! Checks, as for BVH: the shaped model's height must be 1.0-2.3 m, the root's speed
//! plausible for metres, and a hand whose pose never changes (AMASS subsets without hand
//! capture) is the neutral open hand with its fingers masked.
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
use crate::pickle::{unpickle, Py};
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
    /// An object array's pickle, decoded (GRAB's dict entries); `None` if absent or not
    /// an object array.
    fn pickled(&mut self, name: &str) -> Result<Option<Py>> {
        // GRAB's body dicts are a few MB; contact maps of large objects more.
        let raw = self.arch.object_pickle(name, 1 << 30).map_err(|e| self.err(e.to_string()))?;
        match raw {
            None => Ok(None),
            Some(b) => unpickle(&b).map(Some).map_err(|e| self.err(format!("array {name:?}: {e}"))),
        }
    }

    /// A string array's first entry (numpy `<U` or `|S`; 0-d as `np.savez` writes a str),
    /// trimmed and lower-cased; `None` if absent or not a string array.
    fn get_string(&mut self, name: &str) -> Result<Option<String>> {
        use npyz::{DType, TypeChar};
        let path = self.path.clone();
        // An object array (GRAB keeps some strings that way) has no npyz dtype: not a string.
        let Ok(Some(f)) = self.arch.by_name(name) else { return Ok(None) };
        let DType::Plain(ts) = f.dtype() else { return Ok(None) };
        if !matches!(ts.type_char(), TypeChar::UnicodeStr | TypeChar::ByteStr) {
            return Ok(None);
        }
        let v: Vec<String> = f.into_vec::<String>().map_err(|e| MotionError::file(&path, format!("array {name:?}: {e}")))?;
        Ok(v.first().map(|s| s.trim().to_ascii_lowercase()))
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
    /// "amass" (`poses`), "amass-split" (`root_orient` / `pose_body` / ...) or "grab".
    pub layout: &'static str,
    /// `gender` as the file writes it (lower case), if it has one.
    pub gender: Option<String>,
    /// The body model the poses are for: the file's `surface_model_type`, else the one
    /// its joint count says (24 smpl, 52 smplh, 55 smplx).
    pub surface_model: String,
    /// What the reader decided on the way (betas averaged, keys missing, ...), for `--explain`.
    pub notes: Vec<String>,
}

/// Slots of the SMPL-X pose vector (joints, 3 values each): root 0, body 1-21, jaw 22,
/// eyes 23-24, left hand 25-39, right hand 40-54. SMPL+H: root, body, hands 22-51.
const SMPLX_SLOTS: [(&str, usize, usize); 5] =
    [("pose_body", 3, 63), ("pose_jaw", 66, 3), ("pose_eye", 69, 6), ("pose_hand", 75, 90), ("root_orient", 0, 3)];
const SMPLH_SLOTS: [(&str, usize, usize); 3] = [("pose_body", 3, 63), ("pose_hand", 66, 90), ("root_orient", 0, 3)];

fn surface_for_joints(j: usize) -> &'static str {
    match j {
        24 => "smpl",
        52 => "smplh",
        55 => "smplx",
        _ => "unknown",
    }
}

impl SmplParams {
    pub fn num_frames(&self) -> usize {
        self.trans.len() / 3
    }

    /// Reads an AMASS (SMPL+H or SMPL-X, `poses` or the split `root_orient` / `pose_body`
    /// / `pose_hand` / `pose_jaw` / `pose_eye` keys) or (flattened) GRAB file, telling them
    /// apart by their keys.
    pub fn load(path: &Path) -> Result<SmplParams> {
        let mut z = Npz::open(path)?;
        let names = z.names();
        let has = |n: &str| names.iter().any(|x| x == n);
        let mut notes = Vec::new();
        let gender = z.get_string("gender")?;
        let declared = z.get_string("surface_model_type")?;
        let (layout, poses, ps, trans, ts, fps) = if has("poses") || has("root_orient") {
            let (trans, ts) = z.need("trans")?;
            let fps = match z.get("mocap_framerate")?.or(z.get("mocap_frame_rate")?) {
                Some((v, _)) if v.len() == 1 => v[0],
                _ => return Err(z.err("has no scalar mocap_framerate / mocap_frame_rate")),
            };
            if has("poses") {
                let (poses, ps) = z.need("poses")?;
                ("amass", poses, ps, trans, ts, fps)
            } else {
                let n = ts.first().copied().unwrap_or(0) as usize;
                let smplx = match declared.as_deref() {
                    Some(s) => s.starts_with("smplx"),
                    None => has("pose_jaw") || has("pose_eye"),
                };
                let (slots, width): (&[(&str, usize, usize)], usize) = if smplx { (&SMPLX_SLOTS, 165) } else { (&SMPLH_SLOTS, 156) };
                let mut out = vec![0.0; n * width];
                for &(key, start, w) in slots {
                    let Some((v, s)) = z.get(key)? else {
                        if matches!(key, "root_orient" | "pose_body") {
                            return Err(z.err(format!("split AMASS layout without {key:?}")));
                        }
                        notes.push(format!("no {key}: zero (rest) rotations"));
                        continue;
                    };
                    if s.len() != 2 || s[0] as usize != n || s[1] as usize != w {
                        return Err(z.err(format!("{key} has shape {s:?}, expected ({n}, {w})")));
                    }
                    for f in 0..n {
                        out[f * width + start..f * width + start + w].copy_from_slice(&v[f * w..(f + 1) * w]);
                    }
                }
                ("amass-split", out, vec![n as u64, width as u64], trans, ts, fps)
            }
        } else {
            // GRAB as distributed: `body` a pickled {'params': {...}, 'vtemp': ...} dict.
            let body = match z.pickled("body")? {
                Some(v) => {
                    let params = v.item().get("params").cloned();
                    if params.is_none() {
                        return Err(z.err("its pickled `body` entry has no 'params' dict"));
                    }
                    if let Some(Py::Str(t)) = v.item().get("vtemp") {
                        notes.push(format!("GRAB subject template {t} is not read: the body model's own template (and height)"));
                    }
                    params
                }
                None => None,
            };
            let mut grab = |k: &str| -> Result<Option<(Vec<f64>, Vec<u64>)>> {
                if let Some(p) = &body {
                    return match p.get(k) {
                        Some(Py::Array { shape, data }) => {
                            if let Some(i) = data.iter().position(|x| !x.is_finite()) {
                                return Err(z.err(format!("body params {k:?} has a non-finite value at flat index {i}")));
                            }
                            Ok(Some((data.clone(), shape.iter().map(|&d| d as u64).collect())))
                        }
                        Some(Py::Float(x)) => Ok(Some((vec![*x], vec![]))),
                        Some(Py::Int(x)) => Ok(Some((vec![*x as f64], vec![]))),
                        _ if k == "framerate" => z.get(k),
                        _ => Ok(None),
                    };
                }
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
            let fps = grab("framerate")?;
            let Some((trans, ts)) = trans else {
                let hint = if has("body") { " (its `body` entry holds no transl)" } else { "" };
                return Err(
                    z.err(format!("neither AMASS (poses or root_orient, trans) nor flattened GRAB (transl, fullpose) parameters{hint}"))
                );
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
                        if name.ends_with("hand_pose") && s.len() == 2 && s[1] as usize != w {
                            return Err(z.err(format!(
                                "{name} has {} values per frame: PCA hand components, which need the body model's hand basis; use fullpose",
                                s[1]
                            )));
                        }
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
            ("grab", poses, ps, trans, ts, fps)
        };
        check_frames(&z, &ps, &ts)?;
        let joints_per_frame = ps[1] as usize / 3;
        let betas = read_betas(&mut z, ps[0] as usize, &mut notes)?;
        let surface_model = match declared {
            Some(d) => {
                let d = d.trim().to_string();
                let implied = surface_for_joints(joints_per_frame);
                if implied != "unknown" && !d.starts_with(implied) {
                    return Err(z.err(format!("surface_model_type is {d:?}, but the poses have {joints_per_frame} joints ({implied})")));
                }
                d
            }
            None => surface_for_joints(joints_per_frame).to_string(),
        };
        if !(fps.is_finite() && fps > 0.0) {
            return Err(z.err(format!("frame rate {fps} is not positive")));
        }
        Ok(SmplParams { fps, joints_per_frame, poses, trans, betas, layout, gender, surface_model, notes })
    }
}

/// `betas` as (B), (1, B) or one row per frame (N, B; rows that differ are averaged),
/// cut to `num_betas` when the file has it; none: the mean shape.
fn read_betas(z: &mut Npz, frames: usize, notes: &mut Vec<String>) -> Result<Vec<f64>> {
    let mut grab = |k: &str| -> Result<Option<(Vec<f64>, Vec<u64>)>> {
        match z.get(k)? {
            Some(v) => Ok(Some(v)),
            None => z.get(&format!("body.params.{k}")),
        }
    };
    let Some((v, s)) = grab("betas")? else {
        notes.push("no betas: the body model's mean shape".into());
        return Ok(Vec::new());
    };
    let mut betas = match s.as_slice() {
        [] | [_] | [1, _] => v,
        [rows, b] if *rows as usize == frames && *rows > 0 && *b > 0 => {
            let (rows, b) = (*rows as usize, *b as usize);
            let first = &v[..b];
            if v.chunks(b).all(|r| r.iter().zip(first).all(|(x, y)| (x - y).abs() <= 1e-9)) {
                first.to_vec()
            } else {
                notes.push(format!("betas differ between frames: their mean over {rows} frames"));
                (0..b).map(|k| v.chunks(b).map(|r| r[k]).sum::<f64>() / rows as f64).collect()
            }
        }
        _ => return Err(z.err(format!("betas have shape {s:?}, expected (B), (1, B) or ({frames}, B)"))),
    };
    if let Some((n, _)) = grab("num_betas")? {
        if let Some(&n) = n.first() {
            if n >= 0.0 && (n as usize) < betas.len() {
                betas.truncate(n as usize);
            }
        }
    }
    Ok(betas)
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

/// Subject heights (m) a clip is accepted with, as for BVH (rig::convert).
pub const PLAUSIBLE_HEIGHT_M: (f64, f64) = (1.0, 2.3);
/// Root speeds (m/s, 95th percentile over the clip) above this mean `trans` is not in
/// metres (or the file is corrupt): a sprinter peaks near 12 m/s.
pub const MAX_ROOT_SPEED_M_S: f64 = 15.0;
/// A hand whose pose values each vary by less than this (rad) over the clip was not
/// captured: AMASS stores the same relaxed hand in every frame of a body-only subset.
pub const STILL_HAND_RAD: f64 = 1e-6;

/// A converted SMPL clip and what the conversion found.
#[derive(Debug, Clone)]
pub struct SmplConversion {
    pub clip: HumanClip,
    /// "+z" (AMASS) or "+y".
    pub world_up: String,
    pub layout: &'static str,
    pub gender: Option<String>,
    pub surface_model: String,
    /// The body model file used (chosen by gender when a directory was given).
    pub body_model: String,
    /// 95th percentile of the root speed (m/s).
    pub root_speed_p95: f64,
    /// Per hand (left, right): articulated in the file (a still hand is replaced by the
    /// neutral open hand and masked, as a BVH without finger joints).
    pub hands_captured: [bool; 2],
    pub notes: Vec<String>,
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
    if !(PLAUSIBLE_HEIGHT_M.0..=PLAUSIBLE_HEIGHT_M.1).contains(&height) {
        return Err(MotionError::Invalid(format!(
            "{source}: implausible subject height {height:.3} m from body model {} with the file's {} betas (expected {}-{} m; is it the model the file was fitted with?)",
            model.path,
            params.betas.len(),
            PLAUSIBLE_HEIGHT_M.0,
            PLAUSIBLE_HEIGHT_M.1
        )));
    }
    let root_speed_p95 = root_speed_p95(&params.trans, params.fps);
    if root_speed_p95 > MAX_ROOT_SPEED_M_S {
        return Err(MotionError::Invalid(format!(
            "{source}: the root moves at {root_speed_p95:.1} m/s (95th percentile over the clip; at most {MAX_ROOT_SPEED_M_S} expected): trans is not in metres, or the frame rate {} is wrong",
            params.fps
        )));
    }
    let hands = model.hand_joints();
    let hands_captured: [bool; 2] = std::array::from_fn(|side| match hands {
        None => false,
        Some(h) => hand_moves(&params.poses, nj, h[side], n),
    });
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
                    match hands.filter(|_| hands_captured[side]) {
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
        flags: ClipFlags {
            no_fingers_in_source: !hands_captured[0] && !hands_captured[1],
            mirrored: false,
            finger_mask: std::array::from_fn(|k| hands_captured[k / 5]),
        },
        mirror_of: None,
    };
    let mut notes = params.notes.clone();
    for (side, name) in ["left", "right"].iter().enumerate() {
        if hands.is_some() && !hands_captured[side] {
            notes.push(format!("{name} hand pose is the same in every frame (not captured): the neutral open hand"));
        }
    }
    Ok(SmplConversion {
        clip,
        world_up: if a == 2 { "+z".into() } else { "+y".into() },
        layout: params.layout,
        gender: params.gender.clone(),
        surface_model: params.surface_model.clone(),
        body_model: model.path.clone(),
        root_speed_p95,
        hands_captured,
        notes,
    })
}

/// Whether any of a hand's 15 joints' pose values varies by more than [`STILL_HAND_RAD`].
fn hand_moves(poses: &[f64], nj: usize, first_joint: usize, frames: usize) -> bool {
    if frames < 2 {
        return true;
    }
    (first_joint * 3..(first_joint + 15) * 3).any(|k| {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for f in 0..frames {
            let v = poses[f * nj * 3 + k];
            lo = lo.min(v);
            hi = hi.max(v);
        }
        hi - lo > STILL_HAND_RAD
    })
}

/// 95th percentile of the frame-to-frame root speed (m/s); 0 for a one-frame clip.
fn root_speed_p95(trans: &[f64], fps: f64) -> f64 {
    let mut v: Vec<f64> = trans
        .chunks(3)
        .zip(trans.chunks(3).skip(1))
        .map(|(a, b)| ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt() * fps)
        .collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * 0.95).round() as usize]
}

/// Loads a parameter file and converts it with the body model at `model_path`: a model
/// `.npz`, or a directory of them from which the one for the file's gender and surface
/// model is taken ([`find_body_model`]).
pub fn load_smpl_clip(params_path: &Path, model_path: &Path) -> Result<SmplConversion> {
    let params = SmplParams::load(params_path)?;
    let model_file = if model_path.is_dir() {
        find_body_model(model_path, params.gender.as_deref(), &params.surface_model, params.joints_per_frame)?
    } else {
        model_path.to_path_buf()
    };
    let model = BodyModel::load(&model_file)?;
    smpl_to_canonical(&params, &model, &params_path.display().to_string())
}

/// The body model in `dir` (searched two levels deep: `SMPLX_MALE.npz`,
/// `smplh/female/model.npz`, `male/model.npz` all fit) for a file's gender (`neutral`
/// when it has none) and surface model: the `.npz` whose path, split into words, has the
/// gender as a word, preferring one that also names the surface model; a file with the
/// wrong joint count is skipped. Model files are read only as far as their joint count.
pub fn find_body_model(dir: &Path, gender: Option<&str>, surface: &str, joints: usize) -> Result<std::path::PathBuf> {
    let want = gender.unwrap_or("neutral").to_ascii_lowercase();
    let mut files = Vec::new();
    let mut stack = vec![(dir.to_path_buf(), 0usize)];
    while let Some((d, depth)) = stack.pop() {
        let entries = std::fs::read_dir(&d).map_err(|e| MotionError::io(&d, e))?;
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() && depth < 2 {
                stack.push((p, depth + 1));
            } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("npz")) {
                files.push(p);
            }
        }
    }
    files.sort();
    let words = |p: &Path| -> Vec<String> {
        let rel = p.strip_prefix(dir).unwrap_or(p).with_extension("");
        rel.to_string_lossy().split(|c: char| !c.is_ascii_alphanumeric()).map(|w| w.to_ascii_lowercase()).collect()
    };
    let mut best: Option<(usize, std::path::PathBuf)> = None;
    for f in &files {
        let w = words(f);
        if !w.contains(&want) {
            continue;
        }
        let score = usize::from(w.iter().any(|x| x == surface));
        if best.as_ref().is_some_and(|(s, _)| *s >= score) {
            continue;
        }
        if model_joint_count(f).is_some_and(|j| j == joints) {
            best = Some((score, f.clone()));
        }
    }
    best.map(|b| b.1).ok_or_else(|| {
        MotionError::file(
            dir,
            format!(
                "no {want} {surface} body model with {joints} joints among its {} .npz files (looked for the word {want:?} in their paths)",
                files.len()
            ),
        )
    })
}

/// The joint count of a body model file (its `kintree_table`'s columns), if readable.
fn model_joint_count(path: &Path) -> Option<usize> {
    let mut arch = bodyhand_fileio::npz::NpzArchive::open(path).ok()?;
    let f = arch.by_name("kintree_table").ok()??;
    let s = f.shape().to_vec();
    (s.len() == 2).then(|| s[1] as usize)
}
