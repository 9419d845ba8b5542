//! The 50 Hz teleop loop. Each tick: drain every pending datagram from a non-blocking
//! UDP socket (decode, convert, push into the receive buffer), update the link monitor,
//! advance the buffer to get the 25-frame window, ask the command source for merged
//! joint targets (with the monitor's residual authority), pass them through the safety
//! filter (or move to the safe hold pose when the link is lost), and hand the result to
//! the sink. Nothing in a tick blocks on the network or allocates.
//!
//! Latency is measured per tick from the start of the socket drain (when this tick's
//! packets become visible to the loop) to the command leaving through the sink; a
//! packet also waits up to one period in the socket before the drain. A deadline miss
//! is a tick whose command left more than one period after its scheduled start.

use crate::buffer::{PushOutcome, ReceiveBuffer, CONTROL_DT, WINDOW_LEN};
use crate::command_stream::{CommandOut, CommandSender};
use crate::config::TeleopConfig;
use crate::convert::XrToCanonical;
use crate::latency::{LatencyHistogram, LatencySummary};
use crate::link::{LinkCounters, LinkMonitor, LinkState};
use crate::protocol::{decode_into, XrPacket};
use crate::safety::SafetyFilter;
use bodyhand_motion::canonical::HumanFrame;
use bodyhand_plant::control::{ReferenceWindow, RobotState};
use serde::Serialize;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Produces the merged command vector (joint position targets, rad, the profile's body
/// joints then hand joints) for the current frame of `window` (25 canonical frames at
/// 50 Hz: 15 past, current, 9 future). `authority` in [0, 1] scales the residual's
/// authority (0: nominal commands only); `state` is the robot's latest measured state,
/// if the sink reports one.
pub trait CommandSource {
    fn tick(&mut self, window: &[HumanFrame], authority: f64, state: Option<&RobotState>, out: &mut [f64]);

    /// The reference window of the last tick (the simulated plant anchors its harness
    /// to it and scores against it).
    fn reference(&self) -> Option<&dyn ReferenceWindow> {
        None
    }
}

/// Where each tick's safe command goes (a plant, or a robot through the network), and
/// where the robot's state comes back from. Must not block.
pub trait CommandSink {
    /// `reference`: the source's reference window when the source ran this tick (None
    /// on hold ticks).
    fn send(&mut self, cmd: &CommandOut<'_>, reference: Option<&dyn ReferenceWindow>);

    /// Reads what state arrived since the last call: Some(true) when a new state did,
    /// None for a sink with no state channel (the source then runs without a state and
    /// with no residual).
    fn poll_state(&mut self) -> Option<bool> {
        None
    }

    /// The robot's latest state (None: never received).
    fn state(&self) -> Option<&RobotState> {
        None
    }
}

impl CommandSink for CommandSender {
    fn send(&mut self, cmd: &CommandOut<'_>, _reference: Option<&dyn ReferenceWindow>) {
        CommandSender::send(self, cmd);
    }
}

/// Receive-side counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ReceiveCounters {
    pub datagrams: u64,
    pub accepted: u64,
    /// Undecodable datagrams (wrong magic/version, truncated, non-finite, ...).
    pub malformed: u64,
    pub duplicates: u64,
    pub out_of_order: u64,
    /// Valid packets without a body section (no frame can be formed).
    pub no_body: u64,
    /// Sequence numbers skipped between accepted packets (lost on the way).
    pub missing: u64,
}

impl ReceiveCounters {
    /// Datagrams that arrived but did not become frames.
    pub fn dropped(&self) -> u64 {
        self.malformed + self.duplicates + self.out_of_order + self.no_body
    }
}

/// What one tick did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickReport {
    pub state: LinkState,
    pub authority: f64,
    /// Frames accepted this tick.
    pub frames: usize,
    /// The command came from the source (false: safe hold).
    pub tracking: bool,
    /// Seconds from the start of the drain to the command leaving.
    pub latency_s: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct RuntimeReport {
    pub ticks: u64,
    pub deadline_misses: u64,
    /// Ticks skipped after an overrun so the loop stays on the 50 Hz grid.
    pub skipped_ticks: u64,
    pub duration_s: f64,
    pub packets_received: u64,
    pub packets_accepted: u64,
    pub packets_dropped: u64,
    pub packets_malformed: u64,
    pub packets_duplicate: u64,
    pub packets_out_of_order: u64,
    pub packets_no_body: u64,
    pub packets_missing: u64,
    pub limit_violations: u64,
    pub rate_violations: u64,
    pub nan_commands: u64,
    pub hold_ticks: u64,
    pub held_future_frames: u64,
    pub playback_resyncs: u64,
    pub latency: LatencySummary,
    pub link: LinkCounters,
    /// The robot-state link: residual authority also fades when the state goes stale.
    pub state_link: LinkCounters,
    pub final_state: LinkState,
}

pub struct Runtime {
    cfg: TeleopConfig,
    socket: UdpSocket,
    datagram: Vec<u8>,
    packet: XrPacket,
    frame: HumanFrame,
    conv: XrToCanonical,
    buffer: ReceiveBuffer,
    link: LinkMonitor,
    /// Freshness of the robot's state (same thresholds as the input link).
    state_link: LinkMonitor,
    safety: SafetyFilter,
    raw: Vec<f64>,
    safe: Vec<f64>,
    latency: LatencyHistogram,
    rx: ReceiveCounters,
    ticks: u64,
    deadline_misses: u64,
    skipped_ticks: u64,
    hold_ticks: u64,
    seq_out: u32,
    start: Instant,
    ever_live: bool,
    lost_since: Option<f64>,
    /// Link clock (s since start) of the last tick.
    last_tick: f64,
}

impl Runtime {
    /// Binds `listen` (non-blocking). `template` only initializes frame storage.
    pub fn bind(listen: SocketAddr, cfg: TeleopConfig, safety: SafetyFilter, template: &HumanFrame) -> anyhow::Result<Runtime> {
        cfg.validate().map_err(anyhow::Error::msg)?;
        let socket = UdpSocket::bind(listen).map_err(|e| anyhow::anyhow!("cannot listen on udp://{listen}: {e}"))?;
        socket.set_nonblocking(true)?;
        let buffer = ReceiveBuffer::new(cfg.buffer.clone(), template).map_err(anyhow::Error::msg)?;
        let link = LinkMonitor::new(cfg.link.clone()).map_err(anyhow::Error::msg)?;
        let state_link = LinkMonitor::new(cfg.link.clone()).map_err(anyhow::Error::msg)?;
        let n = safety.len();
        let hold = safety.hold_pose().to_vec();
        Ok(Runtime {
            cfg,
            socket,
            // The largest UDP payload: oversized datagrams are then seen whole and rejected.
            datagram: vec![0u8; 65536],
            packet: XrPacket::default(),
            frame: template.clone(),
            conv: XrToCanonical::new(),
            buffer,
            link,
            state_link,
            safety,
            raw: hold.clone(),
            safe: vec![0.0; n],
            latency: LatencyHistogram::default(),
            rx: ReceiveCounters::default(),
            ticks: 0,
            deadline_misses: 0,
            skipped_ticks: 0,
            hold_ticks: 0,
            seq_out: 0,
            start: Instant::now(),
            ever_live: false,
            lost_since: None,
            last_tick: 0.0,
        })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    pub fn state(&self) -> LinkState {
        self.link.state()
    }

    /// The last safe command.
    pub fn command(&self) -> &[f64] {
        &self.safe
    }

    pub fn window(&self) -> &[HumanFrame] {
        self.buffer.window()
    }

    pub fn buffer(&self) -> &ReceiveBuffer {
        &self.buffer
    }

    pub fn link(&self) -> &LinkMonitor {
        &self.link
    }

    pub fn receive_counters(&self) -> ReceiveCounters {
        self.rx
    }

    fn drain(&mut self) -> usize {
        let mut frames = 0;
        for _ in 0..self.cfg.loop_.max_datagrams_per_tick {
            let n = match self.socket.recv_from(&mut self.datagram) {
                Ok((n, _)) => n,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                // ICMP errors surfaced on UDP sockets (e.g. connection refused) carry no data.
                Err(_) => continue,
            };
            self.rx.datagrams += 1;
            if decode_into(&self.datagram[..n], &mut self.packet).is_err() {
                self.rx.malformed += 1;
                continue;
            }
            let newest = self.buffer.newest_seq();
            if self.conv.convert(&self.packet, &mut self.frame).is_none() {
                self.rx.no_body += 1;
                continue;
            }
            match self.buffer.push(self.packet.seq, self.packet.time, &self.frame) {
                PushOutcome::Accepted => {
                    self.rx.accepted += 1;
                    if let Some(prev) = newest {
                        self.rx.missing += (self.packet.seq.wrapping_sub(prev) as u64).saturating_sub(1);
                    }
                    frames += 1;
                }
                PushOutcome::Duplicate => self.rx.duplicates += 1,
                PushOutcome::OutOfOrder => self.rx.out_of_order += 1,
            }
        }
        frames
    }

    /// The first live command goes out as is, with no blend from the hold pose: for a
    /// simulated robot that is placed at the operator's first pose (see
    /// [`SafetyFilter::join_first_command`]).
    pub fn join_first_command(&mut self) {
        self.safety.join_first_command();
    }

    /// Runs one control tick now.
    pub fn tick(&mut self, source: &mut dyn CommandSource, sink: &mut dyn CommandSink) -> TickReport {
        self.tick_at(Instant::now(), source, sink)
    }

    /// Runs one control tick with the link monitor's clock at `at` (tests and replays
    /// of recorded timing drive the clock; the loop passes the current time).
    pub fn tick_at(&mut self, at: Instant, source: &mut dyn CommandSource, sink: &mut dyn CommandSink) -> TickReport {
        let t0 = Instant::now();
        let frames = self.drain();
        let now = at.saturating_duration_since(self.start).as_secs_f64();
        self.last_tick = now;
        let before = self.link.update(now, frames);
        let state = self.link.state();
        if state == LinkState::Lost && before != LinkState::Lost {
            // A sender that restarts (sequence and clock from zero) must be accepted.
            self.buffer.reset_stream();
        }
        match state {
            LinkState::Live => {
                self.ever_live = true;
                self.lost_since = None;
            }
            LinkState::Lost => {
                self.lost_since.get_or_insert(now);
            }
            LinkState::Stale => {}
        }
        // The residual reads the robot's state: without a fresh one it fades out too.
        let authority = match sink.poll_state() {
            Some(fresh) => {
                self.state_link.update(now, fresh as usize);
                self.link.authority().min(self.state_link.authority())
            }
            None => self.link.authority(),
        };
        let window = if state == LinkState::Lost { None } else { self.buffer.advance() };
        let tracking = match window {
            Some(w) => {
                debug_assert_eq!(w.len(), WINDOW_LEN);
                source.tick(w, authority, sink.state(), &mut self.raw);
                self.safety.command(&self.raw, &mut self.safe);
                true
            }
            None => {
                self.safety.hold(&mut self.safe);
                self.hold_ticks += 1;
                false
            }
        };
        let out = CommandOut { seq: self.seq_out, time: now, state: state.code(), tracking: self.safety.tracking(), authority: authority as f32, targets: &self.safe };
        sink.send(&out, if tracking { source.reference() } else { None });
        self.seq_out = self.seq_out.wrapping_add(1);
        self.ticks += 1;
        let latency_s = t0.elapsed().as_secs_f64();
        self.latency.record(latency_s);
        TickReport { state, authority, frames, tracking, latency_s }
    }

    /// True once the stream was live and has now been lost for `loop.stream_end_s`
    /// (by the clock of the last tick).
    pub fn stream_ended(&self) -> bool {
        let end = self.cfg.loop_.stream_end_s;
        end > 0.0 && self.ever_live && self.lost_since.is_some_and(|t| self.last_tick - t >= end)
    }

    /// Runs ticks on the 50 Hz grid until `stop` is set, `duration_s` has passed, or
    /// the stream has ended.
    pub fn run(&mut self, source: &mut dyn CommandSource, sink: &mut dyn CommandSink, stop: &AtomicBool, duration_s: Option<f64>) -> RuntimeReport {
        let period = Duration::from_secs_f64(CONTROL_DT);
        let begin = Instant::now();
        let mut next = begin;
        loop {
            if stop.load(Ordering::Relaxed) || duration_s.is_some_and(|d| begin.elapsed().as_secs_f64() >= d) || self.stream_ended() {
                break;
            }
            let scheduled = next;
            self.tick(source, sink);
            let done = Instant::now();
            if done > scheduled + period {
                self.deadline_misses += 1;
            }
            next += period;
            if done > next {
                let behind = ((done - next).as_secs_f64() / CONTROL_DT).floor() as u32 + 1;
                self.skipped_ticks += behind as u64;
                next += period * behind;
            }
            let now = Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            }
        }
        self.report()
    }

    pub fn report(&self) -> RuntimeReport {
        let s = self.safety.counters();
        let b = self.buffer.counters();
        RuntimeReport {
            ticks: self.ticks,
            deadline_misses: self.deadline_misses,
            skipped_ticks: self.skipped_ticks,
            duration_s: self.start.elapsed().as_secs_f64(),
            packets_received: self.rx.datagrams,
            packets_accepted: self.rx.accepted,
            packets_dropped: self.rx.dropped(),
            packets_malformed: self.rx.malformed,
            packets_duplicate: self.rx.duplicates,
            packets_out_of_order: self.rx.out_of_order,
            packets_no_body: self.rx.no_body,
            packets_missing: self.rx.missing,
            limit_violations: s.limit_violations,
            rate_violations: s.rate_violations,
            nan_commands: s.nan_commands,
            hold_ticks: self.hold_ticks,
            held_future_frames: b.held_future_frames,
            playback_resyncs: b.resyncs,
            latency: self.latency.summary(),
            link: self.link.counters(),
            state_link: self.state_link.counters(),
            final_state: self.link.state(),
        }
    }
}
