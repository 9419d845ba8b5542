//! The 50 Hz teleop loop. Each tick: apply the local engage / disengage / e-stop
//! requests ([`LocalControl`]), drain the pending datagrams from a non-blocking UDP
//! socket (a bounded number per tick) and admit only the operator's (a valid tag with a
//! link key, else the first sender's address; newer than the last accepted packet in
//! (stream id, sequence) order; a plausible human pose), act on changes of the
//! operator's mode byte, convert and push the frames into the receive buffer, update the
//! link monitor, advance the buffer to get the 25-frame window, ask the command source
//! for merged joint targets (with the residual authority the link, the robot's state and
//! the engagement allow), pass them through the safety filter (or hold: the hold pose
//! when disengaged or lost, the measured pose when e-stopped), and hand the result to
//! the sink. Nothing in a tick blocks on the network or allocates.
//!
//! Engagement: Idle (never engaged: the robot is held where it stood) -> Engaged (a
//! rate-limited blend from where the output is, residual authority ramping from 0) ->
//! Disengaged (blend to the hold pose) -> Engaged ...; an e-stop from any state holds
//! the measured pose at once and only an engage leaves it. Every transition is kept in
//! the report (and passed to [`Runtime::on_transition`]).
//!
//! Latency is measured per tick from the start of the socket drain (when this tick's
//! packets become visible to the loop) to the command leaving through the sink; a
//! packet also waits up to one period in the socket before the drain. A deadline miss
//! is a tick whose command left more than one period after its scheduled start.

use crate::auth::{Authentication, Order, StreamOrder};
use crate::buffer::{PushOutcome, ReceiveBuffer, CONTROL_DT, WINDOW_LEN};
use crate::command_stream::{CommandOut, CommandSender};
use crate::config::TeleopConfig;
use crate::convert::XrToCanonical;
use crate::latency::{LatencyHistogram, LatencySummary};
use crate::link::{LinkCounters, LinkMonitor, LinkState};
use crate::protocol::{check_plausible, decode_into, OperatorMode, XrPacket};
use crate::safety::SafetyFilter;
use bodyhand_fileio::InvalidSetting;
use bodyhand_motion::canonical::HumanFrame;
use bodyhand_plant::control::{ReferenceWindow, RobotState};
use serde::Serialize;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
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

/// Receive-side counters; every datagram read is accepted or rejected for one reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ReceiveCounters {
    pub datagrams: u64,
    pub accepted: u64,
    /// Undecodable datagrams (wrong magic/version, truncated, non-finite, ...).
    pub malformed: u64,
    /// With a link key: no tag, or one that does not verify.
    pub bad_mac: u64,
    /// Without a key: from another address than the first sender's.
    pub wrong_peer: u64,
    pub duplicates: u64,
    /// An older sequence number (late, or a replayed capture) in the current stream.
    pub out_of_order: u64,
    /// An older stream id than the current one (a replayed earlier session).
    pub old_stream: u64,
    /// Poses outside a plausible human workspace (`[input]`).
    pub implausible: u64,
    /// Valid packets without a body section (no frame can be formed).
    pub no_body: u64,
    /// Read and dropped unchecked past the per-tick budget during a flood.
    pub flood_overflow: u64,
    /// Sequence numbers skipped between accepted packets (lost on the way).
    pub missing: u64,
    /// Accepted packets that started a new stream id (a restarted sender).
    pub stream_restarts: u64,
    /// Accepted packets whose sender time stepped back within a stream.
    pub clock_steps: u64,
}

impl ReceiveCounters {
    /// Datagrams that arrived but did not become frames.
    pub fn dropped(&self) -> u64 {
        self.malformed
            + self.bad_mac
            + self.wrong_peer
            + self.duplicates
            + self.out_of_order
            + self.old_stream
            + self.implausible
            + self.no_body
            + self.flood_overflow
    }

    /// The rejections by reason (the `--json` `rejected` object).
    pub fn rejected(&self) -> Rejections {
        Rejections {
            malformed: self.malformed,
            bad_mac: self.bad_mac,
            wrong_peer: self.wrong_peer,
            duplicate: self.duplicates,
            out_of_order: self.out_of_order,
            old_stream: self.old_stream,
            implausible: self.implausible,
            no_body: self.no_body,
            flood_overflow: self.flood_overflow,
        }
    }
}

