//! The residual policy's actor observation, built from (robot state, reference window,
//! previous merged commands) and the nominal commands of the frame to command — the one
//! builder for training, evaluation and the live loop.
//!
//! Layout ([`actor_layout`]): the tracker's action a^B and the hand command q^H, the
//! action-gate multipliers, the root-local body reference for the current frame and the
//! buffered future (+3, +6, +9: the live buffer supplies nine), the wrist-local hand
//! reference, and proprioception (projected gravity, base angular velocity, joint
//! positions and velocities, previous merged commands). In training, proprioception and
//! reference positions carry seeded corruption ([`Corruption`]).

use crate::config::CorruptionConfig;
use crate::control::state::RobotState;
use crate::control::window::{ReferenceFrame, ReferenceWindow};
use crate::geometry::{heading_inverse, quat_to_mat, v, Mat3};
use bodyhand_coordination::GateMultipliers;
use bodyhand_motion::canonical::FINGERTIPS;
use bodyhand_policy::env::{layout, Segment};
use bodyhand_robot::Robot;
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Future offsets the actor sees (frames at 50 Hz).
pub const ACTOR_FUTURE: [usize; 4] = [0, 3, 6, 9];
/// Values per body-reference frame: two root-local wrist positions (6), two root-local
/// wrist rotations in 6-D (12), root height (1), the reference's gravity direction in its
/// root frame (3), the reference root relative to the robot root in the robot's heading
/// frame (3).
pub const BODY_REFERENCE_PER_FRAME: usize = 25;
/// Fingertips (5) of each hand (2) in its wrist frame, and the five inter-hand fingertip
/// vectors, 3 values each.
pub const HAND_REFERENCE: usize = 3 * (2 * 5 + 5);

/// The actor layout for `nb` body and `nh` hand command joints.
pub fn actor_layout(nb: usize, nh: usize) -> Vec<Segment> {
    let joints = nb + nh;
    layout(&[
        ("a_body", nb),
        ("q_hand", nh),
        ("gate", 2),
        ("body_reference", BODY_REFERENCE_PER_FRAME * ACTOR_FUTURE.len()),
        ("hand_reference", HAND_REFERENCE),
        ("projected_gravity", 3),
        ("base_ang_vel", 3),
        ("joint_pos", joints),
        ("joint_vel", joints),
        ("prev_commands", joints),
    ])
}

pub fn dim(l: &[Segment]) -> usize {
    l.last().map(|s| s.offset + s.len).unwrap_or(0)
}

/// Seeded observation noise (training and evaluation replicas); `None` is clean.
pub struct Corruption<'a> {
    pub rng: &'a mut ChaCha8Rng,
    pub cfg: CorruptionConfig,
}

/// Draws N(0, σ²), or nothing when σ = 0 (so a clean channel leaves the stream alone).
fn draw(noise: &mut Option<Corruption>, sigma: impl Fn(&CorruptionConfig) -> f64) -> f64 {
    match noise {
        Some(c) => {
            let s = sigma(&c.cfg);
            if s == 0.0 {
                return 0.0;
            }
            let n: f64 = c.rng.sample(rand_distr::StandardNormal);
            (s * n) as f32 as f64
        }
        None => 0.0,
    }
}

/// Sequential writer into an observation row.
pub struct ObsWriter<'a> {
    out: &'a mut [f32],
    pub(crate) i: usize,
}

