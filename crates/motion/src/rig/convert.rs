//! BVH + rig mapping -> canonical clip. The source's axes and unit are fixed once from
//! the rest pose (or the mapping); each frame is then forward kinematics plus a fixed
//! change of basis, evaluated in parallel over frames with no per-frame allocation
//! beyond the output frame itself.

use super::mapping::{LengthUnit, RestPose, RigMapping, Source, UpAxis};
use super::neutral_hand::neutral_open_hand;
use crate::bvh::fk::{end_site_world, eval, eval_joints};
use crate::bvh::{Bvh, JointFrames};
use crate::canonical::{ClipFlags, HandFrame, HumanClip, HumanFrame, BODY_JOINTS, HAND_KEYPOINTS};
use crate::error::{MotionError, Result};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rayon::prelude::*;

/// How the up axis was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpAxisChoice {
    FromMapping,
    Detected,
}

/// A converted clip and what the conversion decided about the source.
#[derive(Debug, Clone)]
pub struct Conversion {
    pub clip: HumanClip,
    /// The source's up axis as a signed axis name ("+y", "+z", ...).
    pub up_axis: String,
    pub up_choice: UpAxisChoice,
    /// The source's forward axis (the facing direction of its rest pose).
    pub forward_axis: String,
    pub metres_per_unit: f64,
    pub unit_detected: bool,
    /// Per hand (left, right): whether the finger keypoints came from the source.
    pub hands_from_source: [bool; 2],
}

/// [`convert`], keeping only the clip.
pub fn to_canonical(bvh: &Bvh, mapping: &RigMapping, source: &str) -> Result<HumanClip> {
    convert(bvh, mapping, source).map(|c| c.clip)
}

enum Resolved {
    Joint { j: usize, end_site: bool },
    Between { a: Box<Resolved>, b: Box<Resolved>, t: f64 },
}

impl Resolved {
    fn joints(&self, out: &mut Vec<usize>) {
        match self {
            Resolved::Joint { j, .. } => out.push(*j),
            Resolved::Between { a, b, .. } => {
                a.joints(out);
                b.joints(out);
            }
        }
    }

    fn eval(&self, bvh: &Bvh, fr: &JointFrames) -> (Vector3<f64>, UnitQuaternion<f64>) {
        match self {
            Resolved::Joint { j, end_site: false } => (fr.pos[*j], fr.rot[*j]),
            Resolved::Joint { j, end_site: true } => {
                (end_site_world(bvh, fr, *j).expect("End Site checked at resolve time"), fr.rot[*j])
            }
            Resolved::Between { a, b, t } => {
                let (pa, ra) = a.eval(bvh, fr);
                let (pb, rb) = b.eval(bvh, fr);
                let r = ra.try_slerp(&rb, *t, 1e-9).unwrap_or(ra);
                (pa.lerp(&pb, *t), r)
            }
        }
    }
}

fn resolve(bvh: &Bvh, src: &Source, what: &str, mapping: &RigMapping, source: &str) -> Result<Resolved> {
    match src {
        Source::Joint { name, end_site } => {
            let j = mapping.find(name, |n| bvh.joint_index(n).is_some()).and_then(|n| bvh.joint_index(&n)).ok_or_else(|| {
                MotionError::file(&mapping.path, format!("maps {what} to BVH joint {name:?}, which {source} does not have"))
            })?;
            if *end_site && bvh.joints[j].end_site.is_none() {
                return Err(MotionError::file(
                    &mapping.path,
                    format!("maps {what} to the End Site of {name:?}, which has none in {source}"),
                ));
            }
            Ok(Resolved::Joint { j, end_site: *end_site })
        }
        Source::Between { a, b, t } => Ok(Resolved::Between {
            a: Box::new(resolve(bvh, a, what, mapping, source)?),
            b: Box::new(resolve(bvh, b, what, mapping, source)?),
            t: *t,
        }),
    }
}

/// Pieces of the hierarchy: body sources, hand sources or `None` (neutral hand).
struct Plan {
    body: Vec<Resolved>,
    hands: [Option<Vec<Resolved>>; 2],
}

