//! Streaming a recorded clip as XR packets in real time, as a headset would, with
//! optional seeded packet loss and jitter (each packet delayed by a uniform random
//! amount, which reorders packets when the jitter exceeds the packet interval).
//! Sender timestamps are the nominal sample times on the sender's clock (clip time
//! divided by the speed factor); sequence numbers count every sample, dropped or not.
//! Every packet carries the replay's stream id and operator mode, and is signed when a
//! link key is given.

use crate::auth::LinkKey;
use crate::convert::CanonicalToXr;
use crate::protocol::{encode_into, OperatorMode, XrPacket, MAX_PACKET_BYTES};
use bodyhand_fileio::InvalidSetting;
use bodyhand_motion::canonical::HumanClip;
use bodyhand_motion::ops::sample;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Packet rate (Hz).
    pub rate_hz: f64,
    /// Probability that a packet is dropped.
    pub drop: f64,
    /// Largest extra delay (s) per packet, uniform in [0, jitter_s].
    pub jitter_s: f64,
    pub seed: u64,
    /// Playback speed (2 = twice as fast).
    pub speed: f64,
    /// The stream id every packet carries (a restarted sender must use a newer one).
    pub stream_id: u32,
    /// The operator mode every packet carries.
    pub mode: OperatorMode,
    /// Signs every packet.
    pub key: Option<LinkKey>,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions { rate_hz: 60.0, drop: 0.0, jitter_s: 0.0, seed: 0, speed: 1.0, stream_id: 0, mode: OperatorMode::Engaged, key: None }
    }
}

impl ReplayOptions {
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return Err(InvalidSetting::new("packet rate (Hz)", self.rate_hz, "must be in (0, 1000]"));
        }
        if !(self.drop.is_finite() && (0.0..1.0).contains(&self.drop)) {
            return Err(InvalidSetting::new("drop probability", self.drop, "must be in [0, 1)"));
        }
        if !(self.jitter_s.is_finite() && (0.0..=1.0).contains(&self.jitter_s)) {
            return Err(InvalidSetting::new("jitter (s)", self.jitter_s, "must be in [0, 1]"));
        }
        if !(self.speed.is_finite() && self.speed > 0.0 && self.speed <= 100.0) {
            return Err(InvalidSetting::new("speed", self.speed, "must be in (0, 100]"));
        }
        Ok(())
    }
}

/// Why a clip cannot be replayed with the given options.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Setting(#[from] InvalidSetting),
    #[error("clip {clip} has no frames")]
    NoFrames { clip: String },
    #[error("clip {clip} is too long to stream ({packets} packets; sequence numbers are 32-bit)")]
    TooLong { clip: String, packets: usize },
}

/// One planned datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedPacket {
    pub seq: u32,
    /// Clip time of the sample (s).
    pub clip_time: f64,
    /// Sender timestamp written into the packet (s).
    pub stamp: f64,
    /// When it leaves, relative to the replay start (s).
    pub send_at: f64,
}

/// The send schedule of a clip: what is sent when (in send order), and what is dropped.
#[derive(Debug, Clone)]
pub struct ReplayPlan {
    pub packets: Vec<PlannedPacket>,
    pub samples: usize,
    pub dropped: usize,
    /// Packets that leave after one with a higher sequence number.
    pub reordered: usize,
}

impl ReplayPlan {
    pub fn new(clip: &HumanClip, opts: &ReplayOptions) -> Result<ReplayPlan, ReplayError> {
        opts.validate()?;
        if clip.frames.is_empty() {
            return Err(ReplayError::NoFrames { clip: clip.name.clone() });
        }
        let samples = (clip.duration() * opts.rate_hz + 1e-6).floor() as usize + 1;
        if samples > u32::MAX as usize {
            return Err(ReplayError::TooLong { clip: clip.name.clone(), packets: samples });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
        let mut packets = Vec::with_capacity(samples);
        let mut dropped = 0;
        for k in 0..samples {
            let clip_time = k as f64 / opts.rate_hz;
            let stamp = clip_time / opts.speed;
            // Both draws always happen so that the jitter of a packet does not depend on
            // whether earlier ones were dropped.
            let lost = rng.gen::<f64>() < opts.drop;
            let delay = rng.gen::<f64>() * opts.jitter_s;
            if lost {
                dropped += 1;
                continue;
            }
            packets.push(PlannedPacket { seq: k as u32, clip_time, stamp, send_at: stamp + delay });
        }
        packets.sort_by(|a, b| a.send_at.total_cmp(&b.send_at).then(a.seq.cmp(&b.seq)));
        let mut max_seq = None;
        let mut reordered = 0;
        for p in &packets {
            if max_seq.is_some_and(|m| p.seq < m) {
                reordered += 1;
            }
            max_seq = Some(max_seq.map_or(p.seq, |m: u32| m.max(p.seq)));
        }
        Ok(ReplayPlan { packets, samples, dropped, reordered })
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Samples of the clip at the packet rate.
    pub samples: usize,
    pub sent: usize,
    pub dropped: usize,
    pub reordered: usize,
    pub send_errors: usize,
    /// Wall time of the replay (s).
    pub duration_s: f64,
    /// True when stopped before the end.
    pub interrupted: bool,
}

/// Shared with the thread running [`replay`]: a stop request, and progress.
#[derive(Debug, Default)]
pub struct ReplayControl {
    pub stop: AtomicBool,
    /// Packets sent so far.
    pub sent: AtomicUsize,
}

/// Streams `clip` to `to` in real time (blocking; run it on its own thread). Stops
/// early when `control.stop` becomes true.
pub fn replay(clip: &HumanClip, to: SocketAddr, opts: &ReplayOptions, control: &ReplayControl) -> std::io::Result<ReplayReport> {
    let stop = &control.stop;
    let plan = ReplayPlan::new(clip, opts).map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    let bind: SocketAddr = if to.is_ipv4() { "0.0.0.0:0".parse().expect("literal") } else { "[::]:0".parse().expect("literal") };
    let socket = UdpSocket::bind(bind)?;
    let conv = CanonicalToXr::new();
    let mut packet = XrPacket { stream_id: opts.stream_id, mode: opts.mode, ..XrPacket::default() };
    let mut buf = vec![0u8; MAX_PACKET_BYTES];
    let mut report = ReplayReport { samples: plan.samples, dropped: plan.dropped, reordered: plan.reordered, ..Default::default() };
    let start = Instant::now();
    for p in &plan.packets {
        let due = start + Duration::from_secs_f64(p.send_at);
        loop {
            if stop.load(Ordering::Relaxed) {
                report.interrupted = true;
                report.duration_s = start.elapsed().as_secs_f64();
                return Ok(report);
            }
            let now = Instant::now();
            if now >= due {
                break;
            }
            // Short sleeps keep the stop flag responsive.
            std::thread::sleep((due - now).min(Duration::from_millis(5)));
        }
        let frame = sample(clip, p.clip_time);
        conv.convert(&frame, p.seq, p.stamp, &mut packet);
        let n = encode_into(&packet, opts.key.as_ref(), &mut buf);
        match socket.send_to(&buf[..n], to) {
            Ok(_) => {
                report.sent += 1;
                control.sent.store(report.sent, Ordering::Relaxed);
            }
            Err(_) => report.send_errors += 1,
        }
    }
    report.duration_s = start.elapsed().as_secs_f64();
    Ok(report)
}
