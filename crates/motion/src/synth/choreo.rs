//! The five regimes as scripts over a [`Stage`]: each picks a velocity plan (walking or
//! standing), then fills the arm timelines and body tracks with events drawn from the
//! regime's repertoire. Contacts (pinches, fingertip touches) are constructed exactly:
//! the wrist goals are derived from the contact point and the solved finger pose.

use super::arms::{ArmGoal, FingerGoal, Oscillation};
use super::gait::VelocityPlan;
use super::hand::HandPose;
use super::smooth::Track;
use super::stage::{Stage, SIDES, SIDE_NAMES};
use super::Regime;
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};

const UP: Vector3<f64> = Vector3::new(0.0, 0.0, 1.0);

fn rest_goal() -> ArmGoal {
    ArmGoal::rest(HandPose::relaxed())
}

/// Velocity plan for a standing clip.
pub fn standing() -> VelocityPlan {
    VelocityPlan { forward: Track::constant(0.0), left: Track::constant(0.0), turn: Track::constant(0.0) }
}

/// A random walking programme over `[t0, t1]` (standing before and after).
pub fn walking(rng: &mut impl Rng, k: f64, t0: f64, t1: f64, varied: bool) -> VelocityPlan {
    let mut v = standing();
    let speed_scale = k.sqrt();
    let mut t = t0;
    let ramp = 0.7;
    while t < t1 - 1.5 {
        let seg = rng.gen_range(2.0..3.5f64).min(t1 - t - ramp);
        let kind = if varied { rng.gen_range(0..5) } else { rng.gen_range(0..2) };
        let (f, l, w) = match kind {
            0 => (rng.gen_range(0.75..1.05) * speed_scale, 0.0, 0.0),
            1 => (rng.gen_range(0.7..1.0) * speed_scale, 0.0, rng.gen_range(0.25..0.55) * if rng.gen_bool(0.5) { 1.0 } else { -1.0 }),
            2 => (0.0, 0.0, rng.gen_range(0.45..0.7) * if rng.gen_bool(0.5) { 1.0 } else { -1.0 }),
            3 => (0.0, rng.gen_range(0.10..0.16) * k * if rng.gen_bool(0.5) { 1.0 } else { -1.0 }, 0.0),
            _ => (0.0, 0.0, 0.0),
        };
        v.forward.ease_to(t, ramp, f);
        v.left.ease_to(t, ramp, l);
        v.turn.ease_to(t, ramp, w);
        t += seg.max(ramp);
    }
    v.forward.ease_to(t, ramp, 0.0);
    v.left.ease_to(t, ramp, 0.0);
    v.turn.ease_to(t, ramp, 0.0);
    v
}

