//! Forward kinematics: channel values -> world joint frames, in the file's units and axes.
//! [`Fk`] holds the buffers; evaluating a frame allocates nothing.

use super::{Bvh, Channel};
use nalgebra::{UnitQuaternion, Vector3};

/// World frames of every joint for one frame.
#[derive(Debug, Clone)]
pub struct JointFrames {
    pub pos: Vec<Vector3<f64>>,
    pub rot: Vec<UnitQuaternion<f64>>,
}

impl JointFrames {
    pub fn new(n: usize) -> JointFrames {
        JointFrames { pos: vec![Vector3::zeros(); n], rot: vec![UnitQuaternion::identity(); n] }
    }
}

/// Reusable FK evaluator for one clip.
pub struct Fk<'a> {
    bvh: &'a Bvh,
    pub frames: JointFrames,
}

impl<'a> Fk<'a> {
    pub fn new(bvh: &'a Bvh) -> Fk<'a> {
        Fk { bvh, frames: JointFrames::new(bvh.joints.len()) }
    }

    /// Evaluates frame `f` into `self.frames`.
    pub fn frame(&mut self, f: usize) -> &JointFrames {
        eval(self.bvh, Some(self.bvh.frame(f)), &mut self.frames);
        &self.frames
    }

    /// The rest pose: offsets only, no rotation.
    pub fn rest(&mut self) -> &JointFrames {
        eval(self.bvh, None, &mut self.frames);
        &self.frames
    }

    /// World position of joint `j`'s End Site in the last evaluated frame.
    pub fn end_site(&self, j: usize) -> Option<Vector3<f64>> {
        end_site_world(self.bvh, &self.frames, j)
    }
}

pub(crate) fn end_site_world(bvh: &Bvh, fr: &JointFrames, j: usize) -> Option<Vector3<f64>> {
    let e = bvh.joints.get(j)?.end_site?;
    Some(fr.pos[j] + fr.rot[j] * Vector3::from(e))
}

fn axis_rot(axis: usize, deg: f64) -> UnitQuaternion<f64> {
    let (s, c) = (0.5 * deg.to_radians()).sin_cos();
    let q = match axis {
        0 => nalgebra::Quaternion::new(c, s, 0.0, 0.0),
        1 => nalgebra::Quaternion::new(c, 0.0, s, 0.0),
        _ => nalgebra::Quaternion::new(c, 0.0, 0.0, s),
    };
    UnitQuaternion::new_unchecked(q)
}

/// The local transform of joint `j` given its channel values (`None`: rest).
pub(crate) fn local(bvh: &Bvh, j: usize, values: Option<&[f64]>) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let jt = &bvh.joints[j];
    let mut t = Vector3::from(jt.offset);
    let mut r = UnitQuaternion::identity();
    if let Some(v) = values {
        let v = &v[jt.first_channel..jt.first_channel + jt.channels.len()];
        for (c, &x) in jt.channels.iter().zip(v) {
            match c {
                Channel::Xposition | Channel::Yposition | Channel::Zposition => t[c.axis()] = x,
                _ => r *= axis_rot(c.axis(), x),
            }
        }
    }
    (t, r)
}

pub(crate) fn eval(bvh: &Bvh, values: Option<&[f64]>, out: &mut JointFrames) {
    eval_joints(bvh, values, out, 0..bvh.joints.len())
}

/// Evaluates only `joints` (ascending, closed under parents); the others keep stale values.
pub(crate) fn eval_joints(bvh: &Bvh, values: Option<&[f64]>, out: &mut JointFrames, joints: impl IntoIterator<Item = usize>) {
    for j in joints {
        let (t, r) = local(bvh, j, values);
        match bvh.joints[j].parent {
            None => {
                out.pos[j] = t;
                out.rot[j] = r;
            }
            Some(p) => {
                let (pp, pr) = (out.pos[p], out.rot[p]);
                out.pos[j] = pp + pr * t;
                out.rot[j] = pr * r;
            }
        }
    }
}
