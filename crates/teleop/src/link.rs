//! The link monitor: how fresh the input stream is, and how much residual authority
//! the loop may use. Live -> Stale when no frame has arrived for `stale_after_s` (the
//! last frame is held and authority fades linearly to 0 over `fade_s`) -> Lost past
//! `lost_after_s` (the robot moves smoothly to its safe hold pose) -> Live again once
//! `resume_frames` frames arrive without a stale gap (authority ramps back over
//! `ramp_up_s`). The monitor starts Lost: nothing has been received yet.

use bodyhand_fileio::InvalidSetting;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    pub stale_after_s: f64,
    pub fade_s: f64,
    pub lost_after_s: f64,
    pub ramp_up_s: f64,
    pub resume_frames: u32,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig { stale_after_s: 0.1, fade_s: 0.3, lost_after_s: 0.5, ramp_up_s: 0.5, resume_frames: 3 }
    }
}

impl LinkConfig {
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(InvalidSetting::new(format!("link.{name}"), v, "must be a positive number of seconds"))
            }
        };
        pos("stale_after_s", self.stale_after_s)?;
        pos("fade_s", self.fade_s)?;
        pos("lost_after_s", self.lost_after_s)?;
        pos("ramp_up_s", self.ramp_up_s)?;
        if self.lost_after_s <= self.stale_after_s {
            return Err(InvalidSetting::new(
                "link.lost_after_s",
                self.lost_after_s,
                format!("must exceed link.stale_after_s = {}", self.stale_after_s),
            ));
        }
        if self.resume_frames == 0 {
            return Err(InvalidSetting::new("link.resume_frames", self.resume_frames, "must be at least 1"));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LinkState {
    Live,
    Stale,
    Lost,
}

impl LinkState {
    pub fn name(self) -> &'static str {
        match self {
            LinkState::Live => "live",
            LinkState::Stale => "stale",
            LinkState::Lost => "lost",
        }
    }

    /// Wire code in the command stream.
    pub fn code(self) -> u8 {
        match self {
            LinkState::Live => 0,
            LinkState::Stale => 1,
            LinkState::Lost => 2,
        }
    }
}

/// Time spent in each state and transitions, since construction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LinkCounters {
    pub live_s: f64,
    pub stale_s: f64,
    pub lost_s: f64,
    pub to_stale: u64,
    pub to_lost: u64,
    pub to_live: u64,
}

#[derive(Debug, Clone)]
pub struct LinkMonitor {
    cfg: LinkConfig,
    state: LinkState,
    authority: f64,
    last_frame: Option<f64>,
    last_update: Option<f64>,
    /// Frames received since the last stale gap (for leaving Lost).
    run: u32,
    counters: LinkCounters,
}

impl LinkMonitor {
    pub fn new(cfg: LinkConfig) -> Result<LinkMonitor, InvalidSetting> {
        cfg.validate()?;
        Ok(LinkMonitor {
            cfg,
            state: LinkState::Lost,
            authority: 0.0,
            last_frame: None,
            last_update: None,
            run: 0,
            counters: LinkCounters::default(),
        })
    }

    pub fn state(&self) -> LinkState {
        self.state
    }

    /// Residual authority in [0, 1].
    pub fn authority(&self) -> f64 {
        self.authority
    }

    pub fn counters(&self) -> LinkCounters {
        self.counters
    }

    pub fn config(&self) -> &LinkConfig {
        &self.cfg
    }

    /// Seconds since the last frame (None before the first).
    pub fn since_last_frame(&self, now: f64) -> Option<f64> {
        self.last_frame.map(|t| now - t)
    }

    /// Updates the state at receiver time `now` (s, monotonic) given `frames` newly
    /// accepted since the last update. Returns the state before the update.
    pub fn update(&mut self, now: f64, frames: usize) -> LinkState {
        let before = self.state;
        let dt = self.last_update.map_or(0.0, |t| (now - t).max(0.0));
        self.last_update = Some(now);
        match self.state {
            LinkState::Live => self.counters.live_s += dt,
            LinkState::Stale => self.counters.stale_s += dt,
            LinkState::Lost => self.counters.lost_s += dt,
        }
        if frames > 0 {
            let gap_ok = self.last_frame.is_some_and(|t| now - t <= self.cfg.stale_after_s);
            self.run = if gap_ok { self.run.saturating_add(frames as u32) } else { frames as u32 };
            self.last_frame = Some(now);
        }
        let since = self.last_frame.map_or(f64::INFINITY, |t| now - t);
        self.state = match self.state {
            LinkState::Live | LinkState::Stale if since > self.cfg.lost_after_s => LinkState::Lost,
            LinkState::Live | LinkState::Stale if since > self.cfg.stale_after_s => LinkState::Stale,
            LinkState::Live | LinkState::Stale => LinkState::Live,
            LinkState::Lost if since <= self.cfg.stale_after_s && self.run >= self.cfg.resume_frames => LinkState::Live,
            LinkState::Lost => LinkState::Lost,
        };
        if self.state != before {
            match self.state {
                LinkState::Live => self.counters.to_live += 1,
                LinkState::Stale => self.counters.to_stale += 1,
                LinkState::Lost => self.counters.to_lost += 1,
            }
        }
        self.authority = match self.state {
            LinkState::Live => (self.authority + dt / self.cfg.ramp_up_s).min(1.0),
            LinkState::Stale => (self.authority - dt / self.cfg.fade_s).max(0.0),
            LinkState::Lost => 0.0,
        };
        before
    }
}
