//! Forward kinematics: channel values -> world joint frames, in the file's units and axes.
//! [`Fk`] holds the buffers; evaluating a frame allocates nothing.

use super::{Bvh, Channel};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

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

/// Sine and cosine of an angle in degrees. The reduction to [-45°, 45°] is done in degrees,
/// where multiples of 90 are exact, then Taylor series to x^17 / x^16 (truncation below
/// 1e-17 at π/4): about one ulp from the libm values at a fraction of their cost, and the
/// same on every platform.
#[inline]
pub(crate) fn sin_cos_deg(deg: f64) -> (f64, f64) {
    let q = (deg / 90.0).round();
    let x = (deg - q * 90.0).to_radians();
    let x2 = x * x;
    let s = x
        * (1.0
            + x2 * (-1.0 / 6.0
                + x2 * (1.0 / 120.0
                    + x2 * (-1.0 / 5040.0
                        + x2 * (1.0 / 362_880.0
                            + x2 * (-1.0 / 39_916_800.0
                                + x2 * (1.0 / 6_227_020_800.0
                                    + x2 * (-1.0 / 1_307_674_368_000.0 + x2 * (1.0 / 355_687_428_096_000.0)))))))));
    let c = 1.0
        + x2 * (-0.5
            + x2 * (1.0 / 24.0
                + x2 * (-1.0 / 720.0
                    + x2 * (1.0 / 40_320.0
                        + x2 * (-1.0 / 3_628_800.0
                            + x2 * (1.0 / 479_001_600.0 + x2 * (-1.0 / 87_178_291_200.0 + x2 * (1.0 / 20_922_789_888_000.0))))))));
    match (q as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// `q * (cos(deg/2) + sin(deg/2) e_axis)`: a rotation about one coordinate axis, composed
/// on the right with the two zero components of the axis quaternion left out.
#[inline]
fn mul_axis_rot(q: &Quaternion<f64>, axis: usize, deg: f64) -> Quaternion<f64> {
    let (s, c) = sin_cos_deg(0.5 * deg);
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    // q * e_axis for the unit vectors i, j, k.
    let (ew, ex, ey, ez) = match axis {
        0 => (-x, w, z, -y),
        1 => (-y, -z, w, x),
        _ => (-z, y, -x, w),
    };
    Quaternion::new(c * w + s * ew, c * x + s * ex, c * y + s * ey, c * z + s * ez)
}

/// The local transform of joint `j` given its channel values (`None`: rest).
pub(crate) fn local(bvh: &Bvh, j: usize, values: Option<&[f64]>) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let jt = &bvh.joints[j];
    let mut t = Vector3::from(jt.offset);
    let mut r = Quaternion::identity();
    if let Some(v) = values {
        let v = &v[jt.first_channel..jt.first_channel + jt.channels.len()];
        for (c, &x) in jt.channels.iter().zip(v) {
            match c {
                Channel::Xposition | Channel::Yposition | Channel::Zposition => t[c.axis()] = x,
                _ => r = mul_axis_rot(&r, c.axis(), x),
            }
        }
    }
    (t, UnitQuaternion::new_unchecked(r))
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

#[cfg(test)]
mod tests {
    use super::sin_cos_deg;

    #[test]
    fn sin_cos_deg_matches_libm_over_many_turns() {
        let mut worst = 0.0f64;
        for k in -200_000..=200_000 {
            let deg = k as f64 * 0.0137 + 0.001 * (k % 7) as f64;
            let (s, c) = sin_cos_deg(deg);
            let (ls, lc) = deg.to_radians().sin_cos();
            worst = worst.max((s - ls).abs()).max((c - lc).abs());
        }
        assert!(worst < 1e-14, "worst error {worst:e}");
        for (deg, s, c) in [(0.0, 0.0, 1.0), (90.0, 1.0, 0.0), (180.0, 0.0, -1.0), (-90.0, -1.0, 0.0), (270.0, -1.0, 0.0)] {
            let (gs, gc) = sin_cos_deg(deg);
            assert!((gs - s).abs() < 1e-16 && (gc - c).abs() < 1e-16, "{deg}: {gs} {gc}");
        }
    }
}
