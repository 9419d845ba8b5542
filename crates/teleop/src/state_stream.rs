//! The robot's state coming back over the command link (docs/teleop-protocol.md §3): a
//! robot (or its bridge) answers the command stream with `BHST` datagrams to the
//! address the commands come from — joint positions and velocities in the command
//! stream's joint order, base orientation and angular velocity, base position
//! optionally — with the robot's stream id and, with a link key, an HMAC-SHA256 tag.
//! [`RobotLink`] is the `--send` sink: it sends the commands and reads these back into
//! a [`RobotState`] without blocking, refusing any that is not the robot's (tag, address),
//! not newer (a replay) or not its joint list.

use crate::auth::{Authentication, LinkKey, Order, StreamOrder, MAC_BYTES};
use crate::command_stream::{names_hash, CommandOut, CommandSender};
use crate::runtime::CommandSink;
use bodyhand_plant::control::{ReferenceWindow, RobotState};
use bodyhand_robot::Robot;
use serde::Serialize;
use std::net::SocketAddr;

pub const MAGIC: [u8; 4] = *b"BHST";
/// This build's version (1: no stream id or tag).
pub const VERSION: u16 = 2;
/// magic 4, version 2, flags 2, seq 4, stream id 4, time 8, names hash 8, count 2,
/// base quaternion 16, base angular velocity 12, base position 12.
pub const HEADER_BYTES: usize = 74;
/// Flags bit 0: the base position is measured.
pub const FLAG_BASE_POSITION: u16 = 1;
/// A 32-byte HMAC-SHA256 tag follows the joint values.
pub const FLAG_MAC: u16 = 1 << 15;

/// Unsigned length for `joints` joints (a signed datagram has [`MAC_BYTES`] more).
pub fn encoded_len(joints: usize) -> usize {
    HEADER_BYTES + 8 * joints
}

/// One state sample (owned; for senders and tests — the receiver decodes in place).
#[derive(Debug, Clone, PartialEq)]
pub struct StatePacket {
    pub seq: u32,
    /// The robot's stream id: newer (serial order) after a restart of its bridge.
    pub stream_id: u32,
    pub time: f64,
    pub names_hash: u64,
    pub base_quat: [f32; 4],
    pub base_ang_vel: [f32; 3],
    pub base_pos: Option<[f32; 3]>,
    pub joint_pos: Vec<f32>,
    pub joint_vel: Vec<f32>,
}

/// The datagram, signed with `key` if given.
pub fn encode(p: &StatePacket, key: Option<&LinkKey>) -> Vec<u8> {
    let n = p.joint_pos.len();
    let mut out = Vec::with_capacity(encoded_len(n) + MAC_BYTES);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    let flags = if p.base_pos.is_some() { FLAG_BASE_POSITION } else { 0 } | if key.is_some() { FLAG_MAC } else { 0 };
    out.extend_from_slice(&flags.to_le_bytes());
    out.extend_from_slice(&p.seq.to_le_bytes());
    out.extend_from_slice(&p.stream_id.to_le_bytes());
    out.extend_from_slice(&p.time.to_le_bytes());
    out.extend_from_slice(&p.names_hash.to_le_bytes());
    out.extend_from_slice(&(n as u16).to_le_bytes());
    let f32s =
        p.base_quat.iter().chain(&p.base_ang_vel).chain(p.base_pos.as_ref().unwrap_or(&[0.0; 3])).chain(&p.joint_pos).chain(&p.joint_vel);
    for x in f32s {
        out.extend_from_slice(&x.to_le_bytes());
    }
    if let Some(k) = key {
        let tag = k.tag(&out);
        out.extend_from_slice(&tag);
    }
    out
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateDecodeError {
    Magic,
    Version,
    Length,
    Flags,
    NonFinite,
    Quaternion,
}

/// The fixed fields of a state datagram; joint values stay in `bytes` at
/// [`HEADER_BYTES`] (positions) and after them (velocities).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateHeader {
    pub seq: u32,
    pub stream_id: u32,
    pub time: f64,
    /// The datagram carried a tag (checked by the receiver, not by [`decode_header`]).
    pub tagged: bool,
    pub names_hash: u64,
    pub joints: usize,
    pub base_quat: [f32; 4],
    pub base_ang_vel: [f32; 3],
    pub base_pos: Option<[f32; 3]>,
}

fn f32_at(b: &[u8], i: usize) -> f32 {
    f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
}

/// Checks a datagram's structure and reads its header; every value is finite and the
/// quaternion unit (tolerance 1e-2), or the datagram is refused whole.
pub fn decode_header(b: &[u8]) -> Result<StateHeader, StateDecodeError> {
    if b.len() < HEADER_BYTES || b[..4] != MAGIC {
        return Err(StateDecodeError::Magic);
    }
    if u16::from_le_bytes([b[4], b[5]]) != VERSION {
        return Err(StateDecodeError::Version);
    }
    let flags = u16::from_le_bytes([b[6], b[7]]);
    if flags & !(FLAG_BASE_POSITION | FLAG_MAC) != 0 {
        return Err(StateDecodeError::Flags);
    }
    let tagged = flags & FLAG_MAC != 0;
    let joints = u16::from_le_bytes([b[32], b[33]]) as usize;
    if b.len() != encoded_len(joints) + if tagged { MAC_BYTES } else { 0 } {
        return Err(StateDecodeError::Length);
    }
    let time = f64::from_le_bytes(b[16..24].try_into().expect("8 bytes"));
    if !time.is_finite() || (34..encoded_len(joints)).step_by(4).any(|i| !f32_at(b, i).is_finite()) {
        return Err(StateDecodeError::NonFinite);
    }
    let q = [f32_at(b, 34), f32_at(b, 38), f32_at(b, 42), f32_at(b, 46)];
    if ((q.iter().map(|x| x * x).sum::<f32>()).sqrt() - 1.0).abs() > 1e-2 {
        return Err(StateDecodeError::Quaternion);
    }
    Ok(StateHeader {
        seq: u32::from_le_bytes(b[8..12].try_into().expect("4 bytes")),
        stream_id: u32::from_le_bytes(b[12..16].try_into().expect("4 bytes")),
        time,
        tagged,
        names_hash: u64::from_le_bytes(b[24..32].try_into().expect("8 bytes")),
        joints,
        base_quat: q,
        base_ang_vel: [f32_at(b, 50), f32_at(b, 54), f32_at(b, 58)],
        base_pos: (flags & FLAG_BASE_POSITION != 0).then(|| [f32_at(b, 62), f32_at(b, 66), f32_at(b, 70)]),
    })
}

