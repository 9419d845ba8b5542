//! Locomotion: a walking path from eased body-frame velocity commands, a footstep plan
//! whose stance feet stay exactly where they were placed, swing trajectories between
//! footholds, and the pelvis that rides over them.
//!
//! Footholds are taken from the path at each stance's mid time, offset sideways by half
//! the step width; a scheduled step whose foothold would move the foot less than a
//! centimetre (standing, or the path has stopped) is skipped, so the same plan covers
//! standing, walking, turning in place and side-stepping. The pelvis height is a smooth
//! minimum of the nominal height and the heights at which each hip can still reach its
//! ankle, so stance feet are always reachable and never slide.

use super::smooth::{bump, ease, smin, Track};
use nalgebra::{UnitQuaternion, Vector2, Vector3};

const PATH_DT: f64 = 1.0 / 1200.0;

/// A path sampled finely: position on the floor and heading, with their rates.
#[derive(Debug, Clone)]
pub struct Path {
    pos: Vec<Vector2<f64>>,
    vel: Vec<Vector2<f64>>,
    yaw: Vec<f64>,
    yaw_rate: Vec<f64>,
}

/// Body-frame velocity commands: forward, leftward (m/s) and yaw rate (rad/s).
#[derive(Debug, Clone, Default)]
pub struct VelocityPlan {
    pub forward: Track,
    pub left: Track,
    pub turn: Track,
}

impl Path {
    pub fn integrate(cmd: &VelocityPlan, t_end: f64) -> Path {
        let n = (t_end / PATH_DT).ceil() as usize + 2;
        let mut path =
            Path { pos: Vec::with_capacity(n), vel: Vec::with_capacity(n), yaw: Vec::with_capacity(n), yaw_rate: Vec::with_capacity(n) };
        let rate = |t: f64, yaw: f64| {
            let (s, c) = yaw.sin_cos();
            let (f, l) = (cmd.forward.eval(t), cmd.left.eval(t));
            (Vector2::new(c * f - s * l, s * f + c * l), cmd.turn.eval(t))
        };
        let (mut p, mut yaw) = (Vector2::zeros(), 0.0);
        for i in 0..n {
            let t = i as f64 * PATH_DT;
            let (v, w) = rate(t, yaw);
            path.pos.push(p);
            path.vel.push(v);
            path.yaw.push(yaw);
            path.yaw_rate.push(w);
            // Midpoint rule.
            let (vm, wm) = rate(t + 0.5 * PATH_DT, yaw + 0.5 * PATH_DT * w);
            p += vm * PATH_DT;
            yaw += wm * PATH_DT;
        }
        path
    }

    /// Position and heading at `t` (cubic Hermite between samples; clamped to the ends).
    pub fn at(&self, t: f64) -> (Vector2<f64>, f64) {
        let last = self.pos.len() - 1;
        let x = (t / PATH_DT).clamp(0.0, last as f64);
        let i = (x.floor() as usize).min(last - 1);
        let u = x - i as f64;
        let (h00, h10, h01, h11) =
            (2.0 * u.powi(3) - 3.0 * u * u + 1.0, u.powi(3) - 2.0 * u * u + u, -2.0 * u.powi(3) + 3.0 * u * u, u.powi(3) - u * u);
        let p = self.pos[i] * h00 + self.vel[i] * (h10 * PATH_DT) + self.pos[i + 1] * h01 + self.vel[i + 1] * (h11 * PATH_DT);
        let y = self.yaw[i] * h00 + self.yaw_rate[i] * (h10 * PATH_DT) + self.yaw[i + 1] * h01 + self.yaw_rate[i + 1] * (h11 * PATH_DT);
        (p, y)
    }
}

