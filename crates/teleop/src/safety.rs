//! The last stage before the robot: the merged command vector (joint position targets,
//! rad; the profile's body joints then hand joints) is guarded against non-finite
//! values (the last safe command is held), clamped to the joint limits, and limited in
//! rate per tick per joint group. The move to the safe hold pose (each joint's default
//! position) and the return from it are quintic blends that also obey the rate limit,
//! so the output never jumps. The output starts where the robot stands: seeded with its
//! measured pose ([`SafetyFilter::seed`]), or, for a robot that reports none, with the
//! hold pose it is then assumed to stand at. An e-stop holds the measured pose (within
//! one rate-limited step of the last output) until the next command.
//!
//! Only a filter made for a simulated plant ([`SafetyFilter::for_simulated_plant`], which
//! takes the plant) may jump to its first command, because that plant is placed there;
//! no other constructor or setter can turn that on.

use bodyhand_fileio::InvalidSetting;
use bodyhand_plant::control::{rate_limited, CommandRateLimit, DEFAULT_RATE_RAD_PER_S};
use bodyhand_robot::Robot;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Rate limit (rad/s) of joints whose group neither this table nor the robot profile
    /// (`max_rate_rad_per_s` of a `[[group]]`) gives a rate.
    pub default_rate_rad_per_s: f64,
    /// Rate limit (rad/s) per profile group name, over the profile's own; per tick it is
    /// this times 0.02 s. A name the robot has no group for is an error (a typo would
    /// otherwise leave a group at another rate).
    pub group_rate_rad_per_s: BTreeMap<String, f64>,
    /// Duration (s) of the blend from the last command to the safe hold pose.
    pub hold_blend_s: f64,
    /// Duration (s) of the blend from the hold pose back to live commands.
    pub resume_blend_s: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            default_rate_rad_per_s: DEFAULT_RATE_RAD_PER_S,
            group_rate_rad_per_s: BTreeMap::new(),
            hold_blend_s: 2.0,
            resume_blend_s: 1.0,
        }
    }
}

impl SafetyConfig {
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let rate = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(InvalidSetting::new(format!("safety.{name}"), v, "must be a positive rate (rad/s)"))
            }
        };
        rate("default_rate_rad_per_s", self.default_rate_rad_per_s)?;
        for (g, v) in &self.group_rate_rad_per_s {
            rate(&format!("group_rate_rad_per_s.{g}"), *v)?;
        }
        for (name, v) in [("hold_blend_s", self.hold_blend_s), ("resume_blend_s", self.resume_blend_s)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(InvalidSetting::new(format!("safety.{name}"), v, "must be a positive number of seconds"));
            }
        }
        Ok(())
    }
}

/// A safety filter that cannot be built: a bad setting or limits that do not hold together.
#[derive(Debug, thiserror::Error)]
pub enum SafetyError {
    #[error(transparent)]
    Setting(#[from] InvalidSetting),
    #[error("safety: {lower} lower limits but {upper} upper, {rates} rates, {hold} hold positions")]
    Sizes { lower: usize, upper: usize, rates: usize, hold: usize },
    #[error("safety: joint {joint} has limits [{lo}, {hi}]")]
    Limits { joint: usize, lo: f64, hi: f64 },
    #[error("safety: joint {joint} has rate limit {step} rad/tick")]
    Rate { joint: usize, step: f64 },
    #[error("safety.group_rate_rad_per_s names group '{group}', which robot {robot} does not have")]
    UnknownGroup { group: String, robot: String },
}

/// Counters since construction. Limit and rate violations count joint values.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct SafetyCounters {
    /// Commands with a non-finite value (the last safe command was used instead).
    pub nan_commands: u64,
    /// Joint values that arrived outside their limits and were clamped.
    pub limit_violations: u64,
    /// Joint values that would have moved faster than the rate limit and were limited.
    pub rate_violations: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Holding the seed (where the robot stood) before the first command.
    Idle,
    /// E-stop: holding the pose the robot was stopped at.
    Stopped,
    Track,
    /// Blending from `from` to the hold pose.
    ToHold,
    /// Blending from `from` (the hold) to live commands.
    Resume,
}

