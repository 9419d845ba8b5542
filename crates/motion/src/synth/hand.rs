//! The articulated hand: geometry (in the left hand's rest frame: x toward the thumb,
//! y along the fingers, z out of the back of the hand), finger joint angles, their local
//! rotations, hand-frame forward kinematics, and the pinch solver that closes a
//! thumb-fingertip gap exactly.
//!
//! The right hand is the mirror image (y -> -y) of the left: its offsets are mirrored
//! by the skeleton and its local rotations by [`mirror_rotation`].

use nalgebra::{Matrix6, UnitQuaternion, Vector3, Vector6};

/// BVH joint name parts, thumb first.
pub const FINGER_NAMES: [&str; 5] = ["Thumb", "Index", "Middle", "Ring", "Pinky"];

/// Joint angles of one hand (radians). Fingers 1..4: `flex` = [MCP, PIP, DIP], `abd` =
/// MCP spread toward the thumb side. Thumb (0): `flex` = [CMC, MCP, IP] flexion toward
/// the palm, `abd` = CMC opposition (across the palm toward the fingers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandPose {
    pub flex: [[f64; 3]; 5],
    pub abd: [f64; 5],
}

/// Per-joint angle limits: (min, max) for flex[f][k] and abd[f].
const FLEX_LIMITS: [[(f64, f64); 3]; 5] = [
    [(-0.3, 0.9), (-0.2, 1.0), (-0.3, 1.4)],
    [(-0.3, 1.55), (0.0, 1.8), (0.0, 1.3)],
    [(-0.3, 1.55), (0.0, 1.8), (0.0, 1.3)],
    [(-0.3, 1.55), (0.0, 1.8), (0.0, 1.3)],
    [(-0.3, 1.55), (0.0, 1.8), (0.0, 1.3)],
];
const ABD_LIMITS: [(f64, f64); 5] = [(-0.3, 1.3), (-0.35, 0.35), (-0.3, 0.3), (-0.3, 0.3), (-0.35, 0.35)];

impl HandPose {
    pub fn lerp(&self, other: &HandPose, w: f64) -> HandPose {
        let mut out = *self;
        for f in 0..5 {
            for k in 0..3 {
                out.flex[f][k] += (other.flex[f][k] - self.flex[f][k]) * w;
            }
            out.abd[f] += (other.abd[f] - self.abd[f]) * w;
        }
        out
    }

    fn uniform(thumb: [f64; 3], opp: f64, finger: [f64; 3], spread: f64) -> HandPose {
        HandPose { flex: [thumb, finger, finger, finger, finger], abd: [opp, spread, 0.0, -0.5 * spread, -spread] }
    }

    /// Flat open hand, fingers spread a little.
    pub fn open() -> HandPose {
        HandPose::uniform([0.0, 0.05, 0.05], 0.0, [0.05, 0.08, 0.05], 0.12)
    }

    /// The relaxed hand of a standing person.
    pub fn relaxed() -> HandPose {
        HandPose::uniform([0.15, 0.2, 0.25], 0.3, [0.3, 0.45, 0.25], 0.05)
    }

    /// Power grasp around a cylinder of about 3 cm radius.
    pub fn power_grasp() -> HandPose {
        let mut p = HandPose::uniform([0.35, 0.45, 0.55], 0.9, [0.85, 1.05, 0.65], 0.0);
        p.flex[4] = [1.0, 1.15, 0.7];
        p
    }

    /// Closed fist.
    pub fn fist() -> HandPose {
        HandPose::uniform([0.45, 0.6, 0.7], 1.0, [1.45, 1.65, 1.0], 0.0)
    }

    /// Index extended, the others curled, thumb over them.
    pub fn point() -> HandPose {
        let mut p = HandPose::fist();
        p.flex[1] = [0.05, 0.08, 0.05];
        p.abd[1] = 0.05;
        p
    }

    /// Fingers straight and together, for flat-palm contact (clap, box sides).
    pub fn flat() -> HandPose {
        // Thumb lifted into the plane of the palm.
        HandPose::uniform([-0.3, -0.15, -0.2], -0.1, [0.05, 0.05, 0.03], 0.0)
    }