/// State-receive counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StateCounters {
    pub received: u64,
    pub accepted: u64,
    pub malformed: u64,
    /// With a link key: no tag, or a wrong one.
    pub bad_mac: u64,
    /// Another joint list (names hash or count) than the command stream's.
    pub mismatched: u64,
    /// Not newer than the last accepted one (sequence or robot time; an older stream id).
    pub stale: u64,
    /// From another address than the commands go to.
    pub foreign: u64,
    /// Accepted packets that started a new robot stream (its bridge restarted).
    pub restarts: u64,
}

/// The `--send` sink: the command stream out, the robot's state back.
pub struct RobotLink {
    sender: CommandSender,
    to: SocketAddr,
    names_hash: u64,
    joints: Vec<(usize, usize)>,
    state: RobotState,
    have_state: bool,
    order: StreamOrder,
    buf: Vec<u8>,
    pub counters: StateCounters,
}

impl RobotLink {
    /// Commands to `to` for `robot`'s command joints (body then hand, profile order);
    /// with a key both directions are signed and the state must be.
    pub fn new(robot: &Robot, to: SocketAddr, auth: &Authentication) -> std::io::Result<RobotLink> {
        let names: Vec<&str> = robot.body_joints.iter().chain(&robot.hand_joints).map(|j| j.name.as_str()).collect();
        let joints = robot.body_joints.iter().chain(&robot.hand_joints).map(|j| (j.qpos_adr, j.dof_adr)).collect();
        Ok(RobotLink {
            sender: CommandSender::new(to, &names, auth.key().cloned())?,
            to,
            names_hash: names_hash(&names),
            joints,
            state: RobotState::new(robot),
            have_state: false,
            order: StreamOrder::default(),
            buf: vec![0u8; 65536],
            counters: StateCounters::default(),
        })
    }

    pub fn sender(&self) -> &CommandSender {
        &self.sender
    }

    /// The local address the commands leave from (where state packets are expected).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.sender.local_addr()
    }

    fn accept(&mut self, n: usize) {
        let b = &self.buf[..n];
        let h = match decode_header(b) {
            Ok(h) => h,
            Err(_) => {
                self.counters.malformed += 1;
                return;
            }
        };
        if let Some(k) = self.sender.key() {
            if !h.tagged || !k.verify_datagram(b) {
                self.counters.bad_mac += 1;
                return;
            }
        }
        if h.names_hash != self.names_hash || h.joints != self.joints.len() {
            self.counters.mismatched += 1;
            return;
        }
        match self.order.admit(h.stream_id, h.seq, h.time) {
            Order::Next => {}
            // A robot state is a measurement, not a stream to resample: a clock step or a
            // restarted bridge is simply its newest state.
            Order::NewStream | Order::ClockStep => self.counters.restarts += 1,
            Order::Duplicate | Order::Older | Order::OldStream => {
                self.counters.stale += 1;
                return;
            }
        }
        let s = &mut self.state;
        let root = s.root_qpos_adr();
        for k in 0..4 {
            s.qpos[root + 3 + k] = h.base_quat[k] as f64;
        }
        let d = s.root_dof_adr();
        for k in 0..3 {
            s.qvel[d + 3 + k] = h.base_ang_vel[k] as f64;
        }
        s.base_position_known = h.base_pos.is_some();
        if let Some(p) = h.base_pos {
            for k in 0..3 {
                s.qpos[root + k] = p[k] as f64;
            }
        }
        let n = self.joints.len();
        for (i, &(qa, da)) in self.joints.iter().enumerate() {
            s.qpos[qa] = f32_at(b, HEADER_BYTES + 4 * i) as f64;
            s.qvel[da] = f32_at(b, HEADER_BYTES + 4 * (n + i)) as f64;
        }
        self.have_state = true;
        self.counters.accepted += 1;
    }
}

impl CommandSink for RobotLink {
    fn send(&mut self, cmd: &CommandOut<'_>, _reference: Option<&dyn ReferenceWindow>) {
        self.sender.send(cmd);
    }

    fn poll_state(&mut self) -> Option<bool> {
        let mut fresh = false;
        // Bounded like the XR drain: a flood cannot stall the tick.
        for _ in 0..64 {
            match self.sender.socket().recv_from(&mut self.buf) {
                Ok((n, from)) => {
                    self.counters.received += 1;
                    if from != self.to {
                        self.counters.foreign += 1;
                        continue;
                    }
                    let before = self.counters.accepted;
                    self.accept(n);
                    fresh |= self.counters.accepted > before;
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(_) => continue,
            }
        }
        Some(fresh)
    }

    fn state(&self) -> Option<&RobotState> {
        self.have_state.then_some(&self.state)
    }
}