/// Quintic ease 0 -> 1 with zero velocity and acceleration at both ends.
fn ease(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
}

#[derive(Debug, Clone)]
pub struct SafetyFilter {
    lo: Vec<f64>,
    hi: Vec<f64>,
    max_step: Vec<f64>,
    hold_pose: Vec<f64>,
    /// The last output.
    last: Vec<f64>,
    /// The last finite, clamped incoming command.
    last_safe_in: Vec<f64>,
    from: Vec<f64>,
    target: Vec<f64>,
    mode: Mode,
    blend_t: f64,
    dt: f64,
    hold_s: f64,
    resume_s: f64,
    counters: SafetyCounters,
    /// Whether `last` is where the robot stands (measured, or assumed at the hold pose).
    seeded: bool,
    join: Join,
    /// Each command joint's qpos address (from a robot), to read a measured pose.
    qpos_adr: Vec<usize>,
}

/// How the first command is reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Join {
    /// A rate-limited blend from where the robot stands (every physical robot).
    Blend,
    /// At once: a simulated plant placed at the operator's first pose. Cleared once used.
    PlaceAtFirst,
}

impl SafetyFilter {
    /// From explicit per-joint limits, per-tick steps (rad) and hold pose. The output
    /// starts at the hold pose: the robot is assumed to stand there when the loop starts.
    pub fn new(
        lo: Vec<f64>,
        hi: Vec<f64>,
        max_step: Vec<f64>,
        hold_pose: Vec<f64>,
        dt: f64,
        cfg: &SafetyConfig,
    ) -> Result<SafetyFilter, SafetyError> {
        cfg.validate()?;
        let n = lo.len();
        if hi.len() != n || max_step.len() != n || hold_pose.len() != n {
            return Err(SafetyError::Sizes { lower: n, upper: hi.len(), rates: max_step.len(), hold: hold_pose.len() });
        }
        for i in 0..n {
            if !(lo[i].is_finite() && hi[i].is_finite() && lo[i] <= hi[i]) {
                return Err(SafetyError::Limits { joint: i, lo: lo[i], hi: hi[i] });
            }
            if !(max_step[i].is_finite() && max_step[i] > 0.0) {
                return Err(SafetyError::Rate { joint: i, step: max_step[i] });
            }
        }
        let hold: Vec<f64> =
            (0..n).map(|i| if hold_pose[i].is_finite() { hold_pose[i].clamp(lo[i], hi[i]) } else { 0.5 * (lo[i] + hi[i]) }).collect();
        Ok(SafetyFilter {
            last: hold.clone(),
            last_safe_in: hold.clone(),
            from: hold.clone(),
            target: hold.clone(),
            hold_pose: hold,
            lo,
            hi,
            max_step,
            mode: Mode::Idle,
            blend_t: 0.0,
            dt,
            hold_s: cfg.hold_blend_s,
            resume_s: cfg.resume_blend_s,
            counters: SafetyCounters::default(),
            seeded: false,
            join: Join::Blend,
            qpos_adr: Vec::new(),
        })
    }

    /// From a robot: limits from each joint's `range`, rates from its group, hold
    /// pose from `default_pos`; joints in profile order, body then hands.
    pub fn from_robot(robot: &Robot, dt: f64, cfg: &SafetyConfig) -> Result<SafetyFilter, SafetyError> {
        for g in cfg.group_rate_rad_per_s.keys() {
            if robot.group(g).is_none() {
                return Err(SafetyError::UnknownGroup { group: g.clone(), robot: robot.name.clone() });
            }
        }
        let joints: Vec<_> = robot.body_joints.iter().chain(&robot.hand_joints).collect();
        // The same limit the offline episodes apply (`command_rate`), with the teleop
        // configuration's rate for a group winning over the profile's.
        let rate = CommandRateLimit::from_robot(robot, dt, cfg.default_rate_rad_per_s, |g| {
            cfg.group_rate_rad_per_s.get(&g.name).copied().or(g.max_rate_rad_per_s)
        });
        let mut f = SafetyFilter::new(
            joints.iter().map(|j| j.range[0]).collect(),
            joints.iter().map(|j| j.range[1]).collect(),
            rate.max_step().to_vec(),
            joints.iter().map(|j| j.default_pos).collect(),
            dt,
            cfg,
        )?;
        f.qpos_adr = joints.iter().map(|j| j.qpos_adr).collect();
        Ok(f)
    }