fn plan(bvh: &Bvh, mapping: &RigMapping, source: &str) -> Result<Plan> {
    let body = BODY_JOINTS
        .iter()
        .zip(&mapping.body)
        .map(|(n, s)| resolve(bvh, s, &format!("body joint {n}"), mapping, source))
        .collect::<Result<Vec<_>>>()?;
    let mut hands = [None, None];
    for (side, hand) in mapping.hands.iter().enumerate() {
        let Some(srcs) = hand else { continue };
        let side_name = ["left", "right"][side];
        // The wrist keypoint usually shares the body's wrist joint; the fingers decide.
        let finger_names: Vec<&str> = srcs[1..].iter().flat_map(|s| s.joint_names()).collect();
        let present = finger_names.iter().filter(|n| mapping.find(n, |x| bvh.joint_index(x).is_some()).is_some()).count();
        if present == 0 {
            continue;
        }
        hands[side] = Some(
            HAND_KEYPOINTS
                .iter()
                .zip(srcs)
                .map(|(k, s)| resolve(bvh, s, &format!("{side_name} hand keypoint {k}"), mapping, source))
                .collect::<Result<Vec<_>>>()?,
        );
    }
    Ok(Plan { body, hands })
}

const AXES: [&str; 3] = ["x", "y", "z"];

fn signed_axis(v: &Vector3<f64>, exclude: Option<usize>) -> (usize, f64) {
    let mut best = (0, 0.0f64);
    for a in 0..3 {
        if Some(a) != exclude && v[a].abs() > best.1.abs() {
            best = (a, v[a]);
        }
    }
    (best.0, best.1.signum())
}

fn axis_name(a: usize, s: f64) -> String {
    format!("{}{}", if s < 0.0 { "-" } else { "+" }, AXES[a])
}