impl Stage<'_> {
    /// Lean and look toward a task from `t` for `dur`, back afterwards.
    fn attend(&mut self, t: f64, dur: f64, lean: f64, pitch: f64) {
        self.tracks.lean.ease_to(t, 0.7, lean);
        self.tracks.head_pitch.ease_to(t, 0.7, pitch);
        self.tracks.lean.ease_to(t + dur - 0.7, 0.7, 0.0);
        self.tracks.head_pitch.ease_to(t + dur - 0.7, 0.7, 0.0);
    }

    fn table_point(&mut self, side: usize) -> Vector3<f64> {
        let s = SIDES[side];
        let h = self.subject.height;
        Vector3::new(self.k * self.u(0.30, 0.42), s * (self.k * self.u(0.05, 0.25)), h * self.u(0.50, 0.58))
    }

    /// One hand reaches an object on a table, grasps it, lifts, moves and places it.
    pub fn reach_grasp(&mut self, side: usize, t0: f64) -> f64 {
        let s = SIDES[side];
        let start = self.arms[side].end().max(t0);
        self.arms[side].wait_until(start);
        let inward = self.u(0.1, 0.5);
        let fingers = Vector3::new(inward.cos(), -s * inward.sin(), 0.0);
        let palm = UP.cross(&fingers) * -s;
        let r_b = self.hand_rot(side, fingers, palm);
        let gp = self.hand_point(side, self.grasp_point());
        let obj = self.table_point(side);
        let wrist_b = self.within_reach(side, obj - r_b * gp, 0.86);
        let (fw, rw) = (|st: &Stage, p: Vector3<f64>| st.to_world(start, p), self.rot_to_world(start, r_b));
        let pre = fw(self, wrist_b - fingers * 0.08 + UP * 0.03);
        let at = fw(self, wrist_b);
        let lift = self.k * self.u(0.08, 0.15);
        let carry = Vector3::new(0.0, -s * (self.k * self.u(0.05, 0.15)), lift);
        let up = fw(self, wrist_b + carry);
        let place = fw(self, wrist_b + Vector3::new(0.0, carry.y, 0.0));
        let lifted = fw(self, wrist_b + UP * lift);
        let back = fw(self, wrist_b + Vector3::new(0.0, carry.y, 0.0) - fingers * 0.08 + UP * 0.03);
        let a = &mut self.arms[side];
        a.go(1.0, 0.15, ArmGoal::world(pre, rw, HandPose::open()));
        a.go(0.45, 0.05, ArmGoal::world(at, rw, HandPose::open()));
        a.go(0.35, 0.2, ArmGoal::world(at, rw, HandPose::power_grasp()));
        a.go(0.6, 0.2, ArmGoal::world(lifted, rw, HandPose::power_grasp()));
        let a = &mut self.arms[side];
        a.go(0.7, 0.2, ArmGoal::world(up, rw, HandPose::power_grasp()));
        a.go(0.6, 0.1, ArmGoal::world(place, rw, HandPose::power_grasp()));
        a.go(0.3, 0.05, ArmGoal::world(place, rw, HandPose::open()));
        a.go(0.4, 0.0, ArmGoal::world(back, rw, HandPose::open()));
        let end = a.go(0.9, 0.0, rest_goal());
        let lean = self.u(0.05, 0.18);
        self.attend(start, end - start, lean, -0.35);
        self.event("reach-grasp", SIDE_NAMES[side], start, end, None);
        end
    }

    /// Thumb-finger pinch of a small object on a table: pick, lift, place, release.
    pub fn pinch_pick(&mut self, side: usize, finger: usize, t0: f64) -> f64 {
        let s = SIDES[side];
        let start = self.arms[side].end().max(t0);
        self.arms[side].wait_until(start);
        let (pitch, inward) = (self.u(0.4, 0.8), self.u(0.0, 0.4));
        let fingers = Vector3::new(pitch.cos() * inward.cos(), -s * pitch.cos() * inward.sin(), -pitch.sin());
        let r_b = self.hand_rot(side, fingers, -UP);
        let pinch = self.pinch[finger];
        let kp = self.keypoints(side, &pinch);
        let grip = (kp[4] + kp[4 * finger + 4]) * 0.5;
        let obj = self.table_point(side);
        let wrist_b = self.within_reach(side, obj - r_b * grip, 0.86);
        let rw = self.rot_to_world(start, r_b);
        let pre_pose = pinch.lerp(&HandPose::open(), 0.55);
        let lift = self.k * self.u(0.06, 0.14);
        let p = |st: &Stage, v: Vector3<f64>| st.to_world(start, wrist_b + v);
        let (above, at, up) = (p(self, UP * 0.07), p(self, Vector3::zeros()), p(self, UP * lift));
        let turned = rw * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), s * self.u(-0.4, 0.4));
        let a = &mut self.arms[side];
        a.go(1.0, 0.1, ArmGoal::world(above, rw, pre_pose));
        a.go(0.45, 0.05, ArmGoal::world(at, rw, pre_pose));
        let closed = a.go(0.35, 0.25, ArmGoal::world(at, rw, pinch));
        a.go(0.6, 0.3, ArmGoal::world(up, turned, pinch));
        let placed = a.go(0.6, 0.1, ArmGoal::world(at, rw, pinch));
        a.go(0.3, 0.05, ArmGoal::world(at, rw, pre_pose));
        a.go(0.4, 0.0, ArmGoal::world(above, rw, HandPose::open()));
        let end = a.go(0.9, 0.0, rest_goal());
        let lean = self.u(0.04, 0.14);
        self.attend(start, end - start, lean, -0.4);
        self.event(
            &format!("pinch-{}", ["", "index", "middle", "ring", "little"][finger]),
            SIDE_NAMES[side],
            start,
            end,
            Some([closed - 0.25, placed]),
        );
        end
    }

    /// Pinch-release cycles in front of the chest (no object).
    pub fn air_pinch(&mut self, side: usize, finger: usize, t0: f64) -> f64 {
        let s = SIDES[side];
        let start = self.arms[side].end().max(t0);
        self.arms[side].wait_until(start);
        let sh = self.shoulder_chest(side);
        let pos = sh + Vector3::new(self.len(0.33), -s * self.len(0.12), -self.len(0.22));
        let rot = self.hand_rot(side, Vector3::new(1.0, -0.3 * s, 0.4), Vector3::new(0.0, -s, -0.5));
        let pinch = self.pinch[finger];
        let open = pinch.lerp(&HandPose::open(), 0.6);
        let a = &mut self.arms[side];
        a.go(0.9, 0.1, ArmGoal::chest(pos, rot, open));
        let n = self.rng.gen_range(2..4);
        let mut first = None;
        let mut last = 0.0;
        for _ in 0..n {
            let a = &mut self.arms[side];
            let c = a.go(0.3, 0.25, ArmGoal::chest(pos, rot, pinch));
            first.get_or_insert(c - 0.25);
            last = c;
            a.go(0.3, 0.1, ArmGoal::chest(pos, rot, open));
        }
        let end = self.arms[side].go(0.9, 0.0, rest_goal());
        self.tracks.head_pitch.ease_to(start, 0.6, -0.3);
        self.tracks.head_pitch.ease_to(end - 0.6, 0.6, 0.0);
        self.event(
            &format!("air-pinch-{}", ["", "index", "middle", "ring", "little"][finger]),
            SIDE_NAMES[side],
            start,
            end,
            first.map(|f| [f, last]),
        );
        end
    }

    /// Both hands hold a box by its sides, lift it, move it and put it down.
    pub fn box_carry(&mut self, t0: f64) -> f64 {
        let start = self.sync(t0);
        let h = self.subject.height;
        let half = self.k * self.u(0.12, 0.18);
        let center = Vector3::new(self.k * self.u(0.34, 0.42), 0.0, h * self.u(0.5, 0.57));
        let lift = self.k * self.u(0.1, 0.2);
        let shift = Vector3::new(self.k * self.u(-0.03, 0.06), self.k * self.u(-0.12, 0.12), lift);
        let mut keys = Vec::new();
        for side in 0..2 {
            let s = SIDES[side];
            let r_b = self.hand_rot(side, Vector3::new(1.0, 0.0, -0.15), Vector3::new(0.0, -s, 0.0));
            let pp = self.hand_point(side, self.palm_point());
            let wrist = self.within_reach(side, center + Vector3::new(0.0, s * half, 0.0) - r_b * pp, 0.88);
            let out = Vector3::new(0.0, s * 0.08, 0.02);
            let w = |st: &Stage, v: Vector3<f64>| st.to_world(start, wrist + v);
            keys.push((
                w(self, out),
                w(self, Vector3::zeros()),
                w(self, shift),
                w(self, Vector3::new(shift.x, shift.y, 0.0)),
                w(self, Vector3::new(shift.x, shift.y, 0.0) + out),
                self.rot_to_world(start, r_b),
            ));
        }
        let mut end = start;
        for (side, (pre, at, up, down, away, r)) in keys.into_iter().enumerate() {
            let a = &mut self.arms[side];
            a.go(1.0, 0.1, ArmGoal::world(pre, r, HandPose::open()));
            a.go(0.45, 0.1, ArmGoal::world(at, r, HandPose::flat()));
            a.go(0.8, 0.3, ArmGoal::world(up, r, HandPose::flat()));
            a.go(0.8, 0.1, ArmGoal::world(down, r, HandPose::flat()));
            a.go(0.45, 0.0, ArmGoal::world(away, r, HandPose::open()));
            end = a.go(0.9, 0.0, rest_goal());
        }
        let lean = self.u(0.06, 0.16);
        self.attend(start, end - start, lean, -0.35);
        self.event("box-carry", "both", start, end, None);
        end
    }

    /// Open-close finger cycles with the hand held in front.
    pub fn finger_curls(&mut self, side: usize, t0: f64) -> f64 {
        let s = SIDES[side];
        let start = self.arms[side].end().max(t0);
        self.arms[side].wait_until(start);
        let pos = self.shoulder_chest(side) + Vector3::new(self.len(0.3), -s * self.len(0.08), -self.len(0.25));
        let palm_up = self.rng.gen_bool(0.5);
        let rot = self.hand_rot(side, Vector3::new(1.0, 0.0, 0.2), if palm_up { UP } else { Vector3::new(0.0, -s, 0.0) });
        let freq = self.u(0.7, 1.3);
        let dur = self.u(1.8, 3.0);
        let curls = FingerGoal::cycle(HandPose::open(), HandPose::fist(), freq, 0.0);
        let a = &mut self.arms[side];
        a.go(0.9, 0.0, ArmGoal::chest(pos, rot, HandPose::open()));
        a.go(0.3, dur, ArmGoal::chest(pos, rot, HandPose::open()).with_fingers(curls));
        let end = a.go(0.9, 0.0, rest_goal());
        self.event("finger-curls", SIDE_NAMES[side], start, end, None);
        end
    }

    /// A contact point in front of the chest, body frame.
    fn midline_point(&mut self) -> Vector3<f64> {
        Vector3::new(self.k * self.u(0.30, 0.38), 0.0, self.chest_height() - (self.k * self.u(0.02, 0.12)))
    }

    /// Palms together: wrist goals with the palm surfaces `gap` apart at `c`, pushed
    /// apart further if a finger bone would come within 7 mm of the midline (a finger
    /// is about 1.5 cm thick).
    fn palms_together(&self, c: Vector3<f64>, elev: f64, gap: f64) -> [(Vector3<f64>, UnitQuaternion<f64>); 2] {
        [0, 1].map(|side| {
            let s = SIDES[side];
            let r = self.hand_rot(side, Vector3::new(elev.cos(), 0.0, elev.sin()), Vector3::new(0.0, -s, 0.0));
            let palm = s * (r * self.hand_point(side, self.palm_point())).y;
            let bones = self.keypoints(side, &HandPose::flat()).iter().map(|k| s * (r * k).y).fold(f64::MAX, f64::min);
            let lateral = (0.5 * gap - palm).max(0.007 - bones);
            let pp = r * self.hand_point(side, self.palm_point());
            (c + Vector3::new(-pp.x, s * lateral, -pp.z), r)
        })
    }

    /// Claps: palms meet and part a few times.
    pub fn clap(&mut self, t0: f64) -> f64 {
        let start = self.sync(t0);
        let c = self.midline_point();
        let elev = self.u(0.3, 0.8);
        let together = self.palms_together(c, elev, 0.004);
        let spread = self.k * self.u(0.2, 0.3);
        let apart = self.palms_together(c, elev, spread);
        let n = self.rng.gen_range(3..6);
        let period = self.u(0.42, 0.6);
        let mut end = start;
        for side in 0..2 {
            let w = |st: &Stage, (p, r): (Vector3<f64>, UnitQuaternion<f64>)| (st.to_world(start, p), st.rot_to_world(start, r));
            let (pa, ra) = w(self, apart[side]);
            let (pt, rt) = w(self, together[side]);
            let a = &mut self.arms[side];
            a.go(1.0, 0.05, ArmGoal::world(pa, ra, HandPose::flat()));
            for _ in 0..n {
                a.go(0.5 * period - 0.02, 0.02, ArmGoal::world(pt, rt, HandPose::flat()));
                a.go(0.5 * period - 0.02, 0.02, ArmGoal::world(pa, ra, HandPose::flat()));
            }
            end = a.go(0.9, 0.0, ArmGoal::rest(HandPose::relaxed()));
        }
        self.tracks.head_pitch.ease_to(start, 0.6, -0.2);
        self.tracks.head_pitch.ease_to(end - 0.6, 0.6, 0.0);
        self.event("clap", "both", start, end, None);
        end
    }

    /// Palms pressed together, held, moving together.
    pub fn hands_together(&mut self, t0: f64) -> f64 {
        let start = self.sync(t0);
        let c = self.midline_point();
        let elev = self.u(0.6, 1.2);
        let together = self.palms_together(c, elev, 0.004);
        let apart = self.palms_together(c, elev, 0.12);
        let wob =
            Oscillation { amplitude: Vector3::new(self.len(0.02), self.len(0.015), self.len(0.02)), freq: self.u(0.3, 0.6), phase: 0.0 };
        let hold = self.u(1.0, 2.0);
        let mut end = start;
        for side in 0..2 {
            let (pa, ra) = (self.to_world(start, apart[side].0), self.rot_to_world(start, apart[side].1));
            let (pt, rt) = (self.to_world(start, together[side].0), self.rot_to_world(start, together[side].1));
            let a = &mut self.arms[side];
            a.go(1.0, 0.0, ArmGoal::world(pa, ra, HandPose::flat()));
            a.go(0.4, 0.0, ArmGoal::world(pt, rt, HandPose::flat()));
            a.go(0.3, hold, ArmGoal::world(pt, rt, HandPose::flat()).with_wobble(wob));
            a.go(0.4, 0.0, ArmGoal::world(pa, ra, HandPose::flat()));
            end = a.go(0.9, 0.0, ArmGoal::rest(HandPose::relaxed()));
        }
        self.event("hands-together", "both", start, end, None);
        end
    }

    /// Fingertips of the two hands touching (steepled hands), held while the hands move
    /// together; the innermost fingertip pair is `gap` apart.
    pub fn fingertip_touch(&mut self, t0: f64) -> f64 {
        let start = self.sync(t0);
        let c = self.midline_point();
        let elev = self.u(0.4, 1.0);
        let pose = HandPose::cupped();
        let gap = 0.005;
        let mut goals = [(Vector3::zeros(), UnitQuaternion::identity()); 2];
        for (side, g) in goals.iter_mut().enumerate() {
            let s = SIDES[side];
            let r = self.hand_rot(side, Vector3::new(elev.cos(), 0.0, elev.sin()), Vector3::new(0.0, -s, 0.0));
            let kp = self.keypoints(side, &pose);
            let tips: Vec<Vector3<f64>> = [4, 8, 12, 16, 20].iter().map(|&i| r * kp[i]).collect();
            // Most medial tip (smallest s*y) touches the midline plane.
            let inner = tips.iter().map(|v| s * v.y).fold(f64::MAX, f64::min);
            let idx = tips[1];
            *g = (c - Vector3::new(idx.x, s * inner, idx.z) + Vector3::new(0.0, s * 0.5 * gap, 0.0), r);
        }
        let wob =
            Oscillation { amplitude: Vector3::new(self.len(0.03), self.len(0.02), self.len(0.03)), freq: self.u(0.25, 0.5), phase: 0.0 };
        let hold = self.u(1.0, 2.0);
        let mut touch = [0.0; 2];
        let mut end = start;
        for (side, g) in goals.iter().enumerate() {
            let s = SIDES[side];
            let r = self.rot_to_world(start, g.1);
            let p = self.to_world(start, g.0);
            let away = self.to_world(start, g.0 + Vector3::new(0.0, s * 0.06, 0.0));
            let a = &mut self.arms[side];
            a.go(1.0, 0.0, ArmGoal::world(away, r, pose));
            let t_on = a.go(0.45, 0.0, ArmGoal::world(p, r, pose));
            let t_off = a.go(0.3, hold, ArmGoal::world(p, r, pose).with_wobble(wob));
            touch = [t_on, t_off];
            a.go(0.45, 0.0, ArmGoal::world(away, r, pose));
            end = a.go(0.9, 0.0, ArmGoal::rest(HandPose::relaxed()));
        }
        self.tracks.head_pitch.ease_to(start, 0.6, -0.25);
        self.tracks.head_pitch.ease_to(end - 0.6, 0.6, 0.0);
        self.event("fingertip-touch", "both", start, end, Some(touch));
        end
    }

    /// Index fingertips tap each other a few times.
    pub fn index_tap(&mut self, t0: f64) -> f64 {
        let start = self.sync(t0);
        let c = self.midline_point();
        let yaw = self.u(0.6, 1.0);
        let pose = HandPose::point();
        let gap = 0.005;
        let mut goals = [(Vector3::zeros(), UnitQuaternion::identity()); 2];
        for (side, g) in goals.iter_mut().enumerate() {
            let s = SIDES[side];
            let r = self.hand_rot(side, Vector3::new(yaw.cos(), -s * yaw.sin(), 0.1), -UP);
            let tip = r * self.keypoints(side, &pose)[8];
            *g = (c + Vector3::new(0.0, s * 0.5 * gap, 0.0) - tip, r);
        }
        let n = self.rng.gen_range(2..5);
        let mut end = start;
        let mut touch = [0.0; 2];
        for (side, g) in goals.iter().enumerate() {
            let s = SIDES[side];
            let r = self.rot_to_world(start, g.1);
            let p = self.to_world(start, g.0);
            let away = self.to_world(start, g.0 + Vector3::new(0.0, s * 0.03, 0.0));
            let a = &mut self.arms[side];
            a.go(1.0, 0.0, ArmGoal::world(away, r, pose));
            for i in 0..n {
                let t_on = a.go(0.25, 0.0, ArmGoal::world(p, r, pose));
                let t_off = a.go(0.0, 0.12, ArmGoal::world(p, r, pose));
                if i == 0 {
                    touch = [t_on, t_off];
                }
                a.go(0.25, 0.0, ArmGoal::world(away, r, pose));
            }
            end = a.go(0.9, 0.0, ArmGoal::rest(HandPose::relaxed()));
        }
        self.event("index-tap", "both", start, end, Some(touch));
        end
    }

    /// One hand hands an object to the other in front of the body.
    pub fn hand_over(&mut self, t0: f64) -> f64 {
        let start = self.sync(t0);
        let giver = self.rng.gen_range(0..2);
        let taker = 1 - giver;
        let c = self.midline_point() - UP * self.len(0.05);
        let sep = self.len(0.045);
        let grasp_at = |st: &Stage, side: usize, p: Vector3<f64>| {
            let s = SIDES[side];
            let r = st.hand_rot(side, Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, -s, 0.0));
            let gp = st.hand_point(side, st.grasp_point());
            (p - r * gp, r)
        };
        let pick = self.table_point(giver);
        let (g_pick, g_rot) = grasp_at(self, giver, pick);
        let (g_mid, _) = grasp_at(self, giver, c - UP * sep);
        let (t_mid, t_rot) = grasp_at(self, taker, c + UP * sep);
        let drop = self.table_point(taker) + UP * sep;
        let (t_drop, _) = grasp_at(self, taker, drop);
        let gs = SIDES[giver];
        let ts = SIDES[taker];
        let w = |st: &Stage, p: Vector3<f64>| st.to_world(start, p);
        let (gr, tr) = (self.rot_to_world(start, g_rot), self.rot_to_world(start, t_rot));
        let g_pick_w = w(self, self.within_reach(giver, g_pick, 0.86));
        let g_pre = w(self, self.within_reach(giver, g_pick, 0.86) + Vector3::new(-0.08, 0.0, 0.03));
        let g_mid_w = w(self, g_mid);
        let g_away = w(self, g_mid + Vector3::new(0.0, gs * 0.08, 0.0));
        let t_pre = w(self, t_mid + Vector3::new(0.0, ts * 0.08, 0.02));
        let t_mid_w = w(self, t_mid);
        let t_drop_w = w(self, self.within_reach(taker, t_drop, 0.86));
        let t_back = w(self, self.within_reach(taker, t_drop, 0.86) + Vector3::new(-0.08, 0.0, 0.03));
        let g = &mut self.arms[giver];
        g.go(1.0, 0.1, ArmGoal::world(g_pre, gr, HandPose::open()));
        g.go(0.45, 0.05, ArmGoal::world(g_pick_w, gr, HandPose::open()));
        g.go(0.35, 0.15, ArmGoal::world(g_pick_w, gr, HandPose::power_grasp()));
        let at_mid = g.go(1.0, 0.0, ArmGoal::world(g_mid_w, gr, HandPose::power_grasp()));
        let tk = &mut self.arms[taker];
        tk.wait_until(at_mid - 0.9);
        tk.go(0.9, 0.0, ArmGoal::world(t_pre, tr, HandPose::open()));
        tk.go(0.4, 0.0, ArmGoal::world(t_mid_w, tr, HandPose::open()));
        let taken = tk.go(0.35, 0.15, ArmGoal::world(t_mid_w, tr, HandPose::power_grasp()));
        let g = &mut self.arms[giver];
        g.wait_until(taken);
        g.go(0.3, 0.0, ArmGoal::world(g_mid_w, gr, HandPose::open()));
        g.go(0.4, 0.0, ArmGoal::world(g_away, gr, HandPose::open()));
        let g_end = g.go(0.9, 0.0, ArmGoal::rest(HandPose::relaxed()));
        let tk = &mut self.arms[taker];
        tk.wait_until(taken + 0.3);
        tk.go(1.0, 0.05, ArmGoal::world(t_drop_w, tr, HandPose::power_grasp()));
        tk.go(0.3, 0.05, ArmGoal::world(t_drop_w, tr, HandPose::open()));
        tk.go(0.4, 0.0, ArmGoal::world(t_back, tr, HandPose::open()));
        let t_end = tk.go(0.9, 0.0, ArmGoal::rest(HandPose::relaxed()));
        let end = g_end.max(t_end);
        let lean = self.u(0.03, 0.1);
        self.attend(start, end - start, lean, -0.3);
        self.event("hand-over", "both", start, end, None);
        end
    }

    /// Waving with the hand raised beside the head.
    pub fn wave(&mut self, side: usize, t0: f64) -> f64 {
        let s = SIDES[side];
        let start = self.arms[side].end().max(t0);
        self.arms[side].wait_until(start);
        let pos = self.shoulder_chest(side) + Vector3::new(self.len(0.12), s * self.len(0.12), self.len(0.22));
        let rot = self.hand_rot(side, UP, Vector3::new(1.0, 0.0, 0.0));
        let wob = Oscillation { amplitude: Vector3::new(0.0, self.len(0.05), 0.0), freq: self.u(1.5, 2.5), phase: 0.0 };
        let hold = self.u(1.2, 2.4);
        let a = &mut self.arms[side];
        a.go(0.9, 0.0, ArmGoal::chest(pos, rot, HandPose::open()));
        a.go(0.3, hold, ArmGoal::chest(pos, rot, HandPose::open()).with_wobble(wob));
        let end = a.go(0.9, 0.0, rest_goal());
        self.event("wave", SIDE_NAMES[side], start, end, None);
        end
    }

    /// Pointing ahead and to the side.
    pub fn point_at(&mut self, side: usize, t0: f64) -> f64 {
        let s = SIDES[side];
        let start = self.arms[side].end().max(t0);
        self.arms[side].wait_until(start);
        let yaw = self.u(-0.2, 0.7);
        let dir = Vector3::new(yaw.cos(), s * yaw.sin(), self.u(-0.3, 0.15)).normalize();
        let pos = self.shoulder_chest(side) + dir * 0.85 * self.subject.arm_length();
        let rot = self.hand_rot(side, dir, -UP);
        let hold = self.u(0.8, 2.0);
        let a = &mut self.arms[side];
        a.go(0.8, hold, ArmGoal::chest(pos, rot, HandPose::point()));
        let end = a.go(0.9, 0.0, rest_goal());
        self.tracks.head_yaw.ease_to(start, 0.5, s * yaw * 0.7);
        self.tracks.head_yaw.ease_to(end - 0.9, 0.6, 0.0);
        self.event("point", SIDE_NAMES[side], start, end, None);
        end
    }

    /// Hand to the chin.
    pub fn touch_face(&mut self, side: usize, t0: f64) -> f64 {
        let s = SIDES[side];
        let start = self.arms[side].end().max(t0);
        self.arms[side].wait_until(start);
        let chin = Vector3::new(self.len(0.10), 0.0, self.subject.neck_head[0] + 0.5 * self.subject.neck_head[1]);
        let rot = self.hand_rot(side, Vector3::new(0.3, -0.3 * s, 1.0), Vector3::new(-1.0, 0.0, 0.0));
        let pos = chin + Vector3::new(self.len(0.04), s * self.len(0.02), -self.len(0.02))
            - rot * self.hand_point(side, Vector3::new(0.0, 0.09, 0.0) * self.subject.hand_scale);
        let hold = self.u(0.8, 2.0);
        let a = &mut self.arms[side];
        a.go(0.9, hold, ArmGoal::chest(pos, rot, HandPose::relaxed()));
        let end = a.go(0.9, 0.0, rest_goal());
        self.event("touch-face", SIDE_NAMES[side], start, end, None);
        end
    }

    /// Hand on the hip.
    pub fn hand_on_hip(&mut self, side: usize, t0: f64) -> f64 {
        let s = SIDES[side];
        let start = self.arms[side].end().max(t0);
        self.arms[side].wait_until(start);
        let sp = self.subject.spine;
        let pos = Vector3::new(-self.len(0.01), s * (self.subject.hip_half_width + self.len(0.075)), -(sp[1] + sp[2] + 0.5 * sp[0]));
        let rot = self.hand_rot(side, Vector3::new(0.5, 0.0, -1.0), Vector3::new(0.0, -s, 0.0));
        let hold = self.u(1.0, 2.5);
        let a = &mut self.arms[side];
        a.go(0.9, hold, ArmGoal::chest(pos, rot, HandPose::flat()));
        let end = a.go(0.9, 0.0, rest_goal());
        self.event("hand-on-hip", SIDE_NAMES[side], start, end, None);
        end
    }

    /// Looking at a wrist watch.
    pub fn check_watch(&mut self, side: usize, t0: f64) -> f64 {
        let s = SIDES[side];
        let start = self.arms[side].end().max(t0);
        self.arms[side].wait_until(start);
        let pos = Vector3::new(self.len(0.28), s * self.len(0.06), -self.len(0.02));
        let rot = self.hand_rot(side, Vector3::new(0.35, -s, 0.0), -UP);
        let hold = self.u(0.8, 1.6);
        let a = &mut self.arms[side];
        a.go(0.9, hold, ArmGoal::chest(pos, rot, HandPose::relaxed()));
        let end = a.go(0.9, 0.0, rest_goal());
        self.tracks.head_pitch.ease_to(start, 0.6, -0.45);
        self.tracks.head_pitch.ease_to(end - 0.9, 0.6, 0.0);
        self.event("check-watch", SIDE_NAMES[side], start, end, None);
        end
    }

    /// Relaxed arms with fidgeting fingers.
    pub fn fidget(&mut self, side: usize, t0: f64) -> f64 {
        let start = self.arms[side].end().max(t0);
        self.arms[side].wait_until(start);
        let mut curl = HandPose::relaxed();
        for f in 1..5 {
            curl.flex[f] = [0.7, 0.9, 0.5];
        }
        let freq = self.u(0.6, 1.2);
        let dur = self.u(1.5, 3.0);
        let a = &mut self.arms[side];
        a.go(0.3, dur, ArmGoal::rest(HandPose::relaxed()).with_fingers(FingerGoal::cycle(HandPose::relaxed(), curl, freq, 0.0)));
        let end = a.go(0.5, 0.0, rest_goal());
        self.event("fidget", SIDE_NAMES[side], start, end, None);
        end
    }

    /// Random standing sway: weight shifts, small pelvis turns, trunk and head motion.
    fn idle_body(&mut self, t0: f64, t1: f64, head: bool) {
        let mut t = t0;
        while t < t1 - 1.0 {
            let dur = self.u(1.2, 2.2);
            let (sl, sf, yaw, tw, sb) = (
                (self.k * self.u(-0.035, 0.035)),
                self.k * self.u(-0.02, 0.02),
                self.u(-0.08, 0.08),
                self.u(-0.1, 0.1),
                self.u(-0.04, 0.04),
            );
            self.tracks.shift_left.ease_to(t, dur, sl);
            self.tracks.shift_forward.ease_to(t, dur, sf);
            self.tracks.pelvis_yaw.ease_to(t, dur, yaw);
            self.tracks.twist.ease_to(t, dur, tw);
            self.tracks.side_bend.ease_to(t, dur, sb);
            if head {
                let hy = self.u(-0.6, 0.6);
                self.tracks.head_yaw.ease_to(t, dur * 0.6, hy);
            }
            t += dur + self.u(0.2, 1.5);
        }
        for tr in [
            &mut self.tracks.shift_left,
            &mut self.tracks.shift_forward,
            &mut self.tracks.pelvis_yaw,
            &mut self.tracks.twist,
            &mut self.tracks.side_bend,
        ] {
            tr.ease_to(t.min(t1 - 1.0).max(t0), 0.8, 0.0);
        }
    }

    fn fits(&self, end: f64, limit: f64) -> bool {
        end <= limit
    }
}