    /// For the simulated plant of `teleop --sim`: the first command is the output at
    /// once, without the blend or the rate limit, because that plant is placed at the
    /// operator's first pose. Needs the plant itself, so a physical robot's path
    /// cannot get this filter.
    pub fn for_simulated_plant(plant: &bodyhand_plant::LivePlant, dt: f64, cfg: &SafetyConfig) -> Result<SafetyFilter, SafetyError> {
        let mut f = SafetyFilter::from_robot(plant.robot(), dt, cfg)?;
        f.join = Join::PlaceAtFirst;
        Ok(f)
    }

    /// True until a simulated plant's filter has jumped to its first command.
    pub fn joins_at_once(&self) -> bool {
        self.join == Join::PlaceAtFirst
    }

    /// Whether the output starts where the robot stands (see [`SafetyFilter::seed`]).
    pub fn is_seeded(&self) -> bool {
        self.seeded
    }

    /// Makes `pose` (clamped to the limits) the output the next one is rate-limited
    /// from: where the robot stands. Ignored once seeded (re-seeding would jump).
    pub fn seed(&mut self, pose: &[f64]) {
        if self.seeded {
            return;
        }
        assert_eq!(pose.len(), self.len(), "seed length");
        for i in 0..self.len() {
            let p = if pose[i].is_finite() { pose[i].clamp(self.lo[i], self.hi[i]) } else { self.hold_pose[i] };
            self.last[i] = p;
        }
        self.last_safe_in.copy_from_slice(&self.last);
        self.from.copy_from_slice(&self.last);
        self.target.copy_from_slice(&self.last);
        self.seeded = true;
    }

    /// Reads the command joints' measured positions from `state` into `out` (false for a
    /// filter not made from a robot).
    pub fn measured(&self, state: &bodyhand_plant::control::RobotState, out: &mut [f64]) -> bool {
        if self.qpos_adr.len() != self.len() {
            return false;
        }
        for (o, &a) in out.iter_mut().zip(&self.qpos_adr) {
            *o = state.qpos.get(a).copied().unwrap_or(f64::NAN);
        }
        true
    }

    /// An unseeded filter asked for output assumes the robot stands at the hold pose.
    fn ensure_seeded(&mut self) {
        if !self.seeded {
            let hold = std::mem::take(&mut self.hold_pose);
            self.seed(&hold);
            self.hold_pose = hold;
        }
    }

    pub fn len(&self) -> usize {
        self.lo.len()
    }

    pub fn is_empty(&self) -> bool {
        self.lo.is_empty()
    }

    pub fn counters(&self) -> SafetyCounters {
        self.counters
    }

    pub fn limits(&self) -> (&[f64], &[f64]) {
        (&self.lo, &self.hi)
    }

    /// Per-tick rate limit of each joint (rad).
    pub fn max_step(&self) -> &[f64] {
        &self.max_step
    }

    pub fn hold_pose(&self) -> &[f64] {
        &self.hold_pose
    }

    pub fn last(&self) -> &[f64] {
        &self.last
    }

    /// True while the output follows the incoming commands (rate and joint limits only),
    /// not blending to or from the hold pose.
    pub fn tracking(&self) -> bool {
        self.mode == Mode::Track
    }

    /// True while holding (or moving to) the safe hold pose.
    pub fn holding(&self) -> bool {
        self.mode == Mode::ToHold
    }

    /// True while e-stopped (until the next [`SafetyFilter::command`]).
    pub fn stopped(&self) -> bool {
        self.mode == Mode::Stopped
    }

    /// Holds the output where it is (before the first command: the seed).
    pub fn idle(&mut self, out: &mut [f64]) {
        self.ensure_seeded();
        out.copy_from_slice(&self.last);
    }