/// Converts a BVH clip to canonical frames through `mapping`; `source` is recorded as the
/// clip's provenance and named in errors.
pub fn convert(bvh: &Bvh, mapping: &RigMapping, source: &str) -> Result<Conversion> {
    let plan = plan(bvh, mapping, source)?;
    let bad = |m: String| MotionError::file(source, m);
    let nj = bvh.joints.len();

    // Rest pose in source coordinates.
    let mut rest = JointFrames::new(nj);
    eval(bvh, None, &mut rest);
    let rest_body: Vec<(Vector3<f64>, UnitQuaternion<f64>)> = plan.body.iter().map(|r| r.eval(bvh, &rest)).collect();

    let (up, up_sign, up_choice) = match mapping.up {
        UpAxis::Y => (1, 1.0, UpAxisChoice::FromMapping),
        UpAxis::Z => (2, 1.0, UpAxisChoice::FromMapping),
        UpAxis::Auto => {
            let v = rest_body[15].0 - (rest_body[7].0 + rest_body[8].0) * 0.5;
            if v.norm() == 0.0 {
                return Err(bad("cannot detect the up axis: head and ankles coincide in the rest pose".into()));
            }
            let (a, s) = signed_axis(&v, None);
            (a, s, UpAxisChoice::Detected)
        }
    };
    let left_v = rest_body[1].0 - rest_body[2].0;
    let (left, left_sign) = signed_axis(&left_v, Some(up));
    if left_v[left].abs() <= 1e-9 * left_v.norm().max(1e-300) || left_v.norm() == 0.0 {
        return Err(bad("cannot tell left from right: the hips coincide in the rest pose".into()));
    }
    let mut u = Vector3::zeros();
    u[up] = up_sign;
    let mut l = Vector3::zeros();
    l[left] = left_sign;
    let f = l.cross(&u);
    let (fa, fs) = signed_axis(&f, None);
    // Rows: canonical x (forward), y (left), z (up) expressed in source axes.
    let c_mat = Matrix3::from_rows(&[f.transpose(), l.transpose(), u.transpose()]);
    let c_rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(c_mat));

    // Unit.
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for j in 0..nj {
        let mut upd = |p: Vector3<f64>| {
            let h = p[up] * up_sign;
            lo = lo.min(h);
            hi = hi.max(h);
        };
        upd(rest.pos[j]);
        if let Some(e) = end_site_world(bvh, &rest, j) {
            upd(e);
        }
    }
    let extent = hi - lo;
    let (scale, unit_detected) = match mapping.unit {
        LengthUnit::Scale(s) => (s, false),
        LengthUnit::Auto => {
            let s = if (0.5..=3.0).contains(&extent) {
                1.0
            } else if (50.0..=300.0).contains(&extent) {
                0.01
            } else if (500.0..=3000.0).contains(&extent) {
                0.001
            } else {
                return Err(bad(format!(
                    "cannot detect the length unit: the rest pose is {extent} units tall (expected 0.5-3 m, 50-300 cm or 500-3000 mm); set `unit` in {}",
                    mapping.path.display()
                )));
            };
            (s, true)
        }
    };
    let to_c = |p: &Vector3<f64>| c_mat * p * scale;

    // Subject height: to the crown when the mapping names it, else from the head joint,
    // which sits about 0.93 of stature up in adults.
    let head_top = match &mapping.head_top {
        Some(s) => Some(resolve(bvh, s, "head_top", mapping, source)?.eval(bvh, &rest).0),
        None => None,
    };
    let ground = lo * scale;
    let subject_height = match head_top {
        Some(top) => (top[up] * up_sign) * scale - ground,
        None => ((rest_body[15].0[up] * up_sign) * scale - ground) / 0.93,
    };
    if !(subject_height.is_finite() && subject_height > 0.3) {
        return Err(bad(format!("implausible subject height {subject_height:.3} m in the rest pose")));
    }

    // Rest orientation of each canonical joint, then the per-joint correction K with
    // q_canonical = C * q_source * K, so the rest pose gets exactly that orientation.
    let rest_canon: Vec<UnitQuaternion<f64>> = (0..22)
        .map(|k| match mapping.rest_pose {
            RestPose::TPose => UnitQuaternion::identity(),
            RestPose::FromGeometry => limb_rest_orientation(k, bvh, &rest, &plan, &rest_body, &to_c),
        })
        .collect();
    let correction: Vec<UnitQuaternion<f64>> =
        (0..22).map(|k| rest_body[k].1.inverse() * c_rot.inverse() * rest_canon[k]).collect();

    // Only the joints the mapping reads, and their ancestors, need forward kinematics.
    let mut used = vec![false; nj];
    let mut refs = Vec::new();
    plan.body.iter().chain(plan.hands.iter().flatten().flatten()).for_each(|r| r.joints(&mut refs));
    for mut j in refs {
        while !used[j] {
            used[j] = true;
            match bvh.joints[j].parent {
                Some(p) => j = p,
                None => break,
            }
        }
    }
    let needed: Vec<usize> = (0..nj).filter(|&j| used[j]).collect();
    let hands_from_source = [plan.hands[0].is_some(), plan.hands[1].is_some()];
    let frames: Vec<HumanFrame> = (0..bvh.num_frames())
        .into_par_iter()
        .map_init(
            || JointFrames::new(nj),
            |fr, fi| {
                eval_joints(bvh, Some(bvh.frame(fi)), fr, needed.iter().copied());
                let mut body_pos = [[0.0; 3]; 22];
                let mut body_quat = [[1.0, 0.0, 0.0, 0.0]; 22];
                let mut wrist = [(Vector3::zeros(), UnitQuaternion::identity()); 2];
                for k in 0..22 {
                    let (p, q) = plan.body[k].eval(bvh, fr);
                    let pc = to_c(&p);
                    let qc = c_rot * q * correction[k];
                    body_pos[k] = [pc.x, pc.y, pc.z];
                    let qq = qc.quaternion();
                    body_quat[k] = [qq.w, qq.i, qq.j, qq.k];
                    if k == 20 || k == 21 {
                        wrist[k - 20] = (pc, qc);
                    }
                }
                let hands: [HandFrame; 2] = std::array::from_fn(|side| match &plan.hands[side] {
                    Some(srcs) => {
                        let mut keypoints = [[0.0; 3]; 21];
                        for (kp, s) in keypoints.iter_mut().zip(srcs) {
                            let p = to_c(&s.eval(bvh, fr).0);
                            *kp = [p.x, p.y, p.z];
                        }
                        HandFrame { keypoints, wrist_quat: body_quat[20 + side] }
                    }
                    None => neutral_open_hand(side, &wrist[side].0, &wrist[side].1, subject_height),
                });
                HumanFrame { body_pos, body_quat, hands }
            },
        )
        .collect();

    let name = std::path::Path::new(source)
        .file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".bvh").trim_end_matches(".BVH").to_string())
        .unwrap_or_else(|| source.to_string());
    let clip = HumanClip {
        name,
        fps: bvh.fps(),
        frames,
        subject_height,
        source: source.to_string(),
        mapping: format!("{} ({})", mapping.name, mapping.path.display()),
        regime: None,
        flags: ClipFlags { no_fingers_in_source: !(hands_from_source[0] && hands_from_source[1]), mirrored: false },
        mirror_of: None,
    };
    Ok(Conversion {
        clip,
        up_axis: axis_name(up, up_sign),
        up_choice,
        forward_axis: axis_name(fa, fs),
        metres_per_unit: scale,
        unit_detected,
        hands_from_source,
    })
}