    /// Slightly curved fingers, spread: fingertips ahead of the palm (steepling).
    pub fn cupped() -> HandPose {
        HandPose::uniform([0.2, 0.2, 0.2], 0.35, [0.25, 0.35, 0.25], 0.08)
    }

    pub fn clamp(&mut self) {
        for f in 0..5 {
            for k in 0..3 {
                let (lo, hi) = FLEX_LIMITS[f][k];
                self.flex[f][k] = self.flex[f][k].clamp(lo, hi);
            }
            let (lo, hi) = ABD_LIMITS[f];
            self.abd[f] = self.abd[f].clamp(lo, hi);
        }
    }
}

/// Hand geometry of one subject (left-hand rest frame, metres).
#[derive(Debug, Clone)]
pub struct HandGeometry {
    /// Offsets per finger: base joint from the wrist, then segment k -> k+1, the last to
    /// the tip.
    seg: [[Vector3<f64>; 4]; 5],
    thumb_flex_axis: Vector3<f64>,
}

impl HandGeometry {
    /// Reference hand (wrist to middle fingertip 0.19 m) scaled by `scale`.
    pub fn new(scale: f64) -> HandGeometry {
        // Base joints: thumb CMC, then the MCPs; rest directions splay slightly.
        let bases = [
            Vector3::new(0.022, 0.022, -0.012),
            Vector3::new(0.025, 0.090, 0.000),
            Vector3::new(0.0, 0.094, 0.0),
            Vector3::new(-0.015, 0.088, 0.000),
            Vector3::new(-0.032, 0.080, -0.004),
        ];
        let lengths = [[0.046, 0.034, 0.029], [0.042, 0.025, 0.022], [0.046, 0.028, 0.023], [0.043, 0.027, 0.022], [0.034, 0.020, 0.020]];
        let thumb_dir = Vector3::new(0.65, 0.65, -0.38).normalize();
        let splay = [0.0, 0.06, 0.0, -0.05, -0.10_f64];
        let mut seg = [[Vector3::zeros(); 4]; 5];
        for f in 0..5 {
            let dir = if f == 0 { thumb_dir } else { Vector3::new(splay[f].sin(), splay[f].cos(), 0.0) };
            seg[f][0] = bases[f] * scale;
            for k in 0..3 {
                seg[f][k + 1] = dir * lengths[f][k] * scale;
            }
        }
        let thumb_flex_axis = thumb_dir.cross(&Vector3::new(0.0, 0.0, -1.0)).normalize();
        HandGeometry { seg, thumb_flex_axis }
    }

    /// Offset of finger `f`'s segment `k` (0: base from the wrist, 3: tip End Site).
    pub fn segment_offset(&self, f: usize, k: usize) -> Vector3<f64> {
        self.seg[f][k]
    }