/// Fills `[t0, t1]` with manipulation events; the first is always a pinch.
fn manipulation_events(st: &mut Stage, t0: f64, t1: f64) {
    let side = st.rng.gen_range(0..2);
    let finger = if st.rng.gen_bool(0.7) { 1 } else { 2 };
    let mut t = if st.rng.gen_bool(0.6) { st.pinch_pick(side, finger, t0) } else { st.air_pinch(side, finger, t0) };
    loop {
        let snapshot = (st.arms.clone(), st.tracks.clone(), st.events.len());
        let side = st.rng.gen_range(0..2);
        let gap = st.u(0.1, 0.8);
        let end = match st.rng.gen_range(0..5) {
            0 => st.reach_grasp(side, t + gap),
            1 => {
                let f = st.rng.gen_range(1..3);
                st.pinch_pick(side, f, t + gap)
            }
            2 => st.box_carry(t + gap),
            3 => st.finger_curls(side, t + gap),
            _ => {
                let f = st.rng.gen_range(1..4);
                st.air_pinch(side, f, t + gap)
            }
        };
        if !st.fits(end, t1) {
            (st.arms, st.tracks) = (snapshot.0, snapshot.1);
            st.events.truncate(snapshot.2);
            break;
        }
        t = end;
    }
}

fn bimanual_events(st: &mut Stage, t0: f64, t1: f64) {
    let mut t = if st.rng.gen_bool(0.6) { st.fingertip_touch(t0) } else { st.index_tap(t0) };
    loop {
        let snapshot = (st.arms.clone(), st.tracks.clone(), st.events.len());
        let gap = st.u(0.1, 0.7);
        let end = match st.rng.gen_range(0..5) {
            0 => st.clap(t + gap),
            1 => st.hand_over(t + gap),
            2 => st.hands_together(t + gap),
            3 => st.fingertip_touch(t + gap),
            _ => st.index_tap(t + gap),
        };
        if !st.fits(end, t1) {
            (st.arms, st.tracks) = (snapshot.0, snapshot.1);
            st.events.truncate(snapshot.2);
            break;
        }
        t = end;
    }
}

