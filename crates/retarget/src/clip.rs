//! The retargeted clip: robot motion next to the human motion it came from, stored as
//! one `.npz` (arrays below, plus `meta`, a UTF-8 JSON blob).
//!
//! | array | shape | meaning |
//! |---|---|---|
//! | `qpos` | T×nq | robot qpos at the source fps (MuJoCo order) |
//! | `qpos_50hz` | T50×nq | the same motion resampled to 50 Hz |
//! | `target_pos`, `target_quat` | T×E×3, T×E×4 | calibrated targets (effector 0 = root) |
//! | `pos_err`, `ori_err` | T×E | post-IK position (m) and orientation (rad) errors |
//! | `human_body_pos`, `human_body_quat` | T×22×3, T×22×4 | canonical human body frames |
//! | `human_hand_kp`, `human_wrist_quat` | T×2×21×3, T×2×4 | canonical hands (left, right) |

use bodyhand_calibrate::{CalibratedTargets, EffectorTarget, Mode};
use bodyhand_fileio::npz::{NpzIn, NpzOut};
use bodyhand_motion::canonical::{ClipFlags, HandFrame, HumanClip, HumanFrame};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A retargeted clip file that cannot be read: the file and the problem, on one line.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct ClipError {
    pub file: PathBuf,
    pub message: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RetargetMeta {
    pub name: String,
    pub robot: String,
    pub calibration_mode: Mode,
    pub fps: f64,
    pub nq: usize,
    /// Effector names in target/error order; index 0 is the root.
    pub effectors: Vec<String>,
    pub source: String,
    pub mapping: String,
    pub regime: Option<String>,
    pub subject_height: f64,
    pub flags: ClipFlags,
    pub mirror_of: Option<String>,
    /// Mean IK iterations per frame.
    pub mean_iterations: f64,
}

#[derive(Debug, Clone)]
pub struct RetargetedClip {
    pub meta: RetargetMeta,
    pub qpos: Vec<Vec<f64>>,
    pub qpos_50hz: Vec<Vec<f64>>,
    pub targets: Vec<CalibratedTargets>,
    pub pos_err: Vec<Vec<f64>>,
    pub ori_err: Vec<Vec<f64>>,
    pub human: HumanClip,
}

fn flat<const N: usize>(rows: impl Iterator<Item = [f64; N]>) -> Vec<f64> {
    rows.flat_map(|r| r.into_iter()).collect()
}

impl RetargetedClip {
    pub fn frames(&self) -> usize {
        self.qpos.len()
    }

    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let t = self.frames();
        let nq = self.meta.nq;
        let e = self.meta.effectors.len();
        let mut out = NpzOut::new();
        out.bytes("meta", serde_json::to_vec(&self.meta).map_err(std::io::Error::other)?);
        out.f64("qpos", &[t, nq], self.qpos.iter().flatten().copied().collect());
        out.f64("qpos_50hz", &[self.qpos_50hz.len(), nq], self.qpos_50hz.iter().flatten().copied().collect());
        let all_targets = |f: fn(&EffectorTarget) -> Vec<f64>| -> Vec<f64> {
            self.targets.iter().flat_map(|ct| std::iter::once(&ct.root).chain(ct.effectors.iter()).flat_map(f)).collect()
        };
        out.f64("target_pos", &[t, e, 3], all_targets(|x| x.pos.to_vec()));
        out.f64("target_quat", &[t, e, 4], all_targets(|x| x.quat.to_vec()));
        out.f64("pos_err", &[t, e], self.pos_err.iter().flatten().copied().collect());
        out.f64("ori_err", &[t, e], self.ori_err.iter().flatten().copied().collect());
        let h = &self.human.frames;
        out.f64("human_body_pos", &[t, 22, 3], flat(h.iter().flat_map(|f| f.body_pos)));
        out.f64("human_body_quat", &[t, 22, 4], flat(h.iter().flat_map(|f| f.body_quat)));
        out.f64(
            "human_hand_kp",
            &[t, 2, 21, 3],
            flat(h.iter().flat_map(|f| f.hands.iter().flat_map(|hd| hd.keypoints).collect::<Vec<_>>())),
        );
        out.f64("human_wrist_quat", &[t, 2, 4], flat(h.iter().flat_map(|f| [f.hands[0].wrist_quat, f.hands[1].wrist_quat])));
        out.write_atomic(path)
    }

    pub fn load(path: &Path) -> Result<RetargetedClip, ClipError> {
        let bad = |message: String| ClipError { file: path.to_path_buf(), message };
        let mut z = NpzIn::open(path).map_err(|e| bad(format!("cannot open retargeted clip: {e}")))?;
        let io = |e: std::io::Error| bad(e.to_string());
        let meta: RetargetMeta = serde_json::from_slice(&z.bytes("meta").map_err(io)?.ok_or_else(|| bad("no 'meta' array".into()))?)
            .map_err(|e| bad(format!("bad meta: {e}")))?;
        let mut get = |name: &str, shape_tail: &[usize]| -> Result<(usize, Vec<f64>), ClipError> {
            let (shape, v) = z.f64(name).map_err(io)?.ok_or_else(|| bad(format!("no '{name}' array")))?;
            if shape.len() != shape_tail.len() + 1 || shape[1..] != *shape_tail {
                return Err(bad(format!("array '{name}' has shape {shape:?}, expected [T, {shape_tail:?}]")));
            }
            Ok((shape[0], v))
        };
        let (nq, e) = (meta.nq, meta.effectors.len());
        let (t, qpos) = get("qpos", &[nq])?;
        let (t50, q50) = get("qpos_50hz", &[nq])?;
        let (_, tp) = get("target_pos", &[e, 3])?;
        let (_, tq) = get("target_quat", &[e, 4])?;
        let (_, pe) = get("pos_err", &[e])?;
        let (_, oe) = get("ori_err", &[e])?;
        let (_, hbp) = get("human_body_pos", &[22, 3])?;
        let (_, hbq) = get("human_body_quat", &[22, 4])?;
        let (_, hkp) = get("human_hand_kp", &[2, 21, 3])?;
        let (_, hwq) = get("human_wrist_quat", &[2, 4])?;
        for (name, len) in [("target_pos", tp.len() / (e * 3)), ("pos_err", pe.len() / e), ("human_body_pos", hbp.len() / 66)] {
            if len != t {
                return Err(bad(format!("array '{name}' has {len} frames, qpos has {t}")));
            }
        }
        let a3 = |v: &[f64], i: usize| [v[3 * i], v[3 * i + 1], v[3 * i + 2]];
        let a4 = |v: &[f64], i: usize| [v[4 * i], v[4 * i + 1], v[4 * i + 2], v[4 * i + 3]];
        let targets = (0..t)
            .map(|f| {
                let et = |k: usize| EffectorTarget { pos: a3(&tp, f * e + k), quat: a4(&tq, f * e + k) };
                CalibratedTargets { root: et(0), effectors: (1..e).map(et).collect() }
            })
            .collect();
        let frames = (0..t)
            .map(|f| HumanFrame {
                body_pos: std::array::from_fn(|j| a3(&hbp, f * 22 + j)),
                body_quat: std::array::from_fn(|j| a4(&hbq, f * 22 + j)),
                hands: std::array::from_fn(|s| HandFrame {
                    keypoints: std::array::from_fn(|k| a3(&hkp, (f * 2 + s) * 21 + k)),
                    wrist_quat: a4(&hwq, f * 2 + s),
                }),
            })
            .collect();
        let human = HumanClip {
            name: meta.name.clone(),
            fps: meta.fps,
            frames,
            subject_height: meta.subject_height,
            source: meta.source.clone(),
            mapping: meta.mapping.clone(),
            regime: meta.regime.clone(),
            flags: meta.flags.clone(),
            mirror_of: meta.mirror_of.clone(),
        };
        Ok(RetargetedClip {
            qpos: qpos.chunks(nq).map(<[f64]>::to_vec).collect(),
            qpos_50hz: q50.chunks(nq).take(t50).map(<[f64]>::to_vec).collect(),
            targets,
            pos_err: pe.chunks(e).map(<[f64]>::to_vec).collect(),
            ori_err: oe.chunks(e).map(<[f64]>::to_vec).collect(),
            human,
            meta,
        })
    }
}