    /// E-stop: the output goes to `measured` (the robot's pose now; None: where the
    /// output is) at once, as far as one rate-limited step allows, and stays there on
    /// every later call until [`SafetyFilter::command`] re-engages with a blend.
    pub fn estop(&mut self, measured: Option<&[f64]>, out: &mut [f64]) {
        self.ensure_seeded();
        if self.mode != Mode::Stopped {
            self.mode = Mode::Stopped;
            for i in 0..self.len() {
                let m = measured.map_or(self.last[i], |m| if m[i].is_finite() { m[i].clamp(self.lo[i], self.hi[i]) } else { self.last[i] });
                self.target[i] = m;
            }
            self.emit(out, false);
            // The stop pose is the one just reached, not a target still to be approached.
            self.target.copy_from_slice(&self.last);
        }
        out.copy_from_slice(&self.last);
    }

    /// The command stream changed under the filter (a restarted sender, a sender clock
    /// step): while tracking, the next commands are reached with the resume blend from
    /// the current output again instead of being followed at once.
    pub fn rejoin(&mut self) {
        if self.mode == Mode::Track {
            self.mode = Mode::Resume;
            self.blend_t = 0.0;
            self.from.copy_from_slice(&self.last);
        }
    }

    /// Tracks `cmd` (from the seed, the hold pose or an e-stop with the resume blend).
    /// Writes the safe command to `out`.
    pub fn command(&mut self, cmd: &[f64], out: &mut [f64]) {
        assert_eq!(cmd.len(), self.len(), "command length");
        self.ensure_seeded();
        if cmd.iter().all(|v| v.is_finite()) {
            for i in 0..cmd.len() {
                let c = cmd[i].clamp(self.lo[i], self.hi[i]);
                if c != cmd[i] {
                    self.counters.limit_violations += 1;
                }
                self.last_safe_in[i] = c;
            }
        } else {
            self.counters.nan_commands += 1;
        }
        if self.join == Join::PlaceAtFirst {
            self.join = Join::Blend;
            self.mode = Mode::Track;
            self.last.copy_from_slice(&self.last_safe_in);
            self.target.copy_from_slice(&self.last_safe_in);
            out.copy_from_slice(&self.last);
            return;
        }
        if matches!(self.mode, Mode::ToHold | Mode::Idle | Mode::Stopped) {
            self.mode = Mode::Resume;
            self.blend_t = 0.0;
            self.from.copy_from_slice(&self.last);
        }
        if self.mode == Mode::Resume {
            self.blend_t += self.dt;
            let s = ease(self.blend_t / self.resume_s);
            for i in 0..self.len() {
                self.target[i] = self.from[i] + s * (self.last_safe_in[i] - self.from[i]);
            }
            if self.blend_t >= self.resume_s {
                self.mode = Mode::Track;
            }
        } else {
            self.target.copy_from_slice(&self.last_safe_in);
        }
        self.emit(out, true);
    }

    /// Moves toward the safe hold pose (a quintic blend from where the output was when
    /// the hold began). Writes the safe command to `out`.
    pub fn hold(&mut self, out: &mut [f64]) {
        self.ensure_seeded();
        if self.mode != Mode::ToHold {
            self.mode = Mode::ToHold;
            self.blend_t = 0.0;
            self.from.copy_from_slice(&self.last);
        }
        self.blend_t += self.dt;
        let s = ease(self.blend_t / self.hold_s);
        for i in 0..self.len() {
            self.target[i] = self.from[i] + s * (self.hold_pose[i] - self.from[i]);
        }
        self.emit(out, false);
    }

    /// Rate-limits the step toward `target`; `count` is false for the filter's own hold
    /// blend, whose limiting is not a violation by the command source.
    fn emit(&mut self, out: &mut [f64], count: bool) {
        for i in 0..self.len() {
            let limited = rate_limited(self.last[i], self.target[i], self.max_step[i]);
            if count && (self.target[i] - self.last[i]).abs() > self.max_step[i] {
                self.counters.rate_violations += 1;
            }
            self.last[i] = limited.clamp(self.lo[i], self.hi[i]);
        }
        out.copy_from_slice(&self.last);
    }
}
