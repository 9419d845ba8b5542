//! BVH + rig mapping -> canonical clip. What the source's axes, unit and rest pose are is
//! decided once per file, from the motion itself where the mapping leaves it open:
//! - up axis: the mean head-above-ankles direction over forward kinematics of up to 240
//!   frames spread over the clip;
//! - rest pose: the zero-channel pose classified as a T-pose, an A-pose or other (bones
//!   along their local X, a crouch, anything that is not a standing pose);
//! - subject height: on a standing rest pose, head top to the lowest point; otherwise head
//!   top to the lower foot over the frames (90th percentile, i.e. the standing frames),
//!   with the leg bone lengths as a floor for clips that never stand up;
//! - unit: the one of m, dm (MakeHuman), cm, mm, inch and the CMU ASF unit (inch / 0.45) that gives the
//!   height nearest 1.7 m; a height outside 1.0-2.3 m is an error naming the value and the
//!   overrides (`--unit`, `--up`, `--subject-height`).
//!
//! Joint orientations: on a T-pose rest the rest frames are the canonical identity; on an
//! A-pose the limb rests are swung onto the T-pose directions; on any other rest the
//! constant rest correction of each joint is estimated from the motion (the rotation that
//! best takes the source joint frame onto a frame built from the FK positions: the bone
//! direction plus the elbow/knee hinge, the hips' or shoulders' left-right line, or the
//! parent's frame), so the dynamic twist still comes from the source rotations.
//! Each frame is then forward kinematics plus a fixed change of basis, evaluated in
//! parallel over frames with no per-frame allocation beyond the output frame itself.

use super::mapping::{LengthUnit, RestPose, RigMapping, Source, UpAxis};
use super::neutral_hand::neutral_open_hand;
use crate::bvh::fk::{end_site_world, eval, eval_joints};
use crate::bvh::{Bvh, JointFrames};
use crate::canonical::{joint, ClipFlags, HandFrame, HumanClip, HumanFrame, BODY_JOINTS, HEAD_JOINT_HEIGHT_SHARE};
use crate::error::{MotionError, Result};
use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use rayon::prelude::*;

/// How the up axis (or unit) was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpAxisChoice {
    FromMapping,
    Detected,
    Override,
}

/// What the zero-channel pose of the file looks like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RestKind {
    TPose,
    APose,
    Other,
}

impl RestKind {
    pub fn name(self) -> &'static str {
        match self {
            RestKind::TPose => "t-pose",
            RestKind::APose => "a-pose",
            RestKind::Other => "other",
        }
    }
}

/// User overrides of what the conversion would otherwise detect.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ConvertOptions {
    /// Metres per file unit.
    pub metres_per_unit: Option<f64>,
    /// The file's up axis, e.g. "y", "+z", "-y".
    pub up: Option<String>,
    /// The direction the subject faces in the file, e.g. "+z".
    pub forward: Option<String>,
    /// Subject standing height (m); sets the unit from the measured height.
    pub subject_height: Option<f64>,
}