/// Rejected operator datagrams by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Rejections {
    pub malformed: u64,
    pub bad_mac: u64,
    pub wrong_peer: u64,
    pub duplicate: u64,
    pub out_of_order: u64,
    pub old_stream: u64,
    pub implausible: u64,
    pub no_body: u64,
    pub flood_overflow: u64,
}

/// Whether the operator has the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Engagement {
    /// Never engaged: held where the robot stood when the loop started.
    Idle,
    Engaged,
    /// Blending to / at the hold pose.
    Disengaged,
    /// Holding the pose the robot was stopped at, residual off, until an engage.
    EStopped,
}

impl Engagement {
    pub fn name(self) -> &'static str {
        match self {
            Engagement::Idle => "idle",
            Engagement::Engaged => "engaged",
            Engagement::Disengaged => "disengaged",
            Engagement::EStopped => "estopped",
        }
    }
}

/// A request to change the engagement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EngageRequest {
    Engage,
    Disengage,
    EStop,
}

impl EngageRequest {
    fn of_mode(m: OperatorMode) -> EngageRequest {
        match m {
            OperatorMode::Engaged => EngageRequest::Engage,
            OperatorMode::Disengaged => EngageRequest::Disengage,
            OperatorMode::EStop => EngageRequest::EStop,
        }
    }
}

/// Who asked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RequestSource {
    /// The mode byte of an accepted operator packet changed.
    Operator,
    /// The runtime's side ([`LocalControl`]: a signal, a key, a test).
    Local,
}

/// One engagement change.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Transition {
    pub tick: u64,
    /// Link clock (s since the loop started).
    pub time_s: f64,
    pub from: Engagement,
    pub to: Engagement,
    pub by: RequestSource,
}

/// The runtime side's engage / disengage / e-stop requests, settable from any thread or
/// a signal handler (each flag is an `Arc<AtomicBool>`, as `signal_hook::flag` takes);
/// the loop reads them at the start of each tick, e-stop first.
#[derive(Debug, Clone, Default)]
pub struct LocalControl {
    pub engage: Arc<AtomicBool>,
    pub disengage: Arc<AtomicBool>,
    pub estop: Arc<AtomicBool>,
}

impl LocalControl {
    pub fn request(&self, r: EngageRequest) {
        match r {
            EngageRequest::Engage => &self.engage,
            EngageRequest::Disengage => &self.disengage,
            EngageRequest::EStop => &self.estop,
        }
        .store(true, Ordering::SeqCst);
    }
}

/// Transitions kept in the report (later ones are counted only).
pub const MAX_TRANSITIONS_KEPT: usize = 1024;

/// What one tick did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickReport {
    pub state: LinkState,
    pub engagement: Engagement,
    pub authority: f64,
    /// Frames accepted this tick.
    pub frames: usize,
    /// The command came from the source (false: safe hold).
    pub tracking: bool,
    /// The command carried targets (false: the robot's pose is not known yet).
    pub targets: bool,
    /// Seconds from the start of the drain to the command leaving.
    pub latency_s: f64,
}

/// What paces the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TickClock {
    /// The 50 Hz wall-clock grid: a tick that overruns is counted, and the ticks it ran
    /// into are skipped so the loop stays on the grid. What a robot is driven by.
    #[default]
    Wall,
    /// The operator's stream: a tick for every frame that arrives (or, once the stream has
    /// stopped, every 20 ms), on a link clock that advances 20 ms per tick, and never
    /// faster than the 50 Hz grid. A stall of this machine or of the sender delays ticks
    /// instead of skipping them, so a replayed clip is run by the same ticks however loaded
    /// the machine is; the loop then runs behind the stream by the stalls.
    Stream,
}

/// How long the stream clock waits for a frame while the stream flows, before it ticks
/// without one (a lost packet, or the stream's end).
const STREAM_PATIENCE: Duration = Duration::from_secs(1);