/// One stance of one foot: ankle position on the floor plan, yaw, and the touch-down /
/// lift-off times (`f64::INFINITY` while the foot stays down to the end).
#[derive(Debug, Clone, Copy)]
pub struct Stance {
    pub pos: Vector2<f64>,
    pub yaw: f64,
    pub t_on: f64,
    pub t_off: f64,
    /// Peak ankle lift of the swing that arrives at this stance.
    pub lift: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct GaitParams {
    /// Time between successive touch-downs of alternate feet.
    pub step_period: f64,
    pub swing_time: f64,
    /// Lateral distance between the ankles.
    pub step_width: f64,
    pub ankle_height: f64,
    pub max_lift: f64,
    /// Outward yaw of each foot.
    pub toe_out: f64,
    /// Lateral pelvis sway toward the stance foot.
    pub sway: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct FootState {
    pub ankle: Vector3<f64>,
    pub yaw: f64,
    pub planted: bool,
}

#[derive(Debug, Clone)]
pub struct Gait {
    pub path: Path,
    pub params: GaitParams,
    /// Left (0) and right (1) stances in time order.
    pub stances: [Vec<Stance>; 2],
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

impl Gait {
    /// Plans footsteps over `[0, t_end]`; `first` is the foot that may step first.
    pub fn plan(path: Path, params: GaitParams, t_end: f64, first: usize) -> Gait {
        let side = [1.0, -1.0];
        let foothold = |t: f64, f: usize| {
            let (p, yaw) = path.at(t);
            let lat = Vector2::new(-yaw.sin(), yaw.cos()) * (0.5 * params.step_width * side[f]);
            (p + lat, yaw + params.toe_out * side[f])
        };
        let mut stances: [Vec<Stance>; 2] = [0, 1].map(|f| {
            let (pos, yaw) = foothold(0.0, f);
            vec![Stance { pos, yaw, t_on: f64::NEG_INFINITY, t_off: f64::INFINITY, lift: 0.0 }]
        });
        let stance_time = 2.0 * params.step_period - params.swing_time;
        let mut t = 0.25;
        let mut foot = first;
        while t + params.swing_time <= t_end - 0.05 {
            let t_land = t + params.swing_time;
            let (pos, yaw) = foothold(t_land + 0.5 * stance_time, foot);
            let cur = *stances[foot].last().expect("one stance at least");
            let moved = (pos - cur.pos).norm();
            // The other foot must be down for the whole swing.
            let other = stances[1 - foot].last().expect("one stance at least");
            let other_down = other.t_on <= t - 0.02;
            if other_down && (moved > 0.01 || wrap(yaw - cur.yaw).abs() > 0.03) {
                stances[foot].last_mut().expect("one stance").t_off = t;
                let lift = (0.025 + 0.35 * moved).min(params.max_lift);
                stances[foot].push(Stance { pos, yaw: cur.yaw + wrap(yaw - cur.yaw), t_on: t_land, t_off: f64::INFINITY, lift });
            }
            t += params.step_period;
            foot = 1 - foot;
        }
        Gait { path, params, stances }
    }

    /// Ankle position, yaw and contact of foot `f` at `t`.
    pub fn foot(&self, f: usize, t: f64) -> FootState {
        let st = &self.stances[f];
        // Last stance that touched down at or before t.
        let i = st.partition_point(|s| s.t_on <= t).max(1) - 1;
        let s = st[i];
        let h = self.params.ankle_height;
        if t <= s.t_off || i + 1 >= st.len() {
            return FootState { ankle: Vector3::new(s.pos.x, s.pos.y, h), yaw: s.yaw, planted: true };
        }
        let n = st[i + 1];
        let u = (t - s.t_off) / (n.t_on - s.t_off);
        let e = ease(u);
        let p = s.pos + (n.pos - s.pos) * e;
        // The lift peaks early in the swing (at 40%), as the foot clears the floor
        // right after toe-off and then reaches forward.
        FootState { ankle: Vector3::new(p.x, p.y, h + n.lift * bump(u.powf(0.75))), yaw: s.yaw + (n.yaw - s.yaw) * e, planted: false }
    }

    /// Lateral pelvis offset toward the stance foot (positive: left).
    pub fn sway(&self, t: f64) -> f64 {
        let margin = 0.15;
        let mut total = 0.0;
        for (f, sign) in [(0usize, -1.0), (1, 1.0)] {
            let st = &self.stances[f];
            let i = st.partition_point(|s| s.t_on <= t + margin + 1.0);
            for k in i.saturating_sub(3)..i {
                if k + 1 >= st.len() {
                    continue;
                }
                let (a, b) = (st[k].t_off - margin, st[k + 1].t_on + margin);
                if t > a && t < b {
                    let u = (t - a) / (b - a);
                    let size = ((st[k + 1].pos - st[k].pos).norm() / 0.2).min(1.0);
                    total += sign * size * (std::f64::consts::PI * u).sin().powi(2);
                }
            }
        }
        total * self.params.sway
    }

    /// Time after which no foot moves again.
    pub fn last_touchdown(&self) -> f64 {
        self.stances.iter().map(|s| s.last().map_or(0.0, |x| x.t_on)).fold(0.0, f64::max)
    }
}

/// Pelvis shaping inputs at one instant (from the choreography's tracks).
#[derive(Debug, Clone, Copy, Default)]
pub struct PelvisShape {
    pub shift_forward: f64,
    pub shift_left: f64,
    pub squat: f64,
    pub pitch: f64,
    pub roll: f64,
    pub yaw: f64,
}

/// Pelvis world pose over the feet. `hip_offsets` are the hip joints in the pelvis
/// frame; `nominal_height` the standing Hips height; `reach` the longest hip-ankle
/// distance allowed for a foot.
pub fn pelvis_pose(
    gait: &Gait,
    t: f64,
    shape: &PelvisShape,
    hip_offsets: &[Vector3<f64>; 2],
    nominal_height: f64,
    reach: f64,
) -> (Vector3<f64>, UnitQuaternion<f64>, [FootState; 2]) {
    let feet = [gait.foot(0, t), gait.foot(1, t)];
    let (p, heading) = gait.path.at(t);
    let fwd = Vector2::new(heading.cos(), heading.sin());
    let left = Vector2::new(-heading.sin(), heading.cos());
    // Stride phase: which foot is ahead, in the heading frame.
    let ahead = (feet[0].ankle.xy() - feet[1].ankle.xy()).dot(&fwd);
    let yaw = heading - 0.15 * ahead + shape.yaw;
    let rot = UnitQuaternion::from_euler_angles(shape.roll, shape.pitch, yaw);
    let xy = p + left * (gait.sway(t) + shape.shift_left) + fwd * shape.shift_forward;
    let mut z = nominal_height - shape.squat;
    for f in 0..2 {
        let hip = rot * hip_offsets[f];
        let a = feet[f].ankle;
        let h2 = (xy.x + hip.x - a.x).powi(2) + (xy.y + hip.y - a.y).powi(2);
        let zmax = a.z + (reach * reach - h2).max(0.0).sqrt() - hip.z;
        z = smin(z, zmax, 0.02);
    }
    (Vector3::new(xy.x, xy.y, z), rot, feet)
}
