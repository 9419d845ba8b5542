//! The receive buffer: accepted frames in arrival order of sequence number, resampled by
//! sender timestamp onto the 50 Hz control grid. Playback runs `lag_s` (~180 ms = 9
//! control frames) behind the newest packet, so at every tick a 25-frame window (15
//! past, current, 9 future) of canonical frames exists; window frames later than the
//! newest packet hold the newest frame, earlier than the oldest kept hold the oldest.
//!
//! The playback clock advances one control period per tick and is steered gently toward
//! `newest - lag_s`, so network jitter does not make the reference stutter; it resyncs
//! (jumps) forward only when it is more than `resync_s` behind (start, or a long
//! outage); it never runs backwards nor past the newest frame.
//! Nothing here allocates after construction.

use bodyhand_fileio::InvalidSetting;
use bodyhand_motion::canonical::HumanFrame;
use serde::{Deserialize, Serialize};

/// Control period and window layout (design.md §2.3, §10.2): 15 past frames, the
/// current one, 9 future frames.
pub use bodyhand_motion::timing::{CONTROL_DT, WINDOW_FUTURE, WINDOW_LEN, WINDOW_PAST};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BufferConfig {
    /// How far playback runs behind the newest packet (s); 9 control frames by default.
    pub lag_s: f64,
    /// Frames kept (must cover the window's past plus the lag at the input rate).
    pub capacity: usize,
    /// Fraction of the clock error corrected per tick.
    pub clock_gain: f64,
    /// Clock error (s) beyond which playback jumps to `newest - lag_s`.
    pub resync_s: f64,
}

impl Default for BufferConfig {
    fn default() -> Self {
        BufferConfig { lag_s: WINDOW_FUTURE as f64 * CONTROL_DT, capacity: 256, clock_gain: 0.03, resync_s: 0.5 }
    }
}

impl BufferConfig {
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        if !(self.lag_s.is_finite() && self.lag_s >= 0.0 && self.lag_s <= 2.0) {
            return Err(InvalidSetting::new("buffer.lag_s", self.lag_s, "must be in [0, 2] s"));
        }
        if !(8..=1 << 16).contains(&self.capacity) {
            return Err(InvalidSetting::new("buffer.capacity", self.capacity, "must be in [8, 65536]"));
        }
        if !(self.clock_gain.is_finite() && self.clock_gain > 0.0 && self.clock_gain <= 1.0) {
            return Err(InvalidSetting::new("buffer.clock_gain", self.clock_gain, "must be in (0, 1]"));
        }
        if !(self.resync_s.is_finite() && self.resync_s > 0.0) {
            return Err(InvalidSetting::new("buffer.resync_s", self.resync_s, "must be positive"));
        }
        Ok(())
    }
}

/// What became of a pushed frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PushOutcome {
    Accepted,
    /// Same sequence number as the newest accepted packet.
    Duplicate,
    /// Sequence number (or sender time) not newer than the newest accepted packet.
    OutOfOrder,
}

/// Counters since construction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct BufferCounters {
    pub accepted: u64,
    pub duplicates: u64,
    pub out_of_order: u64,
    /// Playback clock jumps (the first packet, and outages longer than `resync_s`).
    pub resyncs: u64,
    /// Window frames (over all ticks) later than the newest packet, filled by holding it.
    pub held_future_frames: u64,
}

/// RFC 1982 serial-number order for u32 sequence numbers (wraps after 2^32 packets).
pub fn seq_newer(a: u32, b: u32) -> bool {
    a != b && a.wrapping_sub(b) < 1 << 31
}

pub struct ReceiveBuffer {
    cfg: BufferConfig,
    times: Vec<f64>,
    frames: Vec<HumanFrame>,
    /// Physical index of the oldest kept frame, and how many are kept.
    start: usize,
    len: usize,
    newest_seq: Option<u32>,
    playback: Option<f64>,
    window: Vec<HumanFrame>,
    counters: BufferCounters,
}

impl ReceiveBuffer {
    /// `template` only initializes storage; it is never returned as data.
    pub fn new(cfg: BufferConfig, template: &HumanFrame) -> Result<ReceiveBuffer, InvalidSetting> {
        cfg.validate()?;
        Ok(ReceiveBuffer {
            times: vec![0.0; cfg.capacity],
            frames: vec![template.clone(); cfg.capacity],
            window: vec![template.clone(); WINDOW_LEN],
            cfg,
            start: 0,
            len: 0,
            newest_seq: None,
            playback: None,
            counters: BufferCounters::default(),
        })
    }

