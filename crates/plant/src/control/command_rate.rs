//! The command rate limit: a joint position target moves at most its group's
//! `max_rate_rad_per_s` (robot profile) per 50 Hz tick. The live safety filter applies it
//! to every command that leaves for the robot; offline episodes (training, evaluation)
//! apply the same limit in the actuation step ([`crate::control::actuate`]), so a policy
//! is trained and scored behind the limit it is deployed behind. A learned tracker's
//! targets are feedback on the robot's state and can move faster than any retargeted
//! motion: without the limit offline, a policy that relies on such steps completes a
//! clip in evaluation and falls in `teleop --sim`.
//!
//! In: the robot profile (its groups' rates), the tick length. Out: a per-joint maximum
//! step, body joints then hand joints.

use bodyhand_robot::{Group, GroupKind, Robot};

/// Rate limit (rad/s) of joints whose group has none, in the profile or elsewhere.
pub const DEFAULT_RATE_RAD_PER_S: f64 = 6.0;

#[derive(Debug, Clone, PartialEq)]
pub struct CommandRateLimit {
    /// Per tick (rad), body joints then hand joints.
    max_step: Vec<f64>,
}

impl CommandRateLimit {
    /// `rate_of` gives a group's rate (rad/s), None for `default_rate`.
    pub fn from_robot(robot: &Robot, dt: f64, default_rate: f64, rate_of: impl Fn(&Group) -> Option<f64>) -> CommandRateLimit {
        let nb = robot.body_joints.len();
        let mut rate = vec![default_rate; nb + robot.hand_joints.len()];
        for g in &robot.groups {
            let offset = if g.kind == GroupKind::Body { 0 } else { nb };
            if let Some(r) = rate_of(g) {
                for i in g.range.clone() {
                    rate[offset + i] = r;
                }
            }
        }
        CommandRateLimit { max_step: rate.iter().map(|r| r * dt).collect() }
    }

    /// The profile's own rates, [`DEFAULT_RATE_RAD_PER_S`] where a group gives none.
    pub fn of_profile(robot: &Robot, dt: f64) -> CommandRateLimit {
        CommandRateLimit::from_robot(robot, dt, DEFAULT_RATE_RAD_PER_S, |g| g.max_rate_rad_per_s)
    }

    pub fn max_step(&self) -> &[f64] {
        &self.max_step
    }
}

/// `to` exactly when it is within `max_step` of `from`, else one full step toward it.
#[inline]
pub fn rate_limited(from: f64, to: f64, max_step: f64) -> f64 {
    let d = to - from;
    if d > max_step {
        from + max_step
    } else if d < -max_step {
        from - max_step
    } else {
        to
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_within_the_limit_lands_exactly_and_a_longer_one_stops_at_it() {
        // 0.1 + (0.45 - 0.1) is not 0.45 in floating point; the target itself must come out.
        assert_ne!(0.1 + (0.45 - 0.1), 0.45);
        assert_eq!(rate_limited(0.1, 0.45, 0.4).to_bits(), 0.45f64.to_bits());
        assert_eq!(rate_limited(0.0, 1.0, 0.2), 0.2);
        assert_eq!(rate_limited(0.0, -1.0, 0.2), -0.2);
        assert_eq!(rate_limited(0.5, 0.5, 0.2), 0.5);
    }
}
