//! The planning context shared by the regime scripts: the subject, its gait, the body
//! tracks and arm timelines being filled in, the event log, and geometry helpers that
//! turn "hand point P at world point C" into wrist goals.

use super::arms::{ArmGoal, ArmTimeline};
use super::gait::{Gait, GaitParams, Path, VelocityPlan};
use super::hand::{pinch_start, HandGeometry, HandPose};
use super::skeleton::from_axes;
use super::smooth::Track;
use super::subject::SubjectParams;
use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Body-shaping tracks (radians / metres).
#[derive(Debug, Clone)]
pub struct BodyTracks {
    pub shift_forward: Track,
    pub shift_left: Track,
    pub squat: Track,
    pub pelvis_yaw: Track,
    pub lean: Track,
    pub twist: Track,
    pub side_bend: Track,
    pub head_yaw: Track,
    pub head_pitch: Track,
}

impl Default for BodyTracks {
    fn default() -> Self {
        let z = || Track::constant(0.0);
        BodyTracks {
            shift_forward: z(),
            shift_left: z(),
            squat: z(),
            pelvis_yaw: z(),
            lean: z(),
            twist: z(),
            side_bend: z(),
            head_yaw: z(),
            head_pitch: z(),
        }
    }
}

/// A labelled stretch of the clip (what the subject does), for the manifest and tests.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub kind: String,
    /// "left", "right" or "both".
    pub hands: String,
    pub start: f64,
    pub end: f64,
    /// For contacts (pinch, fingertip touch): when the contact is held.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact: Option<[f64; 2]>,
}

pub const SIDES: [f64; 2] = [1.0, -1.0];
pub const SIDE_NAMES: [&str; 2] = ["left", "right"];

pub struct Stage<'a> {
    pub subject: &'a SubjectParams,
    pub hand: HandGeometry,
    /// Solved pinch poses per finger (index 1..4; 0 unused).
    pub pinch: [HandPose; 5],
    pub rng: ChaCha8Rng,
    /// Height relative to the 1.75 m reference.
    pub k: f64,
    pub gait: Gait,
    pub tracks: BodyTracks,
    pub arms: [ArmTimeline; 2],
    pub events: Vec<Event>,
    /// Standing Hips height.
    pub stand_height: f64,
}

/// Gait parameters for a subject (step timing scales with leg length).
pub fn gait_params(s: &SubjectParams, rng: &mut ChaCha8Rng) -> GaitParams {
    let leg = (s.leg_length() / 0.86).sqrt();
    let step_period = 0.53 * leg * rng.gen_range(0.95..1.05);
    GaitParams {
        step_period,
        swing_time: 0.755 * step_period,
        step_width: 2.0 * s.hip_half_width * rng.gen_range(0.75..0.95),
        ankle_height: s.ankle_height,
        max_lift: 0.09 * leg,
        toe_out: rng.gen_range(0.03..0.1),
        sway: 0.022 * leg,
    }
}

/// Leg reach fraction the pelvis keeps for every foot; standing height uses a little less.
pub const LEG_REACH: f64 = 0.985;
const STAND_REACH: f64 = 0.97;

impl<'a> Stage<'a> {
    pub fn new(subject: &'a SubjectParams, mut rng: ChaCha8Rng, duration: f64, velocity: &VelocityPlan, first_foot: usize) -> Stage<'a> {
        let params = gait_params(subject, &mut rng);
        let path = Path::integrate(velocity, duration + 3.0);
        let gait = Gait::plan(path, params, duration, first_foot);
        let hand = HandGeometry::new(subject.hand_scale);
        let mut pinch = [HandPose::relaxed(); 5];
        for (f, p) in pinch.iter_mut().enumerate().skip(1) {
            *p = hand.solve_pinch(&pinch_start(f), f, 0.006).0;
        }
        let lat = subject.hip_half_width - 0.5 * params.step_width;
        let stand_height = subject.ankle_height + ((STAND_REACH * subject.leg_length()).powi(2) - lat * lat).sqrt() + subject.pelvis_drop;
        Stage {
            subject,
            hand,
            pinch,
            rng,
            k: subject.height / 1.75,
            gait,
            tracks: BodyTracks::default(),
            arms: [ArmTimeline::new(ArmGoal::rest(HandPose::relaxed())), ArmTimeline::new(ArmGoal::rest(HandPose::relaxed()))],
            events: Vec::new(),
            stand_height,
        }
    }

    pub fn u(&mut self, lo: f64, hi: f64) -> f64 {
        self.rng.gen_range(lo..hi)
    }

    /// The standing body frame at `t`: floor point under the path, heading yaw.
    pub fn body_frame(&self, t: f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let (p, yaw) = self.gait.path.at(t);
        (Vector3::new(p.x, p.y, 0.0), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw))
    }

