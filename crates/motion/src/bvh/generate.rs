//! A deterministic test clip: a SOMA-rig skeleton (see assets/rigs/soma.toml) in T-pose,
//! centimetres, Y-up, facing +Z, optionally padded with extra leaf joints to a target
//! joint count, moving every channel smoothly. For round-trip tests and `bench bvh`.

use super::{Bvh, BvhJoint, Channel};
use rand::{Rng, SeedableRng};

const ROT: [Channel; 3] = [Channel::Zrotation, Channel::Xrotation, Channel::Yrotation];
const POS_ROT: [Channel; 6] =
    [Channel::Xposition, Channel::Yposition, Channel::Zposition, Channel::Zrotation, Channel::Xrotation, Channel::Yrotation];

/// The SOMA skeleton (53 joints) plus `Extra<k>` leaves under the hips up to `num_joints`.
pub fn soma_rig(num_joints: usize) -> Vec<BvhJoint> {
    let mut j: Vec<BvhJoint> = Vec::new();
    let add = |j: &mut Vec<BvhJoint>, name: String, parent: Option<usize>, off: [f64; 3], ch: &[Channel]| {
        j.push(BvhJoint::new(name, parent, off, ch.to_vec()));
        j.len() - 1
    };
    let hips = add(&mut j, "Hips".into(), None, [0.0, 95.0, 0.0], &POS_ROT);
    let mut p = hips;
    for (n, off) in [("Spine1", 10.0), ("Spine2", 10.0), ("Chest", 12.0)] {
        p = add(&mut j, n.into(), Some(p), [0.0, off, 0.0], &ROT);
    }
    let chest = p;
    for (n, off) in [("Neck1", 18.0), ("Neck2", 5.0), ("Head", 6.0)] {
        p = add(&mut j, n.into(), Some(p), [0.0, off, 0.0], &ROT);
    }
    j[p].end_site = Some([0.0, 18.0, 0.0]);
    for (side, s) in [("Left", 1.0), ("Right", -1.0)] {
        let mut p = chest;
        for (n, off) in
            [("Shoulder", [5.0, 14.0, 0.0]), ("Arm", [12.0, 0.0, 0.0]), ("ForeArm", [28.0, 0.0, 0.0]), ("Hand", [25.0, 0.0, 0.0])]
        {
            p = add(&mut j, format!("{side}{n}"), Some(p), [s * off[0], off[1], off[2]], &ROT);
        }
        let hand = p;
        for (f, base, z) in [
            ("Thumb", [2.0, -1.0, 3.0], 0.0),
            ("Index", [9.0, 0.0, 2.5], 0.0),
            ("Middle", [9.5, 0.0, 0.5], 0.0),
            ("Ring", [9.0, 0.0, -1.5], 0.0),
            ("Pinky", [8.0, 0.0, -3.5], 0.0),
        ] {
            let mut q = hand;
            for (k, off) in [base, [4.0, 0.0, z], [2.5, 0.0, z]].into_iter().enumerate() {
                q = add(&mut j, format!("{side}Hand{f}{}", k + 1), Some(q), [s * off[0], off[1], off[2]], &ROT);
            }
            j[q].end_site = Some([s * 2.0, 0.0, 0.0]);
        }
    }
    for (side, s) in [("Left", 1.0), ("Right", -1.0)] {
        let mut p = hips;
        for (n, off) in
            [("Leg", [9.0, -5.0, 0.0]), ("Shin", [0.0, -43.0, 0.0]), ("Foot", [0.0, -41.0, 0.0]), ("ToeBase", [0.0, -4.0, 12.0])]
        {
            p = add(&mut j, format!("{side}{n}"), Some(p), [s * off[0], off[1], off[2]], &ROT);
        }
        j[p].end_site = Some([0.0, -2.0, 6.0]);
    }
    let mut k = 0;
    while j.len() < num_joints {
        let off = [(k % 7) as f64 - 3.0, 2.0, ((k * 3) % 5) as f64 - 2.0];
        add(&mut j, format!("Extra{k}"), Some(hips), off, &ROT);
        k += 1;
    }
    j
}

/// `num_frames` frames at `fps` of the padded SOMA rig: the root walks forward at 1 m/s
/// and every rotation channel swings smoothly (amplitude 5-30 degrees, 0.2-1.5 Hz).
pub fn soma_test_clip(num_joints: usize, num_frames: usize, fps: f64, seed: u64) -> Bvh {
    let joints = soma_rig(num_joints);
    let nc: usize = joints.iter().map(|j| j.channels.len()).sum();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let waves: Vec<(f64, f64, f64)> =
        (0..nc).map(|_| (rng.gen_range(5.0..30.0), rng.gen_range(0.2..1.5) * std::f64::consts::TAU, rng.gen_range(0.0..6.3))).collect();
    let mut frames = vec![0.0; nc * num_frames];
    for (f, row) in frames.chunks_exact_mut(nc).enumerate() {
        let t = f as f64 / fps;
        for (c, v) in row.iter_mut().enumerate() {
            let (a, w, ph) = waves[c];
            *v = a * (w * t + ph).sin();
        }
        row[0] = 3.0 * (0.5 * t).sin();
        row[1] = 95.0 + 2.0 * (4.0 * t).sin();
        row[2] = 100.0 * t;
        // Keep the body roughly upright so the rest-pose-derived axes stay meaningful.
        row[3] *= 0.2;
        row[4] *= 0.2;
    }
    Bvh::new(joints, 1.0 / fps, frames).expect("the generated rig is well formed")
}