fn low_activity_events(st: &mut Stage, t0: f64, t1: f64) {
    let mut t = t0 + st.u(0.2, 1.0);
    loop {
        let snapshot = (st.arms.clone(), st.tracks.clone(), st.events.len());
        let side = st.rng.gen_range(0..2);
        let gap = st.u(0.5, 2.0);
        let end = match st.rng.gen_range(0..7) {
            0 => st.wave(side, t + gap),
            1 => st.point_at(side, t + gap),
            2 => st.touch_face(side, t + gap),
            3 => st.hand_on_hip(side, t + gap),
            4 => st.check_watch(side, t + gap),
            _ => st.fidget(side, t + gap),
        };
        if !st.fits(end, t1) {
            (st.arms, st.tracks) = (snapshot.0, snapshot.1);
            st.events.truncate(snapshot.2);
            break;
        }
        t = end;
    }
}

/// Minimum clip length per regime (seconds) for its defining content to fit.
pub fn min_seconds(regime: Regime) -> f64 {
    match regime {
        Regime::LowActivity => 2.0,
        Regime::Locomotion => 4.0,
        Regime::Manipulation | Regime::CloseBimanual => 6.0,
        Regime::GateTransition => 12.0,
    }
}

/// Plans a whole clip.
pub fn plan(regime: Regime, subject: &super::subject::SubjectParams, mut rng: rand_chacha::ChaCha8Rng, duration: f64) -> Stage<'_> {
    let k = subject.height / 1.75;
    match regime {
        Regime::LowActivity => {
            let mut st = Stage::new(subject, rng, duration, &standing(), 0);
            st.idle_body(0.0, duration, false);
            low_activity_events(&mut st, 0.0, duration);
            st
        }
        Regime::Locomotion => {
            let start = rng.gen_range(0.3..0.8);
            let v = walking(&mut rng, k, start, duration, true);
            let first = rng.gen_range(0..2);
            Stage::new(subject, rng, duration, &v, first)
        }
        Regime::Manipulation => {
            let mut st = Stage::new(subject, rng, duration, &standing(), 0);
            st.idle_body(0.0, duration, false);
            manipulation_events(&mut st, 0.3, duration);
            st
        }
        Regime::CloseBimanual => {
            let mut st = Stage::new(subject, rng, duration, &standing(), 0);
            st.idle_body(0.0, duration, false);
            bimanual_events(&mut st, 0.3, duration);
            st
        }
        Regime::GateTransition => {
            let walk_first = rng.gen_bool(0.5);
            let first = rng.gen_range(0..2);
            if walk_first {
                let walk_end = rng.gen_range(3.5..5.0f64).min(duration - 7.5);
                let v = walking(&mut rng, k, 0.4, walk_end, false);
                let mut st = Stage::new(subject, rng, duration, &v, first);
                let settle = st.gait.last_touchdown() + 0.2;
                manipulation_events(&mut st, settle, duration);
                st
            } else {
                let manip_end = rng.gen_range(5.0..6.5f64).min(duration - 5.0);
                // Walking starts once the arms are back at rest: plan the arms on a
                // standing probe stage with the same generator state to find when.
                let mut walk_rng = rand_chacha::ChaCha8Rng::seed_from_u64(rng.gen());
                let mut probe = Stage::new(subject, rng.clone(), duration, &standing(), first);
                manipulation_events(&mut probe, 0.3, manip_end);
                let walk_start = probe.arms[0].end().max(probe.arms[1].end()) + 0.2;
                let v = walking(&mut walk_rng, k, walk_start, duration + 2.0, false);
                let mut st = Stage::new(subject, rng, duration, &v, first);
                manipulation_events(&mut st, 0.3, manip_end);
                st
            }
        }
    }
}
