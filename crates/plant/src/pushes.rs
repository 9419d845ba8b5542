//! Random velocity kicks on the floating root (BeyondMimic's pushes): the tracker task
//! trains under them and `eval --pushes` measures under the same schedule.
//!
//! In: the push bounds and a random stream. Out: the control steps until the next push,
//! the velocity change added to the root's six velocity coordinates, and (for `eval`) a
//! tally of the kicks by size with the early endings that followed them.

use rand::Rng;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Pushes {
    pub enabled: bool,
    /// Interval between pushes, uniform in this range (s).
    pub interval_s: [f64; 2],
    /// Horizontal and vertical linear velocity change bounds (m/s), angular (rad/s).
    pub lin_xy_m_s: f64,
    pub lin_z_m_s: f64,
    pub ang_rad_s: f64,
}

impl Default for Pushes {
    fn default() -> Self {
        Pushes { enabled: true, interval_s: [1.0, 3.0], lin_xy_m_s: 0.5, lin_z_m_s: 0.2, ang_rad_s: 0.5 }
    }
}

impl Pushes {
    /// Control steps from now to the next push (`usize::MAX` when disabled).
    pub fn steps_to_next(&self, rng: &mut impl Rng) -> usize {
        if !self.enabled {
            return usize::MAX;
        }
        let [lo, hi] = self.interval_s;
        (rng.gen_range(lo..=hi.max(lo)) / bodyhand_motion::timing::CONTROL_DT).round() as usize
    }

    /// Adds one kick, uniform within the bounds, to the root's velocity (linear then
    /// angular, starting at `root_dof` in `qvel`); returns it.
    pub fn kick(&self, qvel: &mut [f64], root_dof: usize, rng: &mut impl Rng) -> Kick {
        // Drawn in this order (x, y, z, then the three angular axes) since the first
        // pushed evaluations: the same seed gives the same kicks.
        let (xy, z, ang) = (self.lin_xy_m_s, self.lin_z_m_s, self.ang_rad_s);
        let linear = [rng.gen_range(-xy..=xy), rng.gen_range(-xy..=xy), rng.gen_range(-z..=z)];
        let angular = [rng.gen_range(-ang..=ang), rng.gen_range(-ang..=ang), rng.gen_range(-ang..=ang)];
        for (k, dv) in linear.iter().chain(&angular).enumerate() {
            qvel[root_dof + k] += dv;
        }
        Kick { linear, angular }
    }

    /// The bounds are ordered and non-negative.
    pub fn validate(&self) -> Result<(), bodyhand_fileio::InvalidSetting> {
        let [lo, hi] = self.interval_s;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo) {
            return Err(bodyhand_fileio::InvalidSetting::new(
                "pushes.interval_s",
                format!("[{lo}, {hi}]"),
                "must be two positive seconds, the first not above the second",
            ));
        }
        for (key, v) in [("pushes.lin_xy_m_s", self.lin_xy_m_s), ("pushes.lin_z_m_s", self.lin_z_m_s), ("pushes.ang_rad_s", self.ang_rad_s)]
        {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bodyhand_fileio::InvalidSetting::new(key, v.to_string(), "must be a non-negative velocity"));
            }
        }
        Ok(())
    }
}

/// Lower edges of the horizontal kick sizes [`KickTally`] counts by (m/s); the last bin is
/// open. The eval's kicks are uniform per axis up to 0.5 m/s, so up to 0.71 m/s across.
pub const KICK_BINS_M_S: [f64; 4] = [0.0, 0.2, 0.4, 0.6];

/// An ending this soon after a kick (s), before the next one, is counted against it: a
/// robot that loses its balance to a kick leaves the termination limits within about a
/// second.
pub const RECOVERY_WINDOW_S: f64 = 1.5;

/// The kicks of one or more episodes by horizontal size ([`KICK_BINS_M_S`]), and how many
/// of them an early ending followed within [`RECOVERY_WINDOW_S`]: the push-recovery curve
/// behind a success rate under pushes. Endings with no kick in the window are counted
/// apart.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct KickTally {
    pub kicks: [usize; 4],
    pub followed_by_ending: [usize; 4],
    pub endings_without_kick: usize,
}

/// One root kick: the change of the free joint's velocity, linear (m/s) then angular
/// (rad/s), in MuJoCo's free-joint velocity coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kick {
    pub linear: [f64; 3],
    pub angular: [f64; 3],
}

impl Kick {
    /// The horizontal size of the kick (m/s), what the push-recovery table bins by.
    pub fn horizontal_size(&self) -> f64 {
        self.linear[0].hypot(self.linear[1])
    }
}

impl KickTally {
    /// The bin of a kick of horizontal size `size` (m/s).
    pub fn bin(size: f64) -> usize {
        KICK_BINS_M_S.iter().rposition(|&lo| size >= lo).unwrap_or(0)
    }

    /// Counts a kick of horizontal `size`.
    pub fn kick(&mut self, size: f64) {
        self.kicks[Self::bin(size)] += 1;
    }

    /// Counts an early ending; `last_kick` is the latest kick before it as (seconds
    /// before the ending, horizontal size), if the episode had one.
    pub fn ending(&mut self, last_kick: Option<(f64, f64)>) {
        match last_kick {
            Some((ago, size)) if ago <= RECOVERY_WINDOW_S => self.followed_by_ending[Self::bin(size)] += 1,
            _ => self.endings_without_kick += 1,
        }
    }

    pub fn total_kicks(&self) -> usize {
        self.kicks.iter().sum()
    }

    pub fn sum(items: impl IntoIterator<Item = KickTally>) -> KickTally {
        let mut t = KickTally::default();
        for k in items {
            for b in 0..KICK_BINS_M_S.len() {
                t.kicks[b] += k.kicks[b];
                t.followed_by_ending[b] += k.followed_by_ending[b];
            }
            t.endings_without_kick += k.endings_without_kick;
        }
        t
    }
}
