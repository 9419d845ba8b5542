//! Random velocity kicks on the floating root (BeyondMimic's pushes): the tracker task
//! trains under them and `eval --pushes` measures under the same schedule.
//!
//! In: the push bounds and a random stream. Out: the control steps until the next push,
//! and the velocity change added to the root's six velocity coordinates.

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
    pub fn kick(&self, qvel: &mut [f64], root_dof: usize, rng: &mut impl Rng) -> [f64; 6] {
        let kick = [
            rng.gen_range(-self.lin_xy_m_s..=self.lin_xy_m_s),
            rng.gen_range(-self.lin_xy_m_s..=self.lin_xy_m_s),
            rng.gen_range(-self.lin_z_m_s..=self.lin_z_m_s),
            rng.gen_range(-self.ang_rad_s..=self.ang_rad_s),
            rng.gen_range(-self.ang_rad_s..=self.ang_rad_s),
            rng.gen_range(-self.ang_rad_s..=self.ang_rad_s),
        ];
        for (k, dv) in kick.iter().enumerate() {
            qvel[root_dof + k] += dv;
        }
        kick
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
