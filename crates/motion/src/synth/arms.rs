//! Arm and hand goals over time: a sequence of goal states (where the wrist should be,
//! how the hand is turned, what the fingers do), each held for a while and eased into
//! the next. Goals are anchored to the world (objects, contact points), to the chest
//! (gestures that move with the torso), or are the relaxed hanging arm that swings with
//! the gait.

use super::hand::HandPose;
use super::smooth::ease;
use nalgebra::{UnitQuaternion, Vector3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Anchor {
    /// Hanging at the side, swinging with the legs; `pos`/`rot` unused.
    Rest,
    /// In the chest joint's frame.
    Chest,
    World,
}

/// A periodic offset of the wrist (in the anchor's frame) or of the fingers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Oscillation {
    pub amplitude: Vector3<f64>,
    pub freq: f64,
    pub phase: f64,
}

impl Oscillation {
    pub fn value(&self, t: f64) -> Vector3<f64> {
        self.amplitude * (2.0 * std::f64::consts::PI * self.freq * t + self.phase).sin()
    }
}

/// Fingers: pose `a`, or when `freq > 0` a cycle between `a` and `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerGoal {
    pub a: HandPose,
    pub b: HandPose,
    pub freq: f64,
    pub phase: f64,
}

impl FingerGoal {
    pub fn hold(p: HandPose) -> FingerGoal {
        FingerGoal { a: p, b: p, freq: 0.0, phase: 0.0 }
    }

    pub fn cycle(a: HandPose, b: HandPose, freq: f64, phase: f64) -> FingerGoal {
        FingerGoal { a, b, freq, phase }
    }

    pub fn at(&self, t: f64) -> HandPose {
        if self.freq <= 0.0 {
            return self.a;
        }
        let w = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * self.freq * t + self.phase).cos();
        self.a.lerp(&self.b, w)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmGoal {
    pub anchor: Anchor,
    pub pos: Vector3<f64>,
    pub rot: UnitQuaternion<f64>,
    pub fingers: FingerGoal,
    pub wobble: Option<Oscillation>,
}

impl ArmGoal {
    pub fn rest(fingers: HandPose) -> ArmGoal {
        ArmGoal {
            anchor: Anchor::Rest,
            pos: Vector3::zeros(),
            rot: UnitQuaternion::identity(),
            fingers: FingerGoal::hold(fingers),
            wobble: None,
        }
    }

    pub fn world(pos: Vector3<f64>, rot: UnitQuaternion<f64>, fingers: HandPose) -> ArmGoal {
        ArmGoal { anchor: Anchor::World, pos, rot, fingers: FingerGoal::hold(fingers), wobble: None }
    }

    pub fn chest(pos: Vector3<f64>, rot: UnitQuaternion<f64>, fingers: HandPose) -> ArmGoal {
        ArmGoal { anchor: Anchor::Chest, pos, rot, fingers: FingerGoal::hold(fingers), wobble: None }
    }

    pub fn with_wobble(mut self, o: Oscillation) -> ArmGoal {
        self.wobble = Some(o);
        self
    }

    pub fn with_fingers(mut self, f: FingerGoal) -> ArmGoal {
        self.fingers = f;
        self
    }

    /// Shifts the periodic parts so that they start from rest at `t` (wobble at zero,
    /// fingers at pose `a`): the goal then eases in without a jump.
    pub fn starting_at(mut self, t: f64) -> ArmGoal {
        let tau = 2.0 * std::f64::consts::PI;
        if let Some(o) = self.wobble.as_mut() {
            o.phase -= tau * o.freq * t;
        }
        self.fingers.phase -= tau * self.fingers.freq * t;
        self
    }
}

/// What a goal needs from the body at one instant.
#[derive(Debug, Clone, Copy)]
pub struct BodyContext {
    pub chest_pos: Vector3<f64>,
    pub chest_rot: UnitQuaternion<f64>,
    /// The shoulder joint (before any collar elevation) and the heading-only frame.
    pub shoulder: Vector3<f64>,
    pub heading: UnitQuaternion<f64>,
    /// Forward swing of this arm (rad).
    pub swing: f64,
    /// Hanging wrist offset from the shoulder and hand rotation, heading frame, no swing.
    pub hang: Vector3<f64>,
    pub hang_rot: UnitQuaternion<f64>,
}

impl ArmGoal {
    /// World wrist position, hand rotation and finger pose at `t`.
    pub fn resolve(&self, t: f64, ctx: &BodyContext) -> (Vector3<f64>, UnitQuaternion<f64>, HandPose) {
        let wob = self.wobble.map_or(Vector3::zeros(), |o| o.value(t));
        let (p, r) = match self.anchor {
            Anchor::Rest => {
                let sw = ctx.heading * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -ctx.swing);
                (ctx.shoulder + sw * (ctx.hang + wob), sw * ctx.hang_rot)
            }
            Anchor::Chest => (ctx.chest_pos + ctx.chest_rot * (self.pos + wob), ctx.chest_rot * self.rot),
            Anchor::World => (self.pos + wob, self.rot),
        };
        (p, r, self.fingers.at(t))
    }
}