    /// Local rotations of the three joints of finger `f` (left hand).
    pub fn finger_rotations(&self, pose: &HandPose, f: usize) -> [UnitQuaternion<f64>; 3] {
        let fl = pose.flex[f];
        let rot = |ax: &Vector3<f64>, a: f64| UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(*ax), a);
        if f == 0 {
            let a = self.thumb_flex_axis;
            [rot(&Vector3::z(), pose.abd[0]) * rot(&a, fl[0]), rot(&a, fl[1]), rot(&a, fl[2])]
        } else {
            let flex = -Vector3::x();
            [rot(&(-Vector3::z()), pose.abd[f]) * rot(&flex, fl[0]), rot(&flex, fl[1]), rot(&flex, fl[2])]
        }
    }

    /// The 21 keypoints (MANO order) in the left wrist frame, plus the distal segment
    /// rotation of each finger.
    pub fn keypoints(&self, pose: &HandPose) -> ([Vector3<f64>; 21], [UnitQuaternion<f64>; 5]) {
        let mut kp = [Vector3::zeros(); 21];
        let mut distal = [UnitQuaternion::identity(); 5];
        for f in 0..5 {
            let r = self.finger_rotations(pose, f);
            let mut p = self.seg[f][0];
            let mut q = UnitQuaternion::identity();
            kp[1 + 4 * f] = p;
            for k in 0..3 {
                q *= r[k];
                p += q * self.seg[f][k + 1];
                kp[2 + 4 * f + k] = p;
            }
            distal[f] = q;
        }
        (kp, distal)
    }

    /// Solves thumb and finger `f` (1..4) angles so that the thumb tip rests `gap` metres
    /// from the fingertip, on the finger pad's side, staying near `start`. Returns the
    /// pose and the achieved tip distance.
    pub fn solve_pinch(&self, start: &HandPose, f: usize, gap: f64) -> (HandPose, f64) {
        // Unknowns: finger MCP, PIP (DIP follows at 0.7 PIP), thumb opposition, CMC, MCP, IP.
        let pack = |p: &HandPose| Vector6::new(p.flex[f][0], p.flex[f][1], p.abd[0], p.flex[0][0], p.flex[0][1], p.flex[0][2]);
        let unpack = |v: &Vector6<f64>| {
            let mut p = *start;
            p.flex[f] = [v[0], v[1], 0.7 * v[1]];
            p.abd[0] = v[2];
            p.flex[0] = [v[3], v[4], v[5]];
            p.clamp();
            p
        };
        let residual = |p: &HandPose| {
            let (kp, distal) = self.keypoints(p);
            let pad = distal[f] * Vector3::new(0.0, 0.0, -1.0);
            kp[4] - (kp[4 * f + 4] + pad * gap)
        };
        let pref = pack(start);
        let mut v = pref;
        let lambda = 1e-5;
        for _ in 0..200 {
            let p = unpack(&v);
            v = pack(&p);
            let r = residual(&p);
            if r.norm() < 1e-6 {
                break;
            }
            let mut jac = nalgebra::Matrix3x6::zeros();
            for i in 0..6 {
                let mut vp = v;
                vp[i] += 1e-6;
                let rp = residual(&unpack(&vp));
                jac.set_column(i, &((rp - r) / 1e-6));
            }
            let h: Matrix6<f64> = jac.transpose() * jac + Matrix6::identity() * (lambda + 1e-6);
            let g = jac.transpose() * r + (v - pref) * lambda;
            let Some(step) = h.lu().solve(&(-g)) else { break };
            let n = step.norm();
            v += if n > 0.2 { step * (0.2 / n) } else { step };
        }
        let p = unpack(&v);
        let (kp, _) = self.keypoints(&p);
        (p, (kp[4] - kp[4 * f + 4]).norm())
    }
}

/// A left-hand local rotation as the right hand's (reflection y -> -y).
pub fn mirror_rotation(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(q.w, -q.i, q.j, -q.k))
}

/// A starting point for pinches with finger `f`: the finger half curled, the thumb
/// opposed toward it.
pub fn pinch_start(f: usize) -> HandPose {
    let mut p = HandPose::relaxed();
    p.flex[f] = [0.55, 0.65, 0.45];
    p.abd[0] = 0.7 + 0.12 * (f as f64 - 1.0);
    p.flex[0] = [0.35, 0.3, 0.3];
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinches_close_for_index_middle_ring_at_every_hand_size() {
        for scale in [0.85, 1.0, 1.12] {
            let g = HandGeometry::new(scale);
            for f in 1..4 {
                let (p, d) = g.solve_pinch(&pinch_start(f), f, 0.006);
                assert!(d < 0.008, "scale {scale} finger {f}: tip distance {d}");
                let mut q = p;
                q.clamp();
                assert_eq!(p, q, "solution within joint limits");
            }
        }
    }

    #[test]
    fn flexion_curls_toward_the_palm() {
        let g = HandGeometry::new(1.0);
        let (open, _) = g.keypoints(&HandPose::open());
        let (fist, _) = g.keypoints(&HandPose::fist());
        for f in 1..5 {
            assert!(fist[4 * f + 4].z < open[4 * f + 4].z - 0.01, "finger {f} tip moves to the palm side");
            assert!(fist[4 * f + 4].y < open[4 * f + 4].y - 0.05);
        }
        // The thumb tip moves toward the palm side too.
        assert!(fist[4].z < open[4].z);
    }

    #[test]
    fn mirror_is_reflection() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 0.7);
        let m = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0);
        let v = Vector3::new(0.1, 0.2, 0.3);
        let lhs = mirror_rotation(&q) * (m * v);
        let rhs = m * (q * v);
        assert!((lhs - rhs).norm() < 1e-12);
    }
}
