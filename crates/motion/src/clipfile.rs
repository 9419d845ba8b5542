//! The canonical clip file, read by every later stage.
//!
//! `.hclip` (binary, the default): the 8 bytes `BHCLIP01`, a little-endian u32 header
//! length, a UTF-8 JSON header (every [`HumanClip`] field except `frames`, plus
//! `"num_frames"` and `"layout"`), then `num_frames` records of 288 little-endian f64:
//! body_pos 22×3, body_quat 22×4 (w,x,y,z), then per hand (left, right) keypoints 21×3
//! and wrist_quat 4. Loading is one read and a bulk decode.
//! `.json`: the whole [`HumanClip`] as JSON (readable, slower, larger).
//! Both are written atomically.

use crate::canonical::{ClipFlags, HandFrame, HumanClip, HumanFrame};
use crate::error::{MotionError, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

const MAGIC: &[u8; 8] = b"BHCLIP01";
/// f64 values per frame.
pub const FRAME_VALUES: usize = 22 * 3 + 22 * 4 + 2 * (21 * 3 + 4);
const LAYOUT: &str = "f64le per frame: body_pos[22][3], body_quat[22][4] wxyz, {left,right}: keypoints[21][3], wrist_quat[4] wxyz";

#[derive(Serialize, Deserialize)]
struct Header {
    name: String,
    fps: f64,
    num_frames: usize,
    subject_height: f64,
    source: String,
    mapping: String,
    regime: Option<String>,
    flags: ClipFlags,
    mirror_of: Option<String>,
    layout: String,
}

fn is_json(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

/// Saves `.json` as JSON, anything else as binary `.hclip`.
pub fn save_clip(clip: &HumanClip, path: &Path) -> Result<()> {
    if clip.frames.iter().any(|f| !frame_values(f).iter().all(|v| v.is_finite())) {
        return Err(MotionError::Invalid(format!("{}: clip {} holds a non-finite value", path.display(), clip.name)));
    }
    if is_json(path) {
        return bodyhand_fileio::write_json_atomic(path, clip).map_err(|e| MotionError::io(path, e));
    }
    let header = Header {
        name: clip.name.clone(),
        fps: clip.fps,
        num_frames: clip.frames.len(),
        subject_height: clip.subject_height,
        source: clip.source.clone(),
        mapping: clip.mapping.clone(),
        regime: clip.regime.clone(),
        flags: clip.flags.clone(),
        mirror_of: clip.mirror_of.clone(),
        layout: LAYOUT.into(),
    };
    let h = serde_json::to_vec(&header).expect("header serializes");
    let mut bytes = Vec::with_capacity(12 + h.len() + clip.frames.len() * FRAME_VALUES * 8);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&(h.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&h);
    for f in &clip.frames {
        for v in frame_values(f) {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    bodyhand_fileio::write_atomic(path, &bytes).map_err(|e| MotionError::io(path, e))
}

fn frame_values(f: &HumanFrame) -> [f64; FRAME_VALUES] {
    let mut out = [0.0; FRAME_VALUES];
    let mut k = 0;
    let mut put = |v: &[f64]| {
        out[k..k + v.len()].copy_from_slice(v);
        k += v.len();
    };
    f.body_pos.iter().for_each(|p| put(p));
    f.body_quat.iter().for_each(|q| put(q));
    for h in &f.hands {
        h.keypoints.iter().for_each(|p| put(p));
        put(&h.wrist_quat);
    }
    out
}

fn frame_from(v: &[f64]) -> HumanFrame {
    let p3 = |i: usize| [v[i], v[i + 1], v[i + 2]];
    let q4 = |i: usize| [v[i], v[i + 1], v[i + 2], v[i + 3]];
    let hand = |base: usize| HandFrame { keypoints: std::array::from_fn(|k| p3(base + k * 3)), wrist_quat: q4(base + 63) };
    HumanFrame {
        body_pos: std::array::from_fn(|k| p3(k * 3)),
        body_quat: std::array::from_fn(|k| q4(66 + k * 4)),
        hands: [hand(154), hand(154 + 67)],
    }
}

/// Whether `path` looks like a canonical clip file (by content for binary, name for JSON).
pub fn is_clip_file(path: &Path) -> bool {
    if path.to_string_lossy().ends_with(".clip.json") {
        return true;
    }
    use std::io::Read;
    let mut m = [0u8; 8];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut m)).is_ok() && &m == MAGIC
}

pub fn load_clip(path: &Path) -> Result<HumanClip> {
    let bytes = std::fs::read(path).map_err(|e| MotionError::io(path, e))?;
    let bad = |m: String| MotionError::file(path, m);
    let clip = if bytes.starts_with(MAGIC) {
        let hl = bytes.get(8..12).ok_or_else(|| bad("truncated header".into()))?;
        let hl = u32::from_le_bytes(hl.try_into().expect("4 bytes")) as usize;
        let hb = bytes.get(12..12 + hl).ok_or_else(|| bad("truncated header".into()))?;
        let h: Header = serde_json::from_slice(hb).map_err(|e| bad(format!("bad clip header: {e}")))?;
        let body = &bytes[12 + hl..];
        let want = h.num_frames.checked_mul(FRAME_VALUES * 8).ok_or_else(|| bad("absurd frame count".into()))?;
        if body.len() != want {
            return Err(bad(format!("{} frames need {want} bytes of data, the file has {}", h.num_frames, body.len())));
        }
        let mut vals = vec![0.0f64; FRAME_VALUES];
        let mut frames = Vec::with_capacity(h.num_frames);
        for (fi, chunk) in body.chunks_exact(FRAME_VALUES * 8).enumerate() {
            for (v, b) in vals.iter_mut().zip(chunk.chunks_exact(8)) {
                *v = f64::from_le_bytes(b.try_into().expect("8 bytes"));
            }
            if let Some(k) = vals.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!("frame {fi} value {k} is not finite")));
            }
            frames.push(frame_from(&vals));
        }
        HumanClip {
            name: h.name,
            fps: h.fps,
            frames,
            subject_height: h.subject_height,
            source: h.source,
            mapping: h.mapping,
            regime: h.regime,
            flags: h.flags,
            mirror_of: h.mirror_of,
        }
    } else if is_json(path) {
        serde_json::from_slice(&bytes).map_err(|e| bad(format!("not a canonical clip: {e}")))?
    } else {
        return Err(bad("not a canonical clip (no BHCLIP01 header and not .json)".into()));
    };
    if !(clip.fps.is_finite() && clip.fps > 0.0) || clip.frames.is_empty() {
        return Err(bad(format!("clip has fps {} and {} frames", clip.fps, clip.frames.len())));
    }
    Ok(clip)
}