    /// Chest joint height when standing upright.
    pub fn chest_height(&self) -> f64 {
        self.stand_height + self.subject.spine.iter().sum::<f64>()
    }

    /// Shoulder joint in the standing body frame.
    pub fn shoulder_body(&self, side: usize) -> Vector3<f64> {
        let s = self.subject;
        Vector3::new(0.0, SIDES[side] * (s.collar_offset[0] + s.clavicle), self.chest_height() + s.collar_offset[1])
    }

    /// Shoulder joint in the chest frame.
    pub fn shoulder_chest(&self, side: usize) -> Vector3<f64> {
        let s = self.subject;
        Vector3::new(0.0, SIDES[side] * (s.collar_offset[0] + s.clavicle), s.collar_offset[1])
    }

    /// Pulls a body-frame wrist goal to within `frac` of the arm's reach.
    pub fn within_reach(&self, side: usize, wrist: Vector3<f64>, frac: f64) -> Vector3<f64> {
        let sh = self.shoulder_body(side);
        let d = wrist - sh;
        let max = frac * self.subject.arm_length();
        if d.norm() > max {
            sh + d * (max / d.norm())
        } else {
            wrist
        }
    }

    /// Body-frame point -> world at time `t`.
    pub fn to_world(&self, t: f64, p: Vector3<f64>) -> Vector3<f64> {
        let (o, r) = self.body_frame(t);
        o + r * p
    }

    pub fn rot_to_world(&self, t: f64, q: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        self.body_frame(t).1 * q
    }

    /// A hand-frame point of the left hand, as the same point of `side`'s hand.
    pub fn hand_point(&self, side: usize, p: Vector3<f64>) -> Vector3<f64> {
        Vector3::new(p.x, SIDES[side] * p.y, p.z)
    }

    /// Keypoints of `side`'s hand in its own frame for a pose.
    pub fn keypoints(&self, side: usize, pose: &HandPose) -> [Vector3<f64>; 21] {
        self.hand.keypoints(pose).0.map(|p| self.hand_point(side, p))
    }

    /// Hand rotation with the fingers along `fingers` and the palm facing `palm`.
    pub fn hand_rot(&self, side: usize, fingers: Vector3<f64>, palm: Vector3<f64>) -> UnitQuaternion<f64> {
        let f = fingers.normalize();
        let n = (palm - f * palm.dot(&f)).normalize();
        let z = -n;
        let y = f * SIDES[side];
        from_axes(y.cross(&z), y, z)
    }

    /// Scales a length given for the 1.75 m reference subject.
    pub fn len(&self, l: f64) -> f64 {
        l * self.k
    }

    /// Palm centre on the palm surface, left-hand frame.
    pub fn palm_point(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.055, -0.022) * self.subject.hand_scale
    }

    /// Point held by a power grasp (axis of the grasped cylinder), left-hand frame.
    pub fn grasp_point(&self) -> Vector3<f64> {
        Vector3::new(0.012, 0.072, -0.042) * self.subject.hand_scale
    }

    /// Synchronises both arms: each holds its goal until the later end (or `t`).
    pub fn sync(&mut self, t: f64) -> f64 {
        let t = t.max(self.arms[0].end()).max(self.arms[1].end());
        self.arms[0].wait_until(t);
        self.arms[1].wait_until(t);
        t
    }

    pub fn event(&mut self, kind: &str, hands: &str, start: f64, end: f64, contact: Option<[f64; 2]>) {
        self.events.push(Event { kind: kind.into(), hands: hands.into(), start, end, contact });
    }
}