impl<'a> ObsWriter<'a> {
    pub fn new(out: &'a mut [f32]) -> ObsWriter<'a> {
        ObsWriter { out, i: 0 }
    }
    pub fn written(&self) -> usize {
        self.i
    }
    pub fn push(&mut self, x: f64) {
        self.out[self.i] = x as f32;
        self.i += 1;
    }
    pub fn push3(&mut self, x: Vector3<f64>) {
        self.push(x.x);
        self.push(x.y);
        self.push(x.z);
    }
    /// First two columns of a rotation (a continuous 6-D encoding).
    pub fn push_rot6(&mut self, r: &Mat3) {
        for c in 0..2 {
            for k in 0..3 {
                self.push(r[(k, c)]);
            }
        }
    }
}

/// The robot's root position as the observation uses it: measured, or the reference's
/// where the robot does not report it.
fn robot_root(state: &RobotState, frame0: &ReferenceFrame) -> Vector3<f64> {
    if state.base_position_known {
        v(state.root_pos())
    } else {
        v(frame0.root_pos())
    }
}

/// One body-reference frame (`BODY_REFERENCE_PER_FRAME` values).
pub fn write_body_reference(
    w: &mut ObsWriter,
    g: &ReferenceFrame,
    state: &RobotState,
    robot_root: Vector3<f64>,
    noise: &mut Option<Corruption>,
) {
    let g = g.geometry;
    let hinv = heading_inverse(&g.root_rot);
    let sigma = |c: &CorruptionConfig| c.reference_pos_m;
    for h in 0..2 {
        let p = hinv * (v(g.wrist_pos[h]) - v(g.root_pos));
        let n = Vector3::new(draw(noise, sigma), draw(noise, sigma), draw(noise, sigma));
        w.push3(p + n);
    }
    for h in 0..2 {
        w.push_rot6(&(g.root_rot.transpose() * g.wrist_rot[h]));
    }
    w.push(g.root_pos[2] + draw(noise, sigma));
    w.push3(g.root_rot.transpose() * Vector3::new(0.0, 0.0, -1.0));
    let robot_h = heading_inverse(&state.root_rot());
    w.push3(robot_h * (v(g.root_pos) - robot_root));
}

/// What the residual sees of the nominal commands of the frame to command.
pub struct NominalCommands<'a> {
    pub a_body: &'a [f64],
    pub q_hand: &'a [f64],
    pub gate: GateMultipliers,
    /// The previous tick's merged commands (body normalized, then hand rad).
    pub prev_merged: &'a [f64],
}

/// Writes the actor observation ([`actor_layout`]) for commanding `window.frame(0)`.
pub fn write_actor_observation(
    w: &mut ObsWriter,
    robot: &Robot,
    state: &RobotState,
    window: &dyn ReferenceWindow,
    nominal: &NominalCommands,
    noise: &mut Option<Corruption>,
) {
    for x in nominal.a_body {
        w.push(*x);
    }
    for x in nominal.q_hand {
        w.push(*x);
    }
    w.push(nominal.gate.manip);
    w.push(nominal.gate.loco);
    let frame0 = window.frame(0);
    let root = robot_root(state, &frame0);
    for off in ACTOR_FUTURE {
        write_body_reference(w, &window.frame(off), state, root, noise);
    }
    // Hand reference: human fingertips in each human wrist frame, and the inter-hand
    // fingertip vectors in the left wrist frame.
    let hf = frame0.human;
    let wr = [quat_to_mat(hf.hands[0].wrist_quat), quat_to_mat(hf.hands[1].wrist_quat)];
    let sigma = |c: &CorruptionConfig| c.reference_pos_m;
    for h in 0..2 {
        let wrist = v(hf.hands[h].keypoints[0]);
        for f in FINGERTIPS {
            let p = wr[h].transpose() * (v(hf.hands[h].keypoints[f]) - wrist);
            let n = Vector3::new(draw(noise, sigma), draw(noise, sigma), draw(noise, sigma));
            w.push3(p + n);
        }
    }
    for f in FINGERTIPS {
        w.push3(wr[0].transpose() * (v(hf.hands[1].keypoints[f]) - v(hf.hands[0].keypoints[f])));
    }
    // Proprioception.
    let grav = state.projected_gravity();
    for k in 0..3 {
        let n = draw(noise, |c| c.gravity);
        w.push(grav[k] + n);
    }
    let omega = state.base_ang_vel();
    for k in 0..3 {
        let n = draw(noise, |c| c.ang_vel_rad_s);
        w.push(omega[k] + n);
    }
    for j in robot.body_joints.iter().chain(&robot.hand_joints) {
        let n = draw(noise, |c| c.joint_pos_rad);
        w.push(state.qpos[j.qpos_adr] - j.default_pos + n);
    }
    for j in robot.body_joints.iter().chain(&robot.hand_joints) {
        let n = draw(noise, |c| c.joint_vel_rad_s);
        w.push(0.1 * (state.qvel[j.dof_adr] + n));
    }
    for x in nominal.prev_merged {
        w.push(*x);
    }
}