    pub fn config(&self) -> &BufferConfig {
        &self.cfg
    }

    pub fn counters(&self) -> BufferCounters {
        self.counters
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn phys(&self, i: usize) -> usize {
        (self.start + i) % self.cfg.capacity
    }

    /// Sender time of the newest accepted frame.
    pub fn newest_time(&self) -> Option<f64> {
        (self.len > 0).then(|| self.times[self.phys(self.len - 1)])
    }

    pub fn newest_seq(&self) -> Option<u32> {
        self.newest_seq
    }

    /// Sender time of the window's current frame (after the first `advance`).
    pub fn playback_time(&self) -> Option<f64> {
        self.playback
    }

    /// Offers one frame. Accepts it only when its sequence number is newer than every
    /// accepted one and its sender time is later.
    pub fn push(&mut self, seq: u32, time: f64, frame: &HumanFrame) -> PushOutcome {
        if let Some(newest) = self.newest_seq {
            if seq == newest {
                self.counters.duplicates += 1;
                return PushOutcome::Duplicate;
            }
            if !seq_newer(seq, newest) {
                self.counters.out_of_order += 1;
                return PushOutcome::OutOfOrder;
            }
        }
        if let Some(t) = self.newest_time() {
            // NaN times are rejected too.
            if time.partial_cmp(&t) != Some(std::cmp::Ordering::Greater) {
                self.counters.out_of_order += 1;
                return PushOutcome::OutOfOrder;
            }
        }
        let slot = if self.len < self.cfg.capacity {
            self.len += 1;
            self.phys(self.len - 1)
        } else {
            let s = self.start;
            self.start = (self.start + 1) % self.cfg.capacity;
            s
        };
        self.times[slot] = time;
        self.frames[slot].clone_from(frame);
        self.newest_seq = Some(seq);
        self.counters.accepted += 1;
        PushOutcome::Accepted
    }

    /// Forgets the sequence number and every kept frame, so that a restarted sender
    /// (sequence and clock from zero) is accepted. Called when the link is lost.
    pub fn reset_stream(&mut self) {
        self.newest_seq = None;
        self.len = 0;
        self.start = 0;
        self.playback = None;
    }

    /// Advances playback by one control period and rebuilds the window. `None` until
    /// a frame has been accepted.
    pub fn advance(&mut self) -> Option<&[HumanFrame]> {
        let newest = self.newest_time()?;
        let target = newest - self.cfg.lag_s;
        let t = match self.playback {
            // Never backwards; never past the newest frame (a stalled stream holds it).
            Some(t) if target - t <= self.cfg.resync_s => {
                let predicted = t + CONTROL_DT;
                (t + (CONTROL_DT + self.cfg.clock_gain * (target - predicted)).max(0.0)).min(newest.max(t))
            }
            _ => {
                self.counters.resyncs += 1;
                target
            }
        };
        self.playback = Some(t);
        for i in 0..WINDOW_LEN {
            let ti = t + (i as f64 - WINDOW_PAST as f64) * CONTROL_DT;
            if ti > newest {
                self.counters.held_future_frames += 1;
            }
            self.sample_into(ti, i);
        }
        Some(&self.window)
    }

    /// The window of the last `advance`.
    pub fn window(&self) -> &[HumanFrame] {
        &self.window
    }

    /// Index (logical) of the last kept frame with time <= t, if any.
    fn search(&self, t: f64) -> Option<usize> {
        if self.len == 0 || self.times[self.phys(0)] > t {
            return None;
        }
        let (mut lo, mut hi) = (0usize, self.len - 1);
        while lo < hi {
            let mid = (lo + hi).div_ceil(2);
            if self.times[self.phys(mid)] <= t {
                lo = mid;
            } else {
                hi = mid - 1;
            }
        }
        Some(lo)
    }

    fn sample_into(&mut self, t: f64, w: usize) {
        let (a, b, alpha) = match self.search(t) {
            None => (0, 0, 0.0),
            Some(i) if i + 1 >= self.len => (i, i, 0.0),
            Some(i) => {
                let (t0, t1) = (self.times[self.phys(i)], self.times[self.phys(i + 1)]);
                (i, i + 1, ((t - t0) / (t1 - t0)).clamp(0.0, 1.0))
            }
        };
        let (pa, pb) = (self.phys(a), self.phys(b));
        let out = &mut self.window[w];
        if pa == pb || alpha == 0.0 {
            out.clone_from(&self.frames[pa]);
            return;
        }
        bodyhand_motion::ops::interpolate_into(&self.frames[pa], &self.frames[pb], alpha, out);
    }
}