/// A converted clip and what the conversion decided about the source.
#[derive(Debug, Clone)]
pub struct Conversion {
    pub clip: HumanClip,
    /// The source's up axis as a signed axis name ("+y", "+z", ...).
    pub up_axis: String,
    pub up_choice: UpAxisChoice,
    /// The source's forward axis (the facing direction of its rest pose, or of the first
    /// frame when the rest pose is not a standing pose).
    pub forward_axis: String,
    pub metres_per_unit: f64,
    /// Whether the unit was detected (false: from the mapping or an override).
    pub unit_detected: bool,
    /// The unit's name ("cm", "m", "inch", "mm", "cmu", or "x m" for another scale).
    pub unit_name: String,
    pub rest_pose: RestKind,
    /// Where the subject height was measured ("rest pose", "frames", "bone lengths", "override").
    pub height_from: &'static str,
    /// Per hand (left, right): whether any finger keypoints came from the source.
    pub hands_from_source: [bool; 2],
    /// Per finger, left thumb .. right little: whether it came from the source.
    pub finger_mask: [bool; 10],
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
            Resolved::Joint { j, end_site: true } => (end_site_world(bvh, fr, *j).expect("End Site checked at resolve time"), fr.rot[*j]),
            Resolved::Between { a, b, t } => {
                let (pa, ra) = a.eval(bvh, fr);
                let (pb, rb) = b.eval(bvh, fr);
                let r = ra.try_slerp(&rb, t.min(1.0), 1e-9).unwrap_or(ra);
                (pa.lerp(&pb, *t), r)
            }
        }
    }

    fn pos(&self, bvh: &Bvh, fr: &JointFrames) -> Vector3<f64> {
        self.eval(bvh, fr).0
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

type FingerPlan = Option<[Resolved; 4]>;

/// Pieces of the hierarchy: body sources, per-finger hand sources (`None`: neutral hand).
struct Plan {
    body: Vec<Resolved>,
    hands: [[FingerPlan; 5]; 2],
    head_top: Option<Resolved>,
}

fn plan(bvh: &Bvh, mapping: &RigMapping, source: &str) -> Result<Plan> {
    let body = BODY_JOINTS
        .iter()
        .zip(&mapping.body)
        .map(|(n, s)| resolve(bvh, s, &format!("body joint {n}"), mapping, source))
        .collect::<Result<Vec<_>>>()?;
    // A finger whose joints the file lacks is the neutral hand's finger, not an error:
    // exporters drop finger joints (Thumb1 only, three segments, no tip joint).
    let mut hands: [[FingerPlan; 5]; 2] = Default::default();
    for (side, hand) in mapping.hands.iter().enumerate() {
        for (f, finger) in hand.iter().enumerate() {
            let Some(srcs) = finger else { continue };
            let r: Option<Vec<Resolved>> = srcs.iter().map(|s| resolve(bvh, s, "finger", mapping, source).ok()).collect();
            hands[side][f] = r.map(|v| v.try_into().unwrap_or_else(|_| unreachable!("four sources")));
        }
    }
    let head_top = match &mapping.head_top {
        Some(s) => Some(resolve(bvh, s, "head_top", mapping, source)?),
        None => None,
    };
    Ok(Plan { body, hands, head_top })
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

/// "y", "+z", "-x" -> (axis, sign).
pub fn parse_axis(s: &str) -> Option<(usize, f64)> {
    let s = s.trim().to_ascii_lowercase();
    let (sign, a) = match s.strip_prefix('-') {
        Some(r) => (-1.0, r),
        None => (1.0, s.strip_prefix('+').unwrap_or(&s)),
    };
    AXES.iter().position(|x| *x == a).map(|i| (i, sign))
}

/// Metres per unit of the named length units.
pub fn unit_scale(name: &str) -> Option<f64> {
    match name {
        "m" => Some(1.0),
        "cm" => Some(0.01),
        "mm" => Some(0.001),
        "inch" | "in" => Some(0.0254),
        "cmu" => Some(0.0254 / 0.45),
        "dm" => Some(0.1),
        "ft" => Some(0.3048),
        _ => name.parse::<f64>().ok().filter(|v| *v > 0.0 && v.is_finite()),
    }
}

fn unit_name(scale: f64) -> String {
    for n in ["m", "cm", "mm", "inch", "cmu", "dm", "ft"] {
        if (unit_scale(n).expect("known") / scale - 1.0).abs() < 1e-9 {
            return n.to_string();
        }
    }
    format!("{scale} m")
}

/// The units whose height is tried, nearest 1.7 m wins.
const DETECTABLE_UNITS: [&str; 6] = ["m", "dm", "cm", "mm", "inch", "cmu"];
/// Standing heights accepted from a detected unit (m).
const PLAUSIBLE_HEIGHT: (f64, f64) = (1.0, 2.3);
/// Standing heights accepted from a given unit (m): children, tall subjects.
const POSSIBLE_HEIGHT: (f64, f64) = (0.5, 2.6);
/// Frames of the clip the measurements look at.
const MAX_SAMPLES: usize = 240;

/// One frame's measurements in source coordinates.
struct Sample {
    body: [(Vector3<f64>, UnitQuaternion<f64>); 22],
    head_top: Option<Vector3<f64>>,
    /// Lowest foot point along the up axis is taken over these (ankles, feet, toe tips).
    feet: Vec<Vector3<f64>>,
    /// Per hand: a point the hand points at (middle finger base, else the wrist's child or
    /// End Site), and the index and little finger bases when both come from the source.
    hand_dir: [Option<Vector3<f64>>; 2],
    across_palm: [Option<(Vector3<f64>, Vector3<f64>)>; 2],
    /// Per foot: the toe tip beyond the SMPL foot joint, when there is one.
    toe_tip: [Option<Vector3<f64>>; 2],
}

/// The point a wrist joint points at when the hand has no fingers: its first child or End Site.
fn hand_pointer(bvh: &Bvh, body: &Resolved) -> Option<Resolved> {
    let Resolved::Joint { j, end_site: false } = body else { return None };
    if let Some(c) = bvh.joints.iter().position(|jt| jt.parent == Some(*j)) {
        return Some(Resolved::Joint { j: c, end_site: false });
    }
    bvh.joints[*j].end_site.filter(|o| o.iter().any(|v| *v != 0.0)).map(|_| Resolved::Joint { j: *j, end_site: true })
}

fn take_samples(bvh: &Bvh, plan: &Plan) -> Vec<Sample> {
    let nf = bvh.num_frames();
    let m = nf.min(MAX_SAMPLES);
    let pointers = [hand_pointer(bvh, &plan.body[joint::L_WRIST]), hand_pointer(bvh, &plan.body[joint::R_WRIST])];
    let toe_tips: Vec<Option<Resolved>> = [10usize, 11]
        .iter()
        .map(|&k| match &plan.body[k] {
            Resolved::Joint { j, end_site: false } => hand_pointer(bvh, &Resolved::Joint { j: *j, end_site: false }),
            _ => None,
        })
        .collect();
    let foot_ends: Vec<usize> = [7usize, 8, 10, 11]
        .iter()
        .filter_map(|&k| match &plan.body[k] {
            Resolved::Joint { j, end_site: false } => bvh.joints[*j].end_site.map(|_| *j),
            _ => None,
        })
        .collect();
    let mut fr = JointFrames::new(bvh.joints.len());
    (0..m)
        .map(|i| {
            let f = if m <= 1 { 0 } else { i * (nf - 1) / (m - 1) };
            eval(bvh, Some(bvh.frame(f)), &mut fr);
            let body: [(Vector3<f64>, UnitQuaternion<f64>); 22] = std::array::from_fn(|k| plan.body[k].eval(bvh, &fr));
            let mut feet: Vec<Vector3<f64>> = [7usize, 8, 10, 11].iter().map(|&k| body[k].0).collect();
            feet.extend(foot_ends.iter().filter_map(|&j| end_site_world(bvh, &fr, j)));
            let hand_dir = std::array::from_fn(|s| match &plan.hands[s][2] {
                Some(m) => Some(m[0].pos(bvh, &fr)),
                None => plan.hands[s]
                    .iter()
                    .flatten()
                    .next()
                    .map(|f| f[0].pos(bvh, &fr))
                    .or_else(|| pointers[s].as_ref().map(|p| p.pos(bvh, &fr))),
            });
            let across_palm = std::array::from_fn(|s| match (&plan.hands[s][1], &plan.hands[s][4]) {
                (Some(i), Some(l)) => Some((i[0].pos(bvh, &fr), l[0].pos(bvh, &fr))),
                _ => None,
            });
            let toe_tip = std::array::from_fn(|s| toe_tips[s].as_ref().map(|p| p.pos(bvh, &fr)));
            Sample { body, head_top: plan.head_top.as_ref().map(|h| h.pos(bvh, &fr)), feet, hand_dir, across_palm, toe_tip }
        })
        .collect()
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The canonical change of basis for an up axis and a left direction in source coordinates.
fn basis(up: usize, up_sign: f64, left_v: &Vector3<f64>) -> Option<(Matrix3<f64>, String)> {
    let (left, left_sign) = signed_axis(left_v, Some(up));
    if left_v.norm() == 0.0 || left_v[left].abs() <= 1e-9 * left_v.norm() {
        return None;
    }
    let mut u = Vector3::zeros();
    u[up] = up_sign;
    let mut l = Vector3::zeros();
    l[left] = left_sign;
    let f = l.cross(&u);
    let (fa, fs) = signed_axis(&f, None);
    // Rows: canonical x (forward), y (left), z (up) expressed in source axes.
    Some((Matrix3::from_rows(&[f.transpose(), l.transpose(), u.transpose()]), axis_name(fa, fs)))
}

/// Classifies canonical-axis rest positions (metre scale irrelevant).
fn classify_rest(p: &[Vector3<f64>; 22]) -> RestKind {
    let dir = |a: usize, b: usize| {
        let d = p[b] - p[a];
        if d.norm() > 0.0 {
            d / d.norm()
        } else {
            d
        }
    };
    let legs_down = [(1, 4), (2, 5), (4, 7), (5, 8)].iter().all(|&(a, b)| dir(a, b).z < -0.85);
    let torso_up = dir(0, 15).z > 0.85;
    if !(legs_down && torso_up) {
        return RestKind::Other;
    }
    let arm = |s: usize| {
        let d = dir(16 + s, 20 + s);
        let out = if s == 0 { d.y } else { -d.y };
        if out > 0.9 {
            Some(RestKind::TPose)
        } else if out > 0.25 && d.z < -0.3 && d.z > -0.95 && d.x.abs() < 0.5 {
            Some(RestKind::APose)
        } else {
            None
        }
    };
    match (arm(0), arm(1)) {
        (Some(RestKind::TPose), Some(RestKind::TPose)) => RestKind::TPose,
        (Some(_), Some(_)) => RestKind::APose,
        _ => RestKind::Other,
    }
}

/// Converts a BVH clip to canonical frames through `mapping`; `source` is recorded as the
/// clip's provenance and named in errors.
pub fn convert(bvh: &Bvh, mapping: &RigMapping, source: &str) -> Result<Conversion> {
    convert_with(bvh, mapping, source, &ConvertOptions::default())
}

/// [`convert`] with user overrides of the unit, axes and height.
pub fn convert_with(bvh: &Bvh, mapping: &RigMapping, source: &str, opt: &ConvertOptions) -> Result<Conversion> {
    let plan = plan(bvh, mapping, source)?;
    let bad = |m: String| MotionError::file(source, m);
    let nj = bvh.joints.len();

    let mut rest = JointFrames::new(nj);
    eval(bvh, None, &mut rest);
    let rest_body: Vec<(Vector3<f64>, UnitQuaternion<f64>)> = plan.body.iter().map(|r| r.eval(bvh, &rest)).collect();
    let samples = take_samples(bvh, &plan);

    // Up axis.
    let (up, up_sign, up_choice) = if let Some(u) = &opt.up {
        let (a, s) = parse_axis(u).ok_or_else(|| bad(format!("--up {u:?}: expected x, y or z with an optional sign")))?;
        (a, s, UpAxisChoice::Override)
    } else {
        match mapping.up {
            UpAxis::Y => (1, 1.0, UpAxisChoice::FromMapping),
            UpAxis::Z => (2, 1.0, UpAxisChoice::FromMapping),
            UpAxis::Auto => {
                let mut v = Vector3::zeros();
                for s in &samples {
                    let top = s.head_top.unwrap_or(s.body[joint::HEAD].0);
                    let d = top - (s.body[joint::L_ANKLE].0 + s.body[joint::R_ANKLE].0) * 0.5;
                    if d.norm() > 0.0 {
                        v += d / d.norm();
                    }
                }
                if v.norm() == 0.0 {
                    return Err(bad("cannot detect the up axis: head and ankles coincide in every frame; pass --up".into()));
                }
                let (a, s) = signed_axis(&v, None);
                (a, s, UpAxisChoice::Detected)
            }
        }
    };

    // Left/forward from the rest pose first; the rest kind decides whether it stands.
    let left_rest = rest_body[joint::L_HIP].0 - rest_body[joint::R_HIP].0;
    let forward_override = match &opt.forward {
        Some(f) => {
            let (a, s) = parse_axis(f).ok_or_else(|| bad(format!("--forward {f:?}: expected x, y or z with an optional sign")))?;
            if a == up {
                return Err(bad(format!("--forward {f} lies along the up axis {}", axis_name(up, up_sign))));
            }
            let mut u = Vector3::zeros();
            u[up] = up_sign;
            let mut fw = Vector3::zeros();
            fw[a] = s;
            Some(u.cross(&fw))
        }
        None => None,
    };
    let rest_basis = basis(up, up_sign, forward_override.as_ref().unwrap_or(&left_rest));
    let rest_kind = match &rest_basis {
        Some((c, _)) => classify_rest(&std::array::from_fn(|k| c * rest_body[k].0)),
        None => RestKind::Other,
    };
    let (c_mat, forward_axis) = match (rest_kind, rest_basis, forward_override) {
        (RestKind::TPose | RestKind::APose, Some(b), _) | (_, Some(b), Some(_)) => b,
        _ => {
            let left0 = samples[0].body[joint::L_HIP].0 - samples[0].body[joint::R_HIP].0;
            basis(up, up_sign, &left0).ok_or_else(|| bad("cannot tell left from right: the hips coincide in the first frame".into()))?
        }
    };
    let c_rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(c_mat));
    let height_along = |p: &Vector3<f64>| p[up] * up_sign;

    // Subject height in file units, and the ground.
    let standing_rest = rest_kind != RestKind::Other;
    let (height_units, ground_units, height_from) = if standing_rest {
        let mut lo = f64::INFINITY;
        for j in 0..nj {
            lo = lo.min(height_along(&rest.pos[j]));
            if let Some(e) = end_site_world(bvh, &rest, j) {
                lo = lo.min(height_along(&e));
            }
        }
        let h = match &plan.head_top {
            Some(t) => height_along(&t.pos(bvh, &rest)) - lo,
            None => (height_along(&rest_body[joint::HEAD].0) - lo) / HEAD_JOINT_HEIGHT_SHARE,
        };
        (h, lo, "rest pose")
    } else {
        let mut hs: Vec<f64> = samples
            .iter()
            .map(|s| {
                let lo = s.feet.iter().map(&height_along).fold(f64::INFINITY, f64::min);
                match s.head_top {
                    Some(t) => height_along(&t) - lo,
                    None => (height_along(&s.body[joint::HEAD].0) - lo) / HEAD_JOINT_HEIGHT_SHARE,
                }
            })
            .collect();
        let standing = percentile(&mut hs, 0.9);
        // Thigh + shin is about 0.47 of stature: a floor for clips that never stand.
        let mut legs: Vec<f64> = samples
            .iter()
            .map(|s| {
                0.5 * ((s.body[joint::L_HIP].0 - s.body[joint::L_KNEE].0).norm()
                    + (s.body[joint::L_KNEE].0 - s.body[joint::L_ANKLE].0).norm()
                    + (s.body[joint::R_HIP].0 - s.body[joint::R_KNEE].0).norm()
                    + (s.body[joint::R_KNEE].0 - s.body[joint::R_ANKLE].0).norm())
            })
            .collect();
        let from_bones = percentile(&mut legs, 0.5) / 0.47;
        if standing >= 0.8 * from_bones {
            (standing, f64::NAN, "frames")
        } else {
            (from_bones, f64::NAN, "bone lengths")
        }
    };
    let overrides = "pass --unit (m, cm, mm, inch, cmu or metres per unit), --up or --subject-height";
    let (scale, unit_detected) = if let Some(h) = opt.subject_height {
        if !(h.is_finite() && h > 0.0 && height_units > 0.0) {
            return Err(bad(format!("--subject-height {h}: the measured height is {height_units} file units; cannot scale")));
        }
        (h / height_units, false)
    } else {
        let given = opt.metres_per_unit.or(match mapping.unit {
            LengthUnit::Scale(s) => Some(s),
            LengthUnit::Auto => None,
        });
        match given {
            Some(s) => {
                let h = height_units * s;
                if !(h.is_finite() && (POSSIBLE_HEIGHT.0..=POSSIBLE_HEIGHT.1).contains(&h)) {
                    return Err(bad(format!(
                        "implausible subject height {h:.3} m measured ({height_units:.4} file units at {s} m per unit, from the {height_from}); {overrides}"
                    )));
                }
                (s, false)
            }
            None => {
                let best = DETECTABLE_UNITS
                    .iter()
                    .map(|n| unit_scale(n).expect("known unit"))
                    .min_by(|a, b| ((height_units * a) / 1.7).ln().abs().total_cmp(&((height_units * b) / 1.7).ln().abs()))
                    .expect("units");
                let h = height_units * best;
                if !(h.is_finite() && (PLAUSIBLE_HEIGHT.0..=PLAUSIBLE_HEIGHT.1).contains(&h)) {
                    return Err(bad(format!(
                        "implausible subject height: measured {height_units:.4} file units (from the {height_from}), which is {h:.3} m in the nearest unit ({}); {overrides}",
                        unit_name(best)
                    )));
                }
                (best, true)
            }
        }
    };
    let to_c = |p: &Vector3<f64>| c_mat * p * scale;
    let subject_height = height_units * scale;
    let _ = ground_units;

    // Per-joint correction K with q_canonical = C * q_source * K.
    let rest_choice = match mapping.rest_pose {
        RestPose::TPose => RestKind::TPose,
        RestPose::FromGeometry => RestKind::APose,
        RestPose::Auto => rest_kind,
    };
    let correction: Vec<UnitQuaternion<f64>> = match rest_choice {
        RestKind::TPose | RestKind::APose => {
            let rest_canon: Vec<UnitQuaternion<f64>> = (0..22)
                .map(|k| {
                    if rest_choice == RestKind::TPose {
                        UnitQuaternion::identity()
                    } else {
                        limb_rest_orientation(k, bvh, &rest, &plan, &rest_body, &to_c)
                    }
                })
                .collect();
            (0..22).map(|k| rest_body[k].1.inverse() * c_rot.inverse() * rest_canon[k]).collect()
        }
        RestKind::Other => corrections_from_motion(&samples, &c_mat, &c_rot),
    };

    // Only the joints the mapping reads, and their ancestors, need forward kinematics.
    let mut used = vec![false; nj];
    let mut refs = Vec::new();
    plan.body.iter().chain(plan.hands.iter().flatten().flatten().flatten()).for_each(|r| r.joints(&mut refs));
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
    let mut finger_mask = [false; 10];
    for s in 0..2 {
        for f in 0..5 {
            finger_mask[s * 5 + f] = plan.hands[s][f].is_some();
        }
    }
    let hands_from_source = [finger_mask[..5].iter().any(|x| *x), finger_mask[5..].iter().any(|x| *x)];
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
                let hands: [HandFrame; 2] = std::array::from_fn(|side| {
                    let mut h = neutral_open_hand(side, &wrist[side].0, &wrist[side].1, subject_height);
                    for (f, finger) in plan.hands[side].iter().enumerate() {
                        if let Some(srcs) = finger {
                            for (k, s) in srcs.iter().enumerate() {
                                let p = to_c(&s.pos(bvh, fr));
                                h.keypoints[1 + 4 * f + k] = [p.x, p.y, p.z];
                            }
                        }
                    }
                    h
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
        flags: ClipFlags { no_fingers_in_source: !finger_mask.iter().any(|x| *x), mirrored: false, finger_mask },
        mirror_of: None,
    };
    let (ua, us) = (up, up_sign);
    Ok(Conversion {
        clip,
        up_axis: axis_name(ua, us),
        up_choice,
        forward_axis,
        metres_per_unit: scale,
        unit_detected,
        unit_name: if opt.subject_height.is_some() { format!("{scale:.6} m (from --subject-height)") } else { unit_name(scale) },
        rest_pose: rest_kind,
        height_from: if opt.subject_height.is_some() { "override" } else { height_from },
        hands_from_source,
        finger_mask,
    })
}

/// The rotation taking the canonical axes `a` (primary) and `b` (secondary) onto the
/// measured `d` and `e`; `None` when `e` is nearly parallel to `d`.
fn frame_onto(a: &Vector3<f64>, b: &Vector3<f64>, d: &Vector3<f64>, e: &Vector3<f64>) -> Option<UnitQuaternion<f64>> {
    let dn = d.try_normalize(1e-12)?;
    let e_perp = e - dn * dn.dot(e);
    if e_perp.norm() < 0.2 * e.norm() || e.norm() == 0.0 {
        return None;
    }
    let en = e_perp.normalize();
    let an = a.normalize();
    let bn = (b - an * an.dot(b)).normalize();
    let src = Matrix3::from_columns(&[an, bn, an.cross(&bn)]);
    let dst = Matrix3::from_columns(&[dn, en, dn.cross(&en)]);
    Some(UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(dst * src.transpose())))
}

/// Chordal mean of unit quaternions (sign-aligned to the first).
fn mean_rotation(qs: &[UnitQuaternion<f64>]) -> Option<UnitQuaternion<f64>> {
    let first = qs.first()?;
    let mut acc = Quaternion::new(0.0, 0.0, 0.0, 0.0);
    for q in qs {
        let qq = q.quaternion();
        acc += if qq.dot(first.quaternion()) < 0.0 { -qq } else { *qq };
    }
    (acc.norm() > 0.0).then(|| UnitQuaternion::from_quaternion(acc))
}

/// Rest corrections for a rest pose that is not a standing pose: for each joint, the mean
/// over the sampled frames of `(C q_source)^-1 G`, where `G` is the canonical frame built
/// from the FK positions (see the module comment). Joints are done parent-first so hands
/// and feet can borrow their forearm's and shin's corrected frames.
fn corrections_from_motion(samples: &[Sample], c_mat: &Matrix3<f64>, c_rot: &UnitQuaternion<f64>) -> Vec<UnitQuaternion<f64>> {
    let x = Vector3::x();
    let y = Vector3::y();
    let z = Vector3::z();
    let p = |s: &Sample, k: usize| c_mat * s.body[k].0;
    let src = |s: &Sample, k: usize| c_rot * s.body[k].1;
    let mut k_out = vec![UnitQuaternion::identity(); 22];
    let fit = |k: usize, g: &dyn Fn(&Sample) -> Option<UnitQuaternion<f64>>, fallback: &dyn Fn(&Sample) -> Option<UnitQuaternion<f64>>| {
        let mut qs: Vec<UnitQuaternion<f64>> = samples.iter().filter_map(|s| g(s).map(|gq| src(s, k).inverse() * gq)).collect();
        if qs.len() < 3 {
            qs = samples.iter().filter_map(|s| fallback(s).map(|gq| src(s, k).inverse() * gq)).collect();
        }
        mean_rotation(&qs).unwrap_or_else(UnitQuaternion::identity)
    };
    let none = |_: &Sample| None;
    let hips = |s: &Sample| p(s, 1) - p(s, 2);
    let shoulders = |s: &Sample| p(s, 16) - p(s, 17);
    k_out[0] = fit(0, &|s| frame_onto(&y, &z, &hips(s), &(p(s, 3) - p(s, 0))), &none);
    k_out[3] = fit(3, &|s| frame_onto(&z, &y, &(p(s, 6) - p(s, 3)), &hips(s)), &none);
    k_out[6] = fit(6, &|s| frame_onto(&z, &y, &(p(s, 9) - p(s, 6)), &shoulders(s)), &none);
    k_out[9] = fit(9, &|s| frame_onto(&z, &y, &(p(s, 12) - p(s, 9)), &shoulders(s)), &none);
    k_out[12] = fit(12, &|s| frame_onto(&z, &y, &(p(s, 15) - p(s, 12)), &shoulders(s)), &none);
    k_out[15] = fit(
        15,
        &|s| {
            let up = match s.head_top {
                Some(t) => c_mat * t - p(s, 15),
                None => p(s, 15) - p(s, 12),
            };
            frame_onto(&z, &y, &up, &shoulders(s))
        },
        &none,
    );
    for side in 0..2 {
        let sy = if side == 0 { y } else { -y };
        let (collar, shoulder, elbow, wrist) = (13 + side, 16 + side, 18 + side, 20 + side);
        let (hip, knee, ankle, foot) = (1 + side, 4 + side, 7 + side, 10 + side);
        let spine_up = |s: &Sample| p(s, 12) - p(s, 9);
        k_out[collar] = fit(collar, &|s| frame_onto(&sy, &z, &(p(s, shoulder) - p(s, collar)), &spine_up(s)), &none);
        // The elbow hinge: upper arm x forearm is canonical (a x +X) when the elbow bends.
        let hinge = |s: &Sample| {
            let (u, f) = (p(s, elbow) - p(s, shoulder), p(s, wrist) - p(s, elbow));
            let c = u.cross(&f);
            (c.norm() > (20f64).to_radians().sin() * u.norm() * f.norm()).then_some(c)
        };
        let b = sy.cross(&x);
        k_out[shoulder] = fit(shoulder, &|s| hinge(s).and_then(|h| frame_onto(&sy, &b, &(p(s, elbow) - p(s, shoulder)), &h)), &|s| {
            frame_onto(&sy, &z, &(p(s, elbow) - p(s, shoulder)), &spine_up(s))
        });
        k_out[elbow] = fit(elbow, &|s| hinge(s).and_then(|h| frame_onto(&sy, &b, &(p(s, wrist) - p(s, elbow)), &h)), &|s| {
            frame_onto(&sy, &z, &(p(s, wrist) - p(s, elbow)), &spine_up(s))
        });
        let k_elbow = k_out[elbow];
        let fore_frame = |s: &Sample| src(s, elbow) * k_elbow;
        k_out[wrist] = fit(
            wrist,
            &|s| {
                let d = c_mat * s.hand_dir[side]? - p(s, wrist);
                match s.across_palm[side] {
                    Some((i, l)) => frame_onto(&sy, &x, &d, &(c_mat * (i - l))),
                    None => frame_onto(&sy, &x, &d, &(fore_frame(s) * x)),
                }
            },
            &|s| Some(fore_frame(s)),
        );
        let knee_hinge = |s: &Sample| {
            let (u, f) = (p(s, knee) - p(s, hip), p(s, ankle) - p(s, knee));
            let c = u.cross(&f);
            (c.norm() > (15f64).to_radians().sin() * u.norm() * f.norm()).then_some(c)
        };
        k_out[hip] = fit(hip, &|s| knee_hinge(s).and_then(|h| frame_onto(&-z, &y, &(p(s, knee) - p(s, hip)), &h)), &|s| {
            frame_onto(&-z, &y, &(p(s, knee) - p(s, hip)), &hips(s))
        });
        k_out[knee] = fit(knee, &|s| knee_hinge(s).and_then(|h| frame_onto(&-z, &y, &(p(s, ankle) - p(s, knee)), &h)), &|s| {
            frame_onto(&-z, &y, &(p(s, ankle) - p(s, knee)), &hips(s))
        });
        let k_knee = k_out[knee];
        let shin_frame = |s: &Sample| src(s, knee) * k_knee;
        // Ankle to toe base points forward and about 20 degrees down when standing.
        let foot_dir = Vector3::new((20f64).to_radians().cos(), 0.0, -(20f64).to_radians().sin());
        k_out[ankle] =
            fit(ankle, &|s| frame_onto(&foot_dir, &y, &(p(s, foot) - p(s, ankle)), &(shin_frame(s) * y)), &|s| Some(shin_frame(s)));
        let k_ankle = k_out[ankle];
        let ankle_frame = |s: &Sample| src(s, ankle) * k_ankle;
        k_out[foot] =
            fit(foot, &|s| frame_onto(&x, &y, &(c_mat * s.toe_tip[side]? - p(s, foot)), &(ankle_frame(s) * y)), &|s| Some(ankle_frame(s)));
    }
    k_out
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
            match &plan.hands[side][2] {
                Some(h) => Some(to_c(&h[0].pos(bvh, rest))),
                None => hand_pointer(bvh, &plan.body[k]).map(|r| to_c(&r.pos(bvh, rest))),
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
