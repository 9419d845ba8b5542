//! Clip operations: resample to a new frame rate, sagittal mirror, trim.

use crate::canonical::{HandFrame, HumanClip, HumanFrame, BODY_MIRROR};
use crate::error::{MotionError, Result};
use nalgebra::{Quaternion, UnitQuaternion};

fn uq(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(Quaternion::new(q[0], q[1], q[2], q[3]))
}

fn slerp(a: [f64; 4], b: [f64; 4], t: f64) -> [f64; 4] {
    let (qa, mut qb) = (uq(a), uq(b));
    if qa.coords.dot(&qb.coords) < 0.0 {
        qb = UnitQuaternion::new_unchecked(-qb.into_inner());
    }
    let q = qa.try_slerp(&qb, t, 1e-12).unwrap_or(qa).into_inner();
    [q.w, q.i, q.j, q.k]
}

fn lerp3(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

/// The frame at fractional time `t` (seconds, clamped to the clip): linear for positions,
/// slerp for orientations. Exact at source frame times.
pub fn sample(clip: &HumanClip, t: f64) -> HumanFrame {
    let n = clip.frames.len();
    let s = (t * clip.fps).clamp(0.0, (n - 1) as f64);
    let mut i = s.floor() as usize;
    let mut a = s - i as f64;
    if a > 1.0 - 1e-9 {
        i += 1;
        a = 0.0;
    }
    if a < 1e-9 || i + 1 >= n {
        return clip.frames[i.min(n - 1)].clone();
    }
    let (f0, f1) = (&clip.frames[i], &clip.frames[i + 1]);
    let mut out = f0.clone();
    interpolate_into(f0, f1, a, &mut out);
    out
}

/// Blends two frames into `out` without allocating: linear for positions, slerp for
/// orientations (`a` = 0 gives `f0`, 1 gives `f1`).
pub fn interpolate_into(f0: &HumanFrame, f1: &HumanFrame, a: f64, out: &mut HumanFrame) {
    for k in 0..22 {
        out.body_pos[k] = lerp3(f0.body_pos[k], f1.body_pos[k], a);
        out.body_quat[k] = slerp(f0.body_quat[k], f1.body_quat[k], a);
    }
    for h in 0..2 {
        for k in 0..21 {
            out.hands[h].keypoints[k] = lerp3(f0.hands[h].keypoints[k], f1.hands[h].keypoints[k], a);
        }
        out.hands[h].wrist_quat = slerp(f0.hands[h].wrist_quat, f1.hands[h].wrist_quat, a);
    }
}

/// Resamples to `fps`, keeping the start time and covering the clip's duration.
pub fn resample(clip: &HumanClip, fps: f64) -> Result<HumanClip> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(MotionError::Invalid(format!("resample {}: target frame rate {fps} is not positive", clip.name)));
    }
    if clip.frames.is_empty() {
        return Err(MotionError::Invalid(format!("resample {}: the clip has no frames", clip.name)));
    }
    // The tolerance absorbs frame times written with few digits (0.0333333 s).
    let n = (clip.duration() * fps + 1e-6).floor() as usize + 1;
    let mut out = clip.clone();
    out.fps = fps;
    out.frames = (0..n).map(|k| sample(clip, k as f64 / fps)).collect();
    Ok(out)
}

fn mirror_pos(p: [f64; 3]) -> [f64; 3] {
    [p[0], -p[1], p[2]]
}

/// Reflection y -> -y applied to a rotation: M R M with M = diag(1, -1, 1).
fn mirror_quat(q: [f64; 4]) -> [f64; 4] {
    [q[0], -q[1], q[2], -q[3]]
}

/// Sagittal mirror (y -> -y) with left and right swapped. Mirroring a mirror gives the
/// original back, names and flags included.
pub fn mirror(clip: &HumanClip) -> HumanClip {
    let frames = clip
        .frames
        .iter()
        .map(|f| {
            let mut body_pos = [[0.0; 3]; 22];
            let mut body_quat = [[0.0; 4]; 22];
            for k in 0..22 {
                body_pos[k] = mirror_pos(f.body_pos[BODY_MIRROR[k]]);
                body_quat[k] = mirror_quat(f.body_quat[BODY_MIRROR[k]]);
            }
            let hand = |h: &HandFrame| HandFrame { keypoints: h.keypoints.map(mirror_pos), wrist_quat: mirror_quat(h.wrist_quat) };
            HumanFrame { body_pos, body_quat, hands: [hand(&f.hands[1]), hand(&f.hands[0])] }
        })
        .collect();
    let mut out = clip.clone();
    out.frames = frames;
    out.flags.finger_mask.rotate_left(5);
    match (&clip.mirror_of, clip.flags.mirrored) {
        (Some(orig), true) => {
            out.name = orig.clone();
            out.mirror_of = None;
            out.flags.mirrored = false;
        }
        _ => {
            out.name = format!("{}_mirror", clip.name);
            out.mirror_of = Some(clip.name.clone());
            out.flags.mirrored = true;
        }
    }
    out
}

/// The frames with times in `[start, end]` seconds.
pub fn trim(clip: &HumanClip, start: f64, end: f64) -> Result<HumanClip> {
    let bad = |m: String| Err(MotionError::Invalid(format!("trim {}: {m}", clip.name)));
    if !(start.is_finite() && end.is_finite() && start >= 0.0 && end >= start) {
        return bad(format!("bad range {start}..{end} s"));
    }
    let first = (start * clip.fps - 1e-9).ceil().max(0.0) as usize;
    let last = ((end * clip.fps + 1e-9).floor() as usize).min(clip.frames.len().saturating_sub(1));
    if first >= clip.frames.len() || last < first {
        return bad(format!("{start}..{end} s holds no frame of a {:.3} s clip", clip.duration()));
    }
    let mut out = clip.clone();
    out.frames = clip.frames[first..=last].to_vec();
    Ok(out)
}