/// Limb segments: (joint, child joint or None for the hand, T-pose direction).
const LIMBS: [(usize, Option<usize>, [f64; 3]); 12] = [
    (13, Some(16), [0.0, 1.0, 0.0]),
    (14, Some(17), [0.0, -1.0, 0.0]),
    (16, Some(18), [0.0, 1.0, 0.0]),
    (17, Some(19), [0.0, -1.0, 0.0]),
    (18, Some(20), [0.0, 1.0, 0.0]),
    (19, Some(21), [0.0, -1.0, 0.0]),
    (20, None, [0.0, 1.0, 0.0]),
    (21, None, [0.0, -1.0, 0.0]),
    (1, Some(4), [0.0, 0.0, -1.0]),
    (2, Some(5), [0.0, 0.0, -1.0]),
    (4, Some(7), [0.0, 0.0, -1.0]),
    (5, Some(8), [0.0, 0.0, -1.0]),
];

fn limb_rest_orientation(
    k: usize,
    bvh: &Bvh,
    rest: &JointFrames,
    plan: &Plan,
    rest_body: &[(Vector3<f64>, UnitQuaternion<f64>)],
    to_c: &dyn Fn(&Vector3<f64>) -> Vector3<f64>,
) -> UnitQuaternion<f64> {
    let Some(&(_, child, tdir)) = LIMBS.iter().find(|l| l.0 == k) else {
        return UnitQuaternion::identity();
    };
    let from = to_c(&rest_body[k].0);
    let to = match child {
        Some(c) => Some(to_c(&rest_body[c].0)),
        None => {
            // The hand points at the middle finger's base, else the wrist joint's first child
            // or End Site.
            let side = k - 20;
            match &plan.hands[side] {
                Some(h) => Some(to_c(&h[9].eval(bvh, rest).0)),
                None => match &plan.body[k] {
                    Resolved::Joint { j, end_site: false } => bvh
                        .joints
                        .iter()
                        .position(|jt| jt.parent == Some(*j))
                        .map(|c| rest.pos[c])
                        .or_else(|| end_site_world(bvh, rest, *j))
                        .map(|p| to_c(&p)),
                    _ => None,
                },
            }
        }
    };
    let Some(to) = to else { return UnitQuaternion::identity() };
    let d = to - from;
    if d.norm() < 1e-9 {
        return UnitQuaternion::identity();
    }
    UnitQuaternion::rotation_between(&Vector3::from(tdir), &d).unwrap_or_else(UnitQuaternion::identity)
}
