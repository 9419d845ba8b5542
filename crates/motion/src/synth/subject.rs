//! The parametric human: standing height and per-subject limb proportions, drawn from a
//! seed, and the SOMA/BONES-SEED-style skeleton they give.
//!
//! Proportions start from a 1.75 m reference built on Winter's anthropometric segment
//! ratios (hip joint 0.53 H, knee 0.285 H, shoulder 0.82 H, upper arm 0.18 H, forearm
//! 0.146 H, hand 0.108 H, foot 0.152 H); each subject scales groups of segments (legs,
//! torso, arms, shoulder and hip width, head and neck, hands, feet) by independent
//! factors, then the whole body is scaled so that the standing height (floor to head
//! top) is exactly the drawn height.

use super::skeleton::{Skeleton, SkeletonBuilder};
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

pub const MIN_HEIGHT: f64 = 1.50;
pub const MAX_HEIGHT: f64 = 1.95;

/// Everything that defines one synthetic subject (lengths in metres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubjectParams {
    /// Standing height, floor to head top.
    pub height: f64,
    pub ankle_height: f64,
    pub shin: f64,
    pub thigh: f64,
    /// Hips (pelvis) joint above the hip joints.
    pub pelvis_drop: f64,
    /// Half the distance between the hip joints.
    pub hip_half_width: f64,
    /// Hips -> Spine1 -> Spine2 -> Chest.
    pub spine: [f64; 3],
    /// Chest -> Neck1 -> Neck2 -> Head -> head top.
    pub neck_head: [f64; 4],
    /// Sternoclavicular joint: lateral and vertical offset from the Chest joint.
    pub collar_offset: [f64; 2],
    /// Collar -> shoulder joint (lateral).
    pub clavicle: f64,
    pub upper_arm: f64,
    pub forearm: f64,
    /// Hand size relative to the 1.75 m reference hand (wrist to middle tip 0.19 m).
    pub hand_scale: f64,
    /// Ankle -> toe base (forward), toe base -> toe tip, heel behind the ankle.
    pub foot: [f64; 3],
}

/// Reference subject, 1.75 m.
fn reference() -> SubjectParams {
    SubjectParams {
        height: 1.75,
        ankle_height: 0.072,
        shin: 0.430,
        thigh: 0.430,
        pelvis_drop: 0.062,
        hip_half_width: 0.088,
        spine: [0.100, 0.118, 0.118],
        neck_head: [0.150, 0.058, 0.072, 0.140],
        collar_offset: [0.025, 0.105],
        clavicle: 0.140,
        upper_arm: 0.305,
        forearm: 0.255,
        hand_scale: 1.0,
        foot: [0.140, 0.060, 0.060],
    }
}

impl SubjectParams {
    /// Draws a subject: height uniform in [1.50, 1.95] m, proportions varied (about 4%
    /// per group, clipped at 2.5 sigma).
    pub fn sample(rng: &mut ChaCha8Rng) -> SubjectParams {
        let height = rng.gen_range(MIN_HEIGHT..=MAX_HEIGHT);
        let n: Normal<f64> = Normal::new(0.0, 1.0).expect("unit normal");
        let mut f = |sigma: f64| 1.0 + sigma * n.sample(rng).clamp(-2.5, 2.5);
        let (leg, leg_split, torso, arm, arm_split, shoulder, hip, head, hand, foot) =
            (f(0.035), f(0.02), f(0.035), f(0.04), f(0.025), f(0.05), f(0.06), f(0.03), f(0.05), f(0.04));
        let r = reference();
        let mut p = SubjectParams {
            height,
            ankle_height: r.ankle_height * foot,
            shin: r.shin * leg / leg_split,
            thigh: r.thigh * leg * leg_split,
            pelvis_drop: r.pelvis_drop * torso,
            hip_half_width: r.hip_half_width * hip,
            spine: r.spine.map(|s| s * torso),
            neck_head: r.neck_head.map(|s| s * head),
            collar_offset: [r.collar_offset[0] * shoulder, r.collar_offset[1] * torso],
            clavicle: r.clavicle * shoulder,
            upper_arm: r.upper_arm * arm * arm_split,
            forearm: r.forearm * arm / arm_split,
            hand_scale: hand,
            foot: r.foot.map(|s| s * foot),
        };
        let k = height / p.standing_height();
        p.scale_lengths(k);
        p.height = height;
        p
    }

    /// Floor to head top in the rest pose.
    pub fn standing_height(&self) -> f64 {
        self.ankle_height + self.shin + self.thigh + self.pelvis_drop + self.spine.iter().sum::<f64>() + self.neck_head.iter().sum::<f64>()
    }

    fn scale_lengths(&mut self, k: f64) {
        self.ankle_height *= k;
        self.shin *= k;
        self.thigh *= k;
        self.pelvis_drop *= k;
        self.hip_half_width *= k;
        self.spine.iter_mut().for_each(|s| *s *= k);
        self.neck_head.iter_mut().for_each(|s| *s *= k);
        self.collar_offset.iter_mut().for_each(|s| *s *= k);
        self.clavicle *= k;
        self.upper_arm *= k;
        self.forearm *= k;
        self.hand_scale *= k;
        self.foot.iter_mut().for_each(|s| *s *= k);
    }

