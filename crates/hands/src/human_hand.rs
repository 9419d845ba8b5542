//! A parametric human hand (bone lengths of an average adult hand times a scale, joint
//! angles → the 21 MANO/MediaPipe keypoints) and seeded pinch-heavy sequences made
//! with it. The retargeter's tests and `bodyhand bench hands` drive the retargeter with
//! these when no recorded clip is given; clips from the motion crate use the same
//! keypoint layout.
//!
//! Local frame of a right hand (the palm-frame convention): x palm normal, y toward the
//! thumb, z wrist → middle finger; a left hand is its mirror image (y → −y).

use crate::kinematics::{add, cross, mat_vec, norm, sub};
use bodyhand_motion::canonical::HandFrame;
use bodyhand_motion::timing::CONTROL_DT;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Joint angles of a human hand (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HumanHandPose {
    /// Thumb: CMC palmar abduction, CMC flexion, MCP flexion, IP flexion.
    pub thumb: [f64; 4],
    /// Index, middle, ring, little: MCP abduction (toward the thumb +), MCP, PIP, DIP flexion.
    pub fingers: [[f64; 4]; 4],
}

impl HumanHandPose {
    /// Fingers straight, thumb relaxed beside the palm.
    pub fn open() -> HumanHandPose {
        HumanHandPose {
            thumb: [0.15, 0.05, 0.1, 0.1],
            fingers: [[0.08, 0.05, 0.05, 0.03], [0.0, 0.05, 0.05, 0.03], [-0.06, 0.05, 0.05, 0.03], [-0.12, 0.05, 0.05, 0.03]],
        }
    }
    /// Fingers curled into the palm, thumb across them.
    pub fn fist() -> HumanHandPose {
        HumanHandPose {
            thumb: [0.9, 0.6, 0.6, 0.5],
            fingers: [[0.0, 1.4, 1.6, 0.9], [0.0, 1.45, 1.6, 0.9], [0.0, 1.5, 1.6, 0.9], [0.0, 1.5, 1.5, 0.9]],
        }
    }
    fn lerp(&self, other: &HumanHandPose, t: f64) -> HumanHandPose {
        let mut p = *self;
        for k in 0..4 {
            p.thumb[k] += t * (other.thumb[k] - self.thumb[k]);
            for f in 0..4 {
                p.fingers[f][k] += t * (other.fingers[f][k] - self.fingers[f][k]);
            }
        }
        p
    }
}

/// Bone geometry of one human hand.
#[derive(Debug, Clone, PartialEq)]
pub struct HumanHandModel {
    pub right: bool,
    pub scale: f64,
    /// Thumb CMC position and the thumb's rest direction (right-hand local frame).
    thumb_base: [f64; 3],
    thumb_dir: [f64; 3],
    thumb_len: [f64; 3],
    /// MCP positions and phalanx lengths (proximal, middle, distal to the tip).
    mcp: [[f64; 3]; 4],
    finger_len: [[f64; 3]; 4],
}

fn rotate(v: [f64; 3], axis: [f64; 3], angle: f64) -> [f64; 3] {
    // Rodrigues on a vector.
    let (s, c) = angle.sin_cos();
    let k = cross(axis, v);
    let d = axis[0] * v[0] + axis[1] * v[1] + axis[2] * v[2];
    [
        v[0] * c + k[0] * s + axis[0] * d * (1.0 - c),
        v[1] * c + k[1] * s + axis[1] * d * (1.0 - c),
        v[2] * c + k[2] * s + axis[2] * d * (1.0 - c),
    ]
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = norm(v);
    [v[0] / n, v[1] / n, v[2] / n]
}

impl HumanHandModel {
    /// An average adult hand (wrist → middle tip ≈ 18.6 cm) times `scale`.
    pub fn adult(right: bool, scale: f64) -> HumanHandModel {
        HumanHandModel {
            right,
            scale,
            thumb_base: [0.012, 0.021, 0.030],
            thumb_dir: unit([0.30, 0.62, 0.72]),
            thumb_len: [0.046, 0.034, 0.029],
            mcp: [[0.0, 0.023, 0.090], [0.0, 0.0, 0.093], [0.0, -0.018, 0.088], [0.0, -0.034, 0.080]],
            finger_len: [[0.040, 0.024, 0.021], [0.044, 0.028, 0.022], [0.041, 0.027, 0.021], [0.033, 0.019, 0.019]],
        }
    }

    /// Mean wrist→tip bone-chain length of this hand (m), the measure β calibrates with.
    pub fn hand_length(&self) -> f64 {
        crate::retargeter::human_hand_length(&self.keypoints_local(&HumanHandPose::open())).unwrap_or(0.0)
    }

    /// The 21 keypoints in the hand's local frame.
    pub fn keypoints_local(&self, pose: &HumanHandPose) -> [[f64; 3]; 21] {
        let s = self.scale;
        let mut kp = [[0.0; 3]; 21];
        // Thumb: palmar abduction turns the thumb toward the palm normal; flexion bends
        // it toward the palm's little-finger side.
        let palmar = unit(cross(self.thumb_dir, [1.0, 0.0, 0.0]));
        let mut dir = rotate(self.thumb_dir, palmar, pose.thumb[0]);
        let flex_axis = unit(cross(dir, [0.4, -1.0, 0.3]));
        let mut p = [self.thumb_base[0] * s, self.thumb_base[1] * s, self.thumb_base[2] * s];
        kp[1] = p;
        for seg in 0..3 {
            dir = rotate(dir, flex_axis, pose.thumb[seg + 1]);
            p = add(p, [dir[0] * self.thumb_len[seg] * s, dir[1] * self.thumb_len[seg] * s, dir[2] * self.thumb_len[seg] * s]);
            kp[2 + seg] = p;
        }
        for f in 0..4 {
            let [abd, mcp, pip, dip] = pose.fingers[f];
            let base = [self.mcp[f][0] * s, self.mcp[f][1] * s, self.mcp[f][2] * s];
            kp[5 + 4 * f] = base;
            // Abduction about the palm normal, then flexion about the finger's own y.
            let dir0 = rotate([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], -abd);
            let flex_axis = unit(cross(dir0, [1.0, 0.0, 0.0]));
            let mut p = base;
            let mut angle = 0.0;
            for (seg, a) in [mcp, pip, dip].into_iter().enumerate() {
                angle += a;
                let d = rotate(dir0, flex_axis, angle);
                let l = self.finger_len[f][seg] * s;
                p = add(p, [d[0] * l, d[1] * l, d[2] * l]);
                kp[6 + 4 * f + seg] = p;
            }
        }
        if !self.right {
            for p in kp.iter_mut() {
                p[1] = -p[1];
            }
        }
        kp
    }

    /// The hand placed in the world: wrist at `pos`, local frame rotated by `rot`
    /// (columns = local axes in the world).
    pub fn frame(&self, pose: &HumanHandPose, pos: [f64; 3], rot: &[[f64; 3]; 3]) -> HandFrame {
        let local = self.keypoints_local(pose);
        let mut keypoints = [[0.0; 3]; 21];
        for (w, l) in keypoints.iter_mut().zip(&local) {
            *w = add(pos, mat_vec(rot, *l));
        }
        HandFrame { keypoints, wrist_quat: mat_to_quat(rot) }
    }

    /// A pose in which the thumb tip touches finger `finger` (1 index .. 4 little) with
    /// the keypoints `gap` metres apart (finger pads are thick; tip keypoints never
    /// meet), found by damped least squares on the thumb angles.
    pub fn pinch(&self, finger: usize, curl: f64, gap: f64) -> HumanHandPose {
        assert!((1..=4).contains(&finger), "pinch finger is 1 (index) ..= 4 (little)");
        let f = finger - 1;
        let mut pose = HumanHandPose::open();
        // The pinching finger curls more the farther it is from the thumb.
        let extra = 0.12 * f as f64;
        pose.fingers[f] = [0.0, 0.55 + extra + 0.2 * curl, 0.55 + extra + 0.2 * curl, 0.35 + 0.1 * curl];
        // Neighbours follow a little, as real hands do.
        for g in 0..4 {
            if g != f {
                let near = (g as f64 - f as f64).abs();
                let follow = (0.5 - 0.15 * near).max(0.0);
                pose.fingers[g][1] += follow * pose.fingers[f][1];
                pose.fingers[g][2] += follow * pose.fingers[f][2];
            }
        }
        pose.thumb = [0.7 + 0.15 * f as f64, 0.35 + 0.1 * f as f64, 0.2, 0.2];
        let tip_index = 8 + 4 * f;
        let kp0 = self.keypoints_local(&pose);
        let towards = unit(sub(kp0[4], kp0[tip_index]));
        let target = add(kp0[tip_index], [towards[0] * gap, towards[1] * gap, towards[2] * gap]);
        for _ in 0..60 {
            let kp = self.keypoints_local(&pose);
            let e = sub(target, kp[4]);
            if norm(e) < 1e-5 {
                break;
            }
            // Finite-difference Jacobian of the thumb tip (3 × 4), then a damped step.
            let mut j = [[0.0; 4]; 3];
            for a in 0..4 {
                let mut p = pose;
                p.thumb[a] += 1e-6;
                let d = sub(self.keypoints_local(&p)[4], kp[4]);
                for r in 0..3 {
                    j[r][a] = d[r] / 1e-6;
                }
            }
            // δ = Jᵀ (J Jᵀ + μ I)⁻¹ e
            let mut a3 = [[0.0; 3]; 3];
            for r in 0..3 {
                for c in 0..3 {
                    a3[r][c] = (0..4).map(|k| j[r][k] * j[c][k]).sum::<f64>() + if r == c { 1e-5 } else { 0.0 };
                }
            }
            let y = solve3(&a3, e);
            for a in 0..4 {
                pose.thumb[a] += (0..3).map(|r| j[r][a] * y[r]).sum::<f64>();
            }
        }
        pose
    }
}

fn solve3(a: &[[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    let mut x = [0.0; 3];
    for (i, xi) in x.iter_mut().enumerate() {
        let mut m = *a;
        for r in 0..3 {
            m[r][i] = b[r];
        }
        *xi = (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
            / det;
    }
    x
}

fn mat_to_quat(r: &[[f64; 3]; 3]) -> [f64; 4] {
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [0.25 * s, (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [(r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [(r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [(r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s]
    };
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

fn rot_from_rotvec(v: [f64; 3]) -> [[f64; 3]; 3] {
    let mut m = [[0.0; 3]; 3];
    for c in 0..3 {
        let mut e = [0.0; 3];
        e[c] = 1.0;
        let n = norm(v);
        let r = if n < 1e-12 { e } else { rotate(e, [v[0] / n, v[1] / n, v[2] / n], n) };
        for k in 0..3 {
            m[k][c] = r[k];
        }
    }
    m
}

/// A seeded, pinch-heavy two-hand sequence at 50 Hz: each hand (its own random size in
/// [0.9, 1.1] of the adult hand) cycles open → pinch with each finger in turn → open,
/// with a fist now and then, while the wrists drift and turn slowly; keypoints carry
/// `noise_m` of Gaussian-free uniform jitter.
#[derive(Debug, Clone)]
pub struct PinchSequence {
    pub seed: u64,
    /// Pinch cycles per hand (each cycle: all four fingers, then a fist).
    pub cycles: usize,
    pub noise_m: f64,
}

impl PinchSequence {
    /// The two hand models the sequence uses (left, right).
    pub fn models(&self) -> [HumanHandModel; 2] {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        [HumanHandModel::adult(false, rng.gen_range(0.9..1.1)), HumanHandModel::adult(true, rng.gen_range(0.9..1.1))]
    }

    /// Frames as canonical `[left, right]` hands.
    pub fn frames(&self) -> Vec<[HandFrame; 2]> {
        let models = self.models();
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0x9e37_79b9_7f4a_7c15);
        // Key poses per hand: open, pinch 1..4 (with a random curl and gap), open, fist.
        let mut keys: [Vec<(HumanHandPose, usize)>; 2] = [Vec::new(), Vec::new()];
        for (h, model) in models.iter().enumerate() {
            for _ in 0..self.cycles {
                for finger in 1..=4 {
                    keys[h].push((HumanHandPose::open(), 12));
                    let pose = model.pinch(finger, rng.gen_range(0.0..1.0), rng.gen_range(0.004..0.011));
                    keys[h].push((pose, 30));
                }
                keys[h].push((HumanHandPose::open(), 12));
                keys[h].push((HumanHandPose::fist(), 20));
            }
            keys[h].push((HumanHandPose::open(), 12));
        }
        let transition = 18;
        let per_hand: Vec<Vec<HumanHandPose>> = keys
            .iter()
            .map(|k| {
                let mut poses = Vec::new();
                for w in 0..k.len() {
                    let (pose, hold) = k[w];
                    poses.extend(std::iter::repeat_n(pose, hold));
                    if let Some((next, _)) = k.get(w + 1) {
                        for t in 1..=transition {
                            let x = t as f64 / (transition + 1) as f64;
                            poses.push(pose.lerp(next, x * x * (3.0 - 2.0 * x)));
                        }
                    }
                }
                poses
            })
            .collect();
        let n = per_hand[0].len().min(per_hand[1].len());
        let phase: [f64; 6] = std::array::from_fn(|_| rng.gen_range(0.0..std::f64::consts::TAU));
        let mut out = Vec::with_capacity(n);
        for t in 0..n {
            let time = t as f64 * CONTROL_DT;
            let mut pair = [HandFrame { keypoints: [[0.0; 3]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] }; 2];
            for h in 0..2 {
                let side = if h == 0 { 1.0 } else { -1.0 };
                // Palm facing inward-down in front of the chest, slowly wobbling.
                let wobble = [
                    0.3 * (0.7 * time + phase[3 * h]).sin(),
                    0.25 * (0.5 * time + phase[3 * h + 1]).sin(),
                    0.35 * (0.4 * time + phase[3 * h + 2]).sin(),
                ];
                let base = rot_from_rotvec([side * 1.2, 0.6, 0.0]);
                let rot = mat_mul3(&rot_from_rotvec(wobble), &base);
                let pos = [0.35 + 0.05 * (0.3 * time).sin(), side * 0.18, 1.1 + 0.04 * (0.45 * time).cos()];
                let mut frame = models[h].frame(&per_hand[h][t], pos, &rot);
                if self.noise_m > 0.0 {
                    for p in frame.keypoints.iter_mut() {
                        for c in p.iter_mut() {
                            *c += rng.gen_range(-self.noise_m..self.noise_m);
                        }
                    }
                }
                pair[h] = frame;
            }
            out.push(pair);
        }
        out
    }
}

fn mat_mul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}