#[derive(Debug, Clone, Serialize)]
pub struct RuntimeReport {
    /// What paced the loop.
    pub clock: TickClock,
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
    /// Every rejected datagram by reason.
    pub rejected: Rejections,
    pub stream_restarts: u64,
    pub clock_steps: u64,
    /// True with a link key; false: first sender's address only.
    pub authenticated: bool,
    /// The operator's address (the first accepted sender's).
    pub peer: Option<SocketAddr>,
    /// Command datagrams handed to the sink, and those that carried targets.
    pub commands: u64,
    pub commands_with_targets: u64,
    /// Sent commands that moved a joint further than its rate limit from the previous
    /// sent command (an independent check of the filter's output; 0). The `--sim`
    /// plant's placement at the operator's first pose is not counted.
    pub commands_out_of_rate: u64,
    pub limit_violations: u64,
    /// Joint values the source asked to move faster than the rate limit (limited).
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
    pub engagement: Engagement,
    pub transitions: Vec<Transition>,
    pub transitions_total: u64,
    pub engaged_ticks: u64,
    pub estop_ticks: u64,
}

pub struct Runtime {
    cfg: TeleopConfig,
    socket: UdpSocket,
    auth: Authentication,
    /// The first accepted sender (the only one believed without a key).
    peer: Option<SocketAddr>,
    order: StreamOrder,
    operator_mode: Option<OperatorMode>,
    engagement: Engagement,
    /// An e-stop arrived this tick: a later engage in the same tick is ignored.
    estop_this_tick: bool,
    local: LocalControl,
    transitions: Vec<Transition>,
    transitions_total: u64,
    on_transition: Option<Box<dyn FnMut(&Transition)>>,
    /// Residual authority the engagement allows: 0 unless engaged, then ramping.
    engage_authority: f64,
    measured: Vec<f64>,
    prev_sent: Vec<f64>,
    have_prev_sent: bool,
    commands: u64,
    commands_with_targets: u64,
    commands_out_of_rate: u64,
    engaged_ticks: u64,
    estop_ticks: u64,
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
    clock: TickClock,
    /// This tick's answer of the sink's state channel (None: the sink has none).
    state_fresh: Option<bool>,
    /// Frames accepted while the stream clock waited, counted into the next tick.
    pending_frames: usize,
    /// Ticks since the first accepted frame (the stream clock keeps one per frame).
    paced_ticks: u64,
}