/// A goal reached at `arrive` and held until `leave`.
#[derive(Debug, Clone, Copy)]
pub struct Key {
    pub arrive: f64,
    pub leave: f64,
    pub goal: ArmGoal,
}

/// The goals of one arm in time order; before the first key and after the last the arm
/// holds the nearest goal.
#[derive(Debug, Clone, Default)]
pub struct ArmTimeline {
    pub keys: Vec<Key>,
}

impl ArmTimeline {
    pub fn new(start: ArmGoal) -> ArmTimeline {
        ArmTimeline { keys: vec![Key { arrive: f64::NEG_INFINITY, leave: 0.0, goal: start }] }
    }

    /// End of the last hold.
    pub fn end(&self) -> f64 {
        self.keys.last().map_or(0.0, |k| k.leave)
    }

    /// Moves to `goal` over `travel` seconds starting at the current end, holds `hold`.
    /// Periodic goals (wobble, finger cycles) start from rest on arrival.
    pub fn go(&mut self, travel: f64, hold: f64, goal: ArmGoal) -> f64 {
        let start = self.end();
        let goal = goal.starting_at(start + travel);
        self.keys.push(Key { arrive: start + travel, leave: start + travel + hold, goal });
        start + travel + hold
    }

    /// Holds the current goal until `t`.
    pub fn wait_until(&mut self, t: f64) {
        if let Some(k) = self.keys.last_mut() {
            k.leave = k.leave.max(t);
        }
    }

    pub fn resolve(&self, t: f64, ctx: &BodyContext) -> (Vector3<f64>, UnitQuaternion<f64>, HandPose) {
        let k = &self.keys;
        let i = k.partition_point(|key| key.arrive <= t);
        if i == 0 {
            return k[0].goal.resolve(t, ctx);
        }
        let cur = &k[i - 1];
        if t <= cur.leave || i >= k.len() {
            return cur.goal.resolve(t, ctx);
        }
        let next = &k[i];
        let w = ease((t - cur.leave) / (next.arrive - cur.leave));
        let (p0, r0, h0) = cur.goal.resolve(t, ctx);
        let (p1, r1, h1) = next.goal.resolve(t, ctx);
        // Sweep the wrist around the shoulder (direction and distance), so that it does
        // not cut through the shoulder, and carry the hand's rotation along with the
        // sweep, interpolating only what remains, so the wrist does not over-bend.
        let (d0, d1) = (p0 - ctx.shoulder, p1 - ctx.shoulder);
        let (n0, n1) = (d0.norm().max(1e-9), d1.norm().max(1e-9));
        let sweep = Sweep::new(&(d0 / n0), &(d1 / n1), &(ctx.heading * Vector3::x()));
        let (s_w, s_1) = (sweep.at(w), sweep.at(1.0));
        let rot = s_w * slerp(&r0, &(s_1.inverse() * r1), w);
        (ctx.shoulder + s_w * (d0 / n0) * (n0 + (n1 - n0) * w), rot, h0.lerp(&h1, w))
    }
}

/// Shortest-arc spherical interpolation, defined for every pair of rotations.
pub fn slerp(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, w: f64) -> UnitQuaternion<f64> {
    let (qa, mut qb) = (*a.quaternion(), *b.quaternion());
    let mut d = qa.dot(&qb);
    if d < 0.0 {
        qb = -qb;
        d = -d;
    }
    if d > 0.9995 {
        return UnitQuaternion::new_normalize(qa + (qb - qa) * w);
    }
    let th = d.min(1.0).acos();
    let s = th.sin();
    UnitQuaternion::new_normalize(qa * (((1.0 - w) * th).sin() / s) + qb * ((w * th).sin() / s))
}

/// The rotation sweeping unit direction `a` onto `b` along the great circle (`hint`
/// picks the circle when they are opposite).
pub struct Sweep {
    axis: nalgebra::Unit<Vector3<f64>>,
    angle: f64,
}

impl Sweep {
    pub fn new(a: &Vector3<f64>, b: &Vector3<f64>, hint: &Vector3<f64>) -> Sweep {
        let d = a.dot(b).clamp(-1.0, 1.0);
        let mut perp = b - a * d;
        if perp.norm() < 1e-3 {
            perp = hint - a * a.dot(hint);
            if perp.norm() < 1e-6 {
                perp = a.cross(&Vector3::z());
            }
            if perp.norm() < 1e-9 {
                perp = a.cross(&Vector3::x());
            }
        }
        let axis = nalgebra::Unit::new_normalize(a.cross(&perp.normalize()));
        Sweep { axis, angle: d.acos() }
    }

    pub fn at(&self, w: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&self.axis, w * self.angle)
    }
}