    pub fn leg_length(&self) -> f64 {
        self.thigh + self.shin
    }

    pub fn arm_length(&self) -> f64 {
        self.upper_arm + self.forearm
    }

    /// Hips joint height when standing straight in the rest pose.
    pub fn rest_pelvis_height(&self) -> f64 {
        self.ankle_height + self.shin + self.thigh + self.pelvis_drop
    }

    /// Builds the skeleton (rest pose: T-pose facing +X, palms down, thumbs forward,
    /// feet flat on z = 0, Hips at the origin horizontally).
    pub fn skeleton(&self) -> Skeleton {
        let mut b = SkeletonBuilder::new();
        let hips = b.joint("Hips", None, Vector3::zeros());
        let s1 = b.joint("Spine1", Some(hips), Vector3::new(0.0, 0.0, self.spine[0]));
        let s2 = b.joint("Spine2", Some(s1), Vector3::new(0.0, 0.0, self.spine[1]));
        let chest = b.joint("Chest", Some(s2), Vector3::new(0.0, 0.0, self.spine[2]));
        let n1 = b.joint("Neck1", Some(chest), Vector3::new(0.0, 0.0, self.neck_head[0]));
        let n2 = b.joint("Neck2", Some(n1), Vector3::new(0.0, 0.0, self.neck_head[1]));
        let head = b.joint("Head", Some(n2), Vector3::new(0.0, 0.0, self.neck_head[2]));
        b.end_site(head, Vector3::new(0.0, 0.0, self.neck_head[3]));
        let hand = super::hand::HandGeometry::new(self.hand_scale);
        for (side, s) in [("Left", 1.0), ("Right", -1.0)] {
            let collar =
                b.joint(&format!("{side}Shoulder"), Some(chest), Vector3::new(0.0, s * self.collar_offset[0], self.collar_offset[1]));
            let arm = b.joint(&format!("{side}Arm"), Some(collar), Vector3::new(0.0, s * self.clavicle, 0.0));
            let fore = b.joint(&format!("{side}ForeArm"), Some(arm), Vector3::new(0.0, s * self.upper_arm, 0.0));
            let wrist = b.joint(&format!("{side}Hand"), Some(fore), Vector3::new(0.0, s * self.forearm, 0.0));
            for (f, fname) in super::hand::FINGER_NAMES.iter().enumerate() {
                let mut parent = wrist;
                for k in 0..3 {
                    let off = mirror_y(hand.segment_offset(f, k), s);
                    parent = b.joint(&format!("{side}Hand{fname}{}", k + 1), Some(parent), off);
                }
                b.end_site(parent, mirror_y(hand.segment_offset(f, 3), s));
            }
        }
        for (side, s) in [("Left", 1.0), ("Right", -1.0)] {
            let hip = b.joint(&format!("{side}Leg"), Some(hips), Vector3::new(0.0, s * self.hip_half_width, -self.pelvis_drop));
            let knee = b.joint(&format!("{side}Shin"), Some(hip), Vector3::new(0.0, 0.0, -self.thigh));
            let ankle = b.joint(&format!("{side}Foot"), Some(knee), Vector3::new(0.0, 0.0, -self.shin));
            let toe_h = self.toe_height();
            let toe = b.joint(&format!("{side}ToeBase"), Some(ankle), Vector3::new(self.foot[0], 0.0, toe_h - self.ankle_height));
            b.end_site(toe, Vector3::new(self.foot[1], 0.0, 0.0));
        }
        b.build(self.rest_pelvis_height())
    }

    /// Height of the toe-base (ball of the foot) joint above the sole.
    pub fn toe_height(&self) -> f64 {
        0.35 * self.ankle_height
    }
}

fn mirror_y(v: Vector3<f64>, s: f64) -> Vector3<f64> {
    Vector3::new(v.x, s * v.y, v.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn heights_are_exact_and_span_the_range() {
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for seed in 0..200 {
            let p = SubjectParams::sample(&mut ChaCha8Rng::seed_from_u64(seed));
            assert!((p.standing_height() - p.height).abs() < 1e-12);
            assert!((MIN_HEIGHT..=MAX_HEIGHT).contains(&p.height));
            lo = lo.min(p.height);
            hi = hi.max(p.height);
            // Proportions vary, but stay human: legs ~ 0.47-0.53 H, arms ~ 0.29-0.36 H.
            assert!((0.44..0.56).contains(&(p.leg_length() / p.height)), "{p:?}");
            assert!((0.27..0.38).contains(&(p.arm_length() / p.height)), "{p:?}");
        }
        assert!(lo < 1.53 && hi > 1.92, "heights {lo}..{hi}");
    }
}