/// Why [`Runtime::bind`] could not start a runtime.
#[derive(Debug, thiserror::Error)]
pub enum BindError {
    /// The teleop config does not hold together.
    #[error(transparent)]
    Config(#[from] InvalidSetting),
    #[error("cannot listen on udp://{listen}: {error}")]
    Listen { listen: SocketAddr, error: std::io::Error },
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

impl Runtime {
    /// Binds `listen` (non-blocking); operator packets are believed as `auth` says.
    /// `template` only initializes frame storage.
    pub fn bind(
        listen: SocketAddr,
        cfg: TeleopConfig,
        safety: SafetyFilter,
        template: &HumanFrame,
        auth: Authentication,
    ) -> Result<Runtime, BindError> {
        cfg.validate()?;
        let socket = UdpSocket::bind(listen).map_err(|error| BindError::Listen { listen, error })?;
        socket.set_nonblocking(true)?;
        let buffer = ReceiveBuffer::new(cfg.buffer.clone(), template)?;
        let link = LinkMonitor::new(cfg.link.clone())?;
        let state_link = LinkMonitor::new(cfg.link.clone())?;
        let n = safety.len();
        let hold = safety.hold_pose().to_vec();
        Ok(Runtime {
            cfg,
            socket,
            auth,
            peer: None,
            order: StreamOrder::default(),
            operator_mode: None,
            engagement: Engagement::Idle,
            estop_this_tick: false,
            local: LocalControl::default(),
            transitions: Vec::with_capacity(MAX_TRANSITIONS_KEPT),
            transitions_total: 0,
            on_transition: None,
            engage_authority: 0.0,
            measured: vec![0.0; n],
            prev_sent: vec![0.0; n],
            have_prev_sent: false,
            commands: 0,
            commands_with_targets: 0,
            commands_out_of_rate: 0,
            engaged_ticks: 0,
            estop_ticks: 0,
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
            clock: TickClock::Wall,
            state_fresh: None,
            pending_frames: 0,
            paced_ticks: 0,
        })
    }

    /// Paces [`Runtime::run`] by `clock` (default: the wall clock).
    pub fn set_clock(&mut self, clock: TickClock) {
        self.clock = clock;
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

    pub fn engagement(&self) -> Engagement {
        self.engagement
    }

    /// Handles for requesting engage / disengage / e-stop from outside the loop.
    pub fn local_control(&self) -> LocalControl {
        self.local.clone()
    }

    /// Called at every engagement transition (as it happens, on the loop's thread).
    pub fn on_transition(&mut self, f: impl FnMut(&Transition) + 'static) {
        self.on_transition = Some(Box::new(f));
    }

    pub fn safety(&self) -> &SafetyFilter {
        &self.safety
    }

    fn request(&mut self, r: EngageRequest, by: RequestSource) {
        use Engagement::*;
        let to = match (self.engagement, r) {
            // An e-stop wins over an engage in the same tick; only a later one re-engages.
            (EStopped, EngageRequest::Engage) if self.estop_this_tick => return,
            (EStopped, EngageRequest::Engage) => Engaged,
            // Nothing but an engage leaves an e-stop (a disengage would move the robot).
            (EStopped, _) => return,
            (_, EngageRequest::EStop) => EStopped,
            (Engaged, EngageRequest::Engage) => return,
            (Idle | Disengaged, EngageRequest::Engage) => Engaged,
            (Engaged, EngageRequest::Disengage) => Disengaged,
            (Idle | Disengaged, EngageRequest::Disengage) => return,
        };
        if to == EStopped {
            self.estop_this_tick = true;
        }
        let t = Transition { tick: self.ticks, time_s: self.last_tick, from: self.engagement, to, by };
        self.engagement = to;
        self.transitions_total += 1;
        if self.transitions.len() < MAX_TRANSITIONS_KEPT {
            self.transitions.push(t);
        }
        if let Some(f) = &mut self.on_transition {
            f(&t);
        }
    }

    /// A new stream id, or the sender's clock stepped back: the buffer's time axis no
    /// longer applies, so it starts over, and the output re-joins with the resume blend.
    fn restart_stream(&mut self) {
        self.buffer.reset_stream();
        self.safety.rejoin();
    }

    fn drain(&mut self) -> usize {
        let mut frames = 0;
        let budget = self.cfg.loop_.max_datagrams_per_tick;
        let limit = budget + self.cfg.loop_.max_discard_per_tick;
        let mut read = 0;
        while read < limit {
            let (n, from) = match self.socket.recv_from(&mut self.datagram) {
                Ok(r) => r,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                // ICMP errors surfaced on UDP sockets (e.g. connection refused) carry no data.
                Err(_) => continue,
            };
            read += 1;
            self.rx.datagrams += 1;
            if read > budget {
                self.rx.flood_overflow += 1;
                continue;
            }
            frames += self.admit(n, from) as usize;
        }
        frames
    }

    /// Checks one datagram; true when it became a frame in the buffer.
    fn admit(&mut self, n: usize, from: SocketAddr) -> bool {
        if let (Authentication::FirstSenderOnly, Some(peer)) = (&self.auth, self.peer) {
            if from != peer {
                self.rx.wrong_peer += 1;
                return false;
            }
        }
        let bytes = &self.datagram[..n];
        if decode_into(bytes, &mut self.packet).is_err() {
            self.rx.malformed += 1;
            return false;
        }
        match &self.auth {
            Authentication::Key(k) => {
                if !self.packet.tagged() || !k.verify_datagram(bytes) {
                    self.rx.bad_mac += 1;
                    return false;
                }
                self.peer.get_or_insert(from);
            }
            Authentication::FirstSenderOnly => {
                self.peer.get_or_insert(from);
            }
        }
        let newest = self.order.newest();
        let p = &self.packet;
        match self.order.admit(p.stream_id, p.seq, p.time) {
            Order::Next => {
                if let Some((stream, seq)) = newest {
                    if stream == p.stream_id {
                        self.rx.missing += (p.seq.wrapping_sub(seq) as u64).saturating_sub(1);
                    }
                }
            }
            Order::ClockStep => {
                self.rx.clock_steps += 1;
                self.restart_stream();
            }
            Order::NewStream => {
                self.rx.stream_restarts += 1;
                self.restart_stream();
            }
            Order::Duplicate => {
                self.rx.duplicates += 1;
                return false;
            }
            Order::Older => {
                self.rx.out_of_order += 1;
                return false;
            }
            Order::OldStream => {
                self.rx.old_stream += 1;
                return false;
            }
        }
        // The operator's mode counts from any authentic, newest packet, even one whose
        // poses are refused below (an e-stop must get through a tracking fault).
        let mode = self.packet.mode;
        if self.operator_mode != Some(mode) {
            self.operator_mode = Some(mode);
            self.request(EngageRequest::of_mode(mode), RequestSource::Operator);
        }
        if check_plausible(&self.packet, &self.cfg.input).is_err() {
            self.rx.implausible += 1;
            return false;
        }
        if self.conv.convert(&self.packet, &mut self.frame).is_none() {
            self.rx.no_body += 1;
            return false;
        }
        match self.buffer.push(self.packet.seq, self.packet.time, &self.frame) {
            PushOutcome::Accepted => {
                self.rx.accepted += 1;
                true
            }
            PushOutcome::Duplicate => {
                self.rx.duplicates += 1;
                false
            }
            PushOutcome::OutOfOrder => {
                self.rx.out_of_order += 1;
                false
            }
        }
    }

    /// Runs one control tick now.
    pub fn tick(&mut self, source: &mut dyn CommandSource, sink: &mut dyn CommandSink) -> TickReport {
        self.tick_at(Instant::now(), source, sink)
    }

    /// Runs one control tick with the link monitor's clock at `at` (tests and replays
    /// of recorded timing drive the clock; the loop passes the current time).
    pub fn tick_at(&mut self, at: Instant, source: &mut dyn CommandSource, sink: &mut dyn CommandSink) -> TickReport {
        let t0 = Instant::now();
        let now = at.saturating_duration_since(self.start).as_secs_f64();
        self.last_tick = now;
        self.estop_this_tick = false;
        self.take_local_requests();
        let frames = self.drain() + std::mem::take(&mut self.pending_frames);
        let state = self.update_link(now, frames);
        let authority = self.residual_authority(now, sink);
        self.seed_safety(sink);
        let seeded = self.safety.is_seeded();
        let tracking = self.play_and_command(state == LinkState::Lost, authority, source, sink);
        let authority = if tracking { authority } else { 0.0 };
        let out = CommandOut {
            seq: self.seq_out,
            time: now,
            state: state.code(),
            tracking: seeded && self.safety.tracking(),
            engaged: self.engagement == Engagement::Engaged,
            estop: self.engagement == Engagement::EStopped,
            authority: authority as f32,
            targets: if seeded { &self.safe } else { &[] },
        };
        sink.send(&out, if tracking { source.reference() } else { None });
        self.commands += 1;
        self.seq_out = self.seq_out.wrapping_add(1);
        self.ticks += 1;
        let latency_s = t0.elapsed().as_secs_f64();
        self.latency.record(latency_s);
        TickReport { state, engagement: self.engagement, authority, frames, tracking, targets: seeded, latency_s }
    }

    /// Engage, disengage and e-stop asked for locally (signals) since the last tick.
    fn take_local_requests(&mut self) {
        for (flag, r) in [
            (self.local.estop.clone(), EngageRequest::EStop),
            (self.local.disengage.clone(), EngageRequest::Disengage),
            (self.local.engage.clone(), EngageRequest::Engage),
        ] {
            if flag.swap(false, Ordering::SeqCst) {
                self.request(r, RequestSource::Local);
            }
        }
    }

    /// The input link's state after this tick's `frames`; an outage resets the stream.
    fn update_link(&mut self, now: f64, frames: usize) -> LinkState {
        let before = self.link.update(now, frames);
        let state = self.link.state();
        if state == LinkState::Lost && before != LinkState::Lost {
            self.buffer.reset_stream();
            // Without a key a sender that restarts from the same address (sequence and
            // clock from zero, same stream id) must be accepted. With a key the order is
            // kept for good: after an outage a replayed capture would be "new" again.
            if !self.auth.is_authenticated() {
                self.order.forget();
            }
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
        state
    }

    /// The residual's authority this tick: the input link's and the robot state's
    /// freshness (without a fresh state it fades out too), ramped in after an engage.
    fn residual_authority(&mut self, now: f64, sink: &mut dyn CommandSink) -> f64 {
        let fresh = sink.poll_state();
        self.state_fresh = fresh;
        let link_authority = match fresh {
            Some(f) => {
                self.state_link.update(now, f as usize);
                self.link.authority().min(self.state_link.authority())
            }
            None => self.link.authority(),
        };
        self.engage_authority = if self.engagement == Engagement::Engaged {
            (self.engage_authority + CONTROL_DT / self.cfg.link.ramp_up_s).min(1.0)
        } else {
            0.0
        };
        link_authority.min(self.engage_authority)
    }

    /// Starts from where the robot stands: its measured pose once it reports one; a sink
    /// with no state channel is assumed at the hold pose once engaged.
    fn seed_safety(&mut self, sink: &dyn CommandSink) {
        if self.safety.is_seeded() {
            return;
        }
        if let Some(s) = sink.state() {
            if self.safety.measured(s, &mut self.measured) {
                self.safety.seed(&self.measured);
            }
        } else if self.state_fresh.is_none() && self.engagement == Engagement::Engaged {
            self.measured.copy_from_slice(self.safety.hold_pose());
            self.safety.seed(&self.measured);
        }
    }

    /// Advances the playback (whatever the engagement, so an engage starts at the
    /// present) and, once the filter is seeded, makes this tick's safe command by
    /// engagement, counted against the rate limit; true when it tracks the operator.
    fn play_and_command(&mut self, lost: bool, authority: f64, source: &mut dyn CommandSource, sink: &dyn CommandSink) -> bool {
        let window = if lost { None } else { self.buffer.advance() };
        if !self.safety.is_seeded() {
            return false;
        }
        let mut tracking = false;
        // The simulated plant's placement jump is by design, not a rate fault.
        let placing = self.safety.joins_at_once();
        match self.engagement {
            Engagement::Idle => self.safety.idle(&mut self.safe),
            Engagement::EStopped => {
                self.estop_ticks += 1;
                let measured = match sink.state() {
                    Some(s) => self.safety.measured(s, &mut self.measured),
                    None => false,
                };
                self.safety.estop(measured.then_some(&self.measured[..]), &mut self.safe);
            }
            Engagement::Disengaged => {
                self.safety.hold(&mut self.safe);
                self.hold_ticks += 1;
            }
            Engagement::Engaged => {
                self.engaged_ticks += 1;
                match window {
                    Some(w) => {
                        debug_assert_eq!(w.len(), WINDOW_LEN);
                        source.tick(w, authority, sink.state(), &mut self.raw);
                        self.safety.command(&self.raw, &mut self.safe);
                        tracking = true;
                    }
                    // Before the stream was ever live there is nothing to return
                    // from: the robot stays where it is. After, an outage holds.
                    None if !self.ever_live => {
                        self.safety.idle(&mut self.safe);
                        self.hold_ticks += 1;
                    }
                    None => {
                        self.safety.hold(&mut self.safe);
                        self.hold_ticks += 1;
                    }
                }
            }
        }
        let step = self.safety.max_step();
        let placed = placing && !self.safety.joins_at_once();
        if self.have_prev_sent && !placed && (0..self.safe.len()).any(|i| (self.safe[i] - self.prev_sent[i]).abs() > step[i] + 1e-9) {
            self.commands_out_of_rate += 1;
        }
        self.prev_sent.copy_from_slice(&self.safe);
        self.have_prev_sent = true;
        self.commands_with_targets += 1;
        tracking
    }

    /// True once the stream was live and has now been lost for `loop.stream_end_s`
    /// (by the clock of the last tick).
    pub fn stream_ended(&self) -> bool {
        let end = self.cfg.loop_.stream_end_s;
        end > 0.0 && self.ever_live && self.lost_since.is_some_and(|t| self.last_tick - t >= end)
    }

    /// Runs ticks until `stop` is set, `duration_s` has passed (on the loop's clock), or
    /// the stream has ended, paced by the runtime's [`TickClock`].
    pub fn run(
        &mut self,
        source: &mut dyn CommandSource,
        sink: &mut dyn CommandSink,
        stop: &AtomicBool,
        duration_s: Option<f64>,
    ) -> RuntimeReport {
        match self.clock {
            TickClock::Wall => self.run_on_wall_clock(source, sink, stop, duration_s),
            TickClock::Stream => self.run_on_stream_clock(source, sink, stop, duration_s),
        }
        self.report()
    }

    /// The loop ends on a stop request, after `duration_s` of `elapsed_s` (the clock's
    /// own measure), or once the stream has ended.
    fn finished(&self, stop: &AtomicBool, elapsed_s: f64, duration_s: Option<f64>) -> bool {
        stop.load(Ordering::Relaxed) || duration_s.is_some_and(|d| elapsed_s >= d) || self.stream_ended()
    }

    fn run_on_wall_clock(
        &mut self,
        source: &mut dyn CommandSource,
        sink: &mut dyn CommandSink,
        stop: &AtomicBool,
        duration_s: Option<f64>,
    ) {
        let period = Duration::from_secs_f64(CONTROL_DT);
        let begin = Instant::now();
        let mut next = begin;
        loop {
            if self.finished(stop, begin.elapsed().as_secs_f64(), duration_s) {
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
    }

    fn run_on_stream_clock(
        &mut self,
        source: &mut dyn CommandSource,
        sink: &mut dyn CommandSink,
        stop: &AtomicBool,
        duration_s: Option<f64>,
    ) {
        let period = Duration::from_secs_f64(CONTROL_DT);
        let mut last: Option<Instant> = None;
        let mut patience = STREAM_PATIENCE;
        loop {
            if self.finished(stop, self.ticks as f64 * CONTROL_DT, duration_s) {
                break;
            }
            // A tick is owed for every frame accepted beyond the ticks run since the
            // first: a burst of late frames is ticked through, not left in the buffer.
            let owed = self.rx.accepted > self.paced_ticks;
            let got = owed || self.wait_for_frame(patience, stop);
            // While the stream flows, wait long for its next frame; once it has stopped,
            // tick every period so outages and the end are seen in stream time.
            patience = if got { STREAM_PATIENCE } else { period };
            if let Some(t) = last {
                let since = t.elapsed();
                if since < period {
                    std::thread::sleep(period - since);
                }
            }
            last = Some(Instant::now());
            let at = self.start + period.mul_f64((self.ticks + 1) as f64);
            self.tick_at(at, source, sink);
            if self.rx.accepted > 0 {
                self.paced_ticks += 1;
            }
        }
    }

    /// Reads datagrams until one becomes a frame or `patience` has passed, blocking in
    /// the kernel between reads; the frames are counted into the next tick.
    fn wait_for_frame(&mut self, patience: Duration, stop: &AtomicBool) -> bool {
        let until = Instant::now() + patience;
        loop {
            self.pending_frames += self.drain();
            if self.pending_frames > 0 {
                return true;
            }
            let now = Instant::now();
            if now >= until || stop.load(Ordering::Relaxed) {
                return false;
            }
            // Short slices keep the stop flag responsive. A failed wait only costs a
            // spin; the socket is made non-blocking again either way.
            let slice = (until - now).min(Duration::from_millis(50));
            if self.socket.set_nonblocking(false).is_ok() && self.socket.set_read_timeout(Some(slice)).is_ok() {
                let _ = self.socket.peek_from(&mut [0u8; 1]);
            }
            let _ = self.socket.set_nonblocking(true);
        }
    }

    pub fn report(&self) -> RuntimeReport {
        let s = self.safety.counters();
        let b = self.buffer.counters();
        RuntimeReport {
            clock: self.clock,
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
            rejected: self.rx.rejected(),
            stream_restarts: self.rx.stream_restarts,
            clock_steps: self.rx.clock_steps,
            authenticated: self.auth.is_authenticated(),
            peer: self.peer,
            commands: self.commands,
            commands_with_targets: self.commands_with_targets,
            commands_out_of_rate: self.commands_out_of_rate,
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
            engagement: self.engagement,
            transitions: self.transitions.clone(),
            transitions_total: self.transitions_total,
            engaged_ticks: self.engaged_ticks,
            estop_ticks: self.estop_ticks,
        }
    }
}
