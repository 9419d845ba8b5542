//! The outgoing command stream (`bodyhand teleop --send`, docs/teleop-protocol.md §2): one
//! little-endian datagram per control tick with the safe joint position targets (rad)
//! in the robot profile's order (body joints, then hand joints), the link state,
//! engagement and residual authority, a hash of the joint-name list so a receiver can
//! check that its joint order matches, the runtime's stream id, and with a link key an
//! HMAC-SHA256 tag. A datagram with no targets says "nothing to command yet" (the
//! runtime does not know where the robot stands). [`CommandCheck`] is the receiving
//! side's reference check (tag, order, joint list), for robot bridges and tests.

use crate::auth::{LinkKey, Order, StreamOrder, MAC_BYTES};
use std::net::{SocketAddr, UdpSocket};

pub const MAGIC: [u8; 4] = *b"BHCM";
/// This build's version (1: no stream id, engagement flags or tag).
pub const VERSION: u16 = 2;
/// magic 4, version 2, state 1, flags 1, seq 4, stream id 4, time 8, authority 4,
/// names hash 8, count 2.
pub const HEADER_BYTES: usize = 38;

/// FNV-1a 64 of the joint names joined by '\n' (no trailing newline).
pub fn names_hash<S: AsRef<str>>(names: &[S]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for (i, n) in names.iter().enumerate() {
        if i > 0 {
            h ^= b'\n' as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        for b in n.as_ref().bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

/// One tick's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandOut<'a> {
    pub seq: u32,
    /// Receiver time since the loop started (s).
    pub time: f64,
    /// Link state code: 0 live, 1 stale, 2 lost (moving to / at the hold pose).
    pub state: u8,
    /// The safety filter passes the source's commands through (rate and joint limits
    /// only): not blending to or from the hold pose. Flags bit 0 on the wire.
    pub tracking: bool,
    /// The operator has the robot engaged (flags bit 1).
    pub engaged: bool,
    /// E-stop: the targets hold the pose the robot was stopped at (flags bit 2).
    pub estop: bool,
    pub authority: f32,
    /// Empty: nothing to command yet (the robot's measured pose is not known).
    pub targets: &'a [f64],
}

/// Flags bit 0: see [`CommandOut::tracking`].
pub const FLAG_TRACKING: u8 = 1;
pub const FLAG_ENGAGED: u8 = 2;
pub const FLAG_ESTOP: u8 = 4;
/// A 32-byte HMAC-SHA256 tag follows the targets.
pub const FLAG_MAC: u8 = 0x80;
const KNOWN_FLAGS: u8 = FLAG_TRACKING | FLAG_ENGAGED | FLAG_ESTOP | FLAG_MAC;

/// Unsigned length for `n` targets (a signed datagram has [`MAC_BYTES`] more).
pub fn encoded_len(n: usize) -> usize {
    HEADER_BYTES + 8 * n
}

/// Writes a command datagram into `out` (cleared first; no allocation once it has
/// grown), signed with `key` if given.
pub fn encode_into(cmd: &CommandOut<'_>, names_hash: u64, stream_id: u32, key: Option<&LinkKey>, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.push(cmd.state);
    let flags = [(cmd.tracking, FLAG_TRACKING), (cmd.engaged, FLAG_ENGAGED), (cmd.estop, FLAG_ESTOP), (key.is_some(), FLAG_MAC)]
        .iter()
        .fold(0, |f, (on, bit)| if *on { f | bit } else { f });
    out.push(flags);
    out.extend_from_slice(&cmd.seq.to_le_bytes());
    out.extend_from_slice(&stream_id.to_le_bytes());
    out.extend_from_slice(&cmd.time.to_le_bytes());
    out.extend_from_slice(&cmd.authority.to_le_bytes());
    out.extend_from_slice(&names_hash.to_le_bytes());
    out.extend_from_slice(&(cmd.targets.len() as u16).to_le_bytes());
    for v in cmd.targets {
        out.extend_from_slice(&v.to_le_bytes());
    }
    if let Some(k) = key {
        let tag = k.tag(out);
        out.extend_from_slice(&tag);
    }
}

/// A decoded command datagram (for robot-side bridges and tests).
#[derive(Debug, Clone, PartialEq)]
pub struct CommandPacket {
    pub seq: u32,
    pub stream_id: u32,
    pub time: f64,
    pub state: u8,
    pub tracking: bool,
    pub engaged: bool,
    pub estop: bool,
    /// The datagram carried a tag (checked by [`CommandCheck`], not by [`decode`]).
    pub tagged: bool,
    pub authority: f32,
    pub names_hash: u64,
    pub targets: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandDecodeError {
    #[error("command packet of {got} bytes, expected {need}")]
    Length { need: usize, got: usize },
    #[error("bad magic {0:02x?} (expected \"BHCM\")")]
    BadMagic([u8; 4]),
    #[error("command stream version {0} is not supported (this build reads {VERSION})")]
    WrongVersion(u16),
    #[error("unknown command flag bits {0:#04x}")]
    UnknownFlags(u8),
}

pub fn decode(b: &[u8]) -> Result<CommandPacket, CommandDecodeError> {
    if b.len() < HEADER_BYTES {
        return Err(CommandDecodeError::Length { need: HEADER_BYTES, got: b.len() });
    }
    let magic = [b[0], b[1], b[2], b[3]];
    if magic != MAGIC {
        return Err(CommandDecodeError::BadMagic(magic));
    }
    let version = u16::from_le_bytes([b[4], b[5]]);
    if version != VERSION {
        return Err(CommandDecodeError::WrongVersion(version));
    }
    let u32_at = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    let u64_at = |i: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[i..i + 8]);
        u64::from_le_bytes(a)
    };
    let flags = b[7];
    if flags & !KNOWN_FLAGS != 0 {
        return Err(CommandDecodeError::UnknownFlags(flags & !KNOWN_FLAGS));
    }
    let n = u16::from_le_bytes([b[36], b[37]]) as usize;
    let need = encoded_len(n) + if flags & FLAG_MAC != 0 { MAC_BYTES } else { 0 };
    if b.len() != need {
        return Err(CommandDecodeError::Length { need, got: b.len() });
    }
    Ok(CommandPacket {
        state: b[6],
        tracking: flags & FLAG_TRACKING != 0,
        engaged: flags & FLAG_ENGAGED != 0,
        estop: flags & FLAG_ESTOP != 0,
        tagged: flags & FLAG_MAC != 0,
        seq: u32_at(8),
        stream_id: u32_at(12),
        time: f64::from_bits(u64_at(16)),
        authority: f32::from_bits(u32_at(24)),
        names_hash: u64_at(28),
        targets: (0..n).map(|k| f64::from_bits(u64_at(HEADER_BYTES + 8 * k))).collect(),
    })
}

/// Why a robot-side receiver refuses a command datagram.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandRejection {
    #[error("{0}")]
    Malformed(CommandDecodeError),
    #[error("missing or wrong tag")]
    BadMac,
    #[error("another joint list (names hash {0:016x})")]
    JointList(u64),
    #[error("not newer than the last accepted command ({0:?})")]
    Order(Order),
}

/// What a robot bridge should check before acting on a command datagram: the tag (with
/// a key), the joint list, and that (stream id, sequence) is newer than the last
/// accepted one, so captured commands replayed later are refused.
pub struct CommandCheck {
    key: Option<LinkKey>,
    names_hash: u64,
    order: StreamOrder,
}

impl CommandCheck {
    pub fn new(key: Option<LinkKey>, names_hash: u64) -> CommandCheck {
        CommandCheck { key, names_hash, order: StreamOrder::default() }
    }

    pub fn accept(&mut self, b: &[u8]) -> Result<CommandPacket, CommandRejection> {
        let p = decode(b).map_err(CommandRejection::Malformed)?;
        if let Some(k) = &self.key {
            if !p.tagged || !k.verify_datagram(b) {
                return Err(CommandRejection::BadMac);
            }
        }
        if p.names_hash != self.names_hash {
            return Err(CommandRejection::JointList(p.names_hash));
        }
        match self.order.admit(p.stream_id, p.seq, p.time) {
            o if o.accepted() => Ok(p),
            o => Err(CommandRejection::Order(o)),
        }
    }
}

/// Sends command datagrams without ever blocking the loop: a full socket buffer drops
/// the datagram (counted) instead of waiting.
pub struct CommandSender {
    socket: UdpSocket,
    to: SocketAddr,
    names_hash: u64,
    stream_id: u32,
    key: Option<LinkKey>,
    buf: Vec<u8>,
    pub sent: u64,
    pub send_failures: u64,
}

impl CommandSender {
    /// Signs with `key` if given; the stream id is [`crate::auth::stream_id_now`].
    pub fn new<S: AsRef<str>>(to: SocketAddr, joint_names: &[S], key: Option<LinkKey>) -> std::io::Result<CommandSender> {
        let bind: SocketAddr = if to.is_ipv4() { "0.0.0.0:0".parse().expect("literal") } else { "[::]:0".parse().expect("literal") };
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        Ok(CommandSender {
            socket,
            to,
            names_hash: names_hash(joint_names),
            stream_id: crate::auth::stream_id_now(),
            key,
            buf: Vec::with_capacity(encoded_len(joint_names.len()) + MAC_BYTES),
            sent: 0,
            send_failures: 0,
        })
    }

    pub fn names_hash(&self) -> u64 {
        self.names_hash
    }

    pub fn stream_id(&self) -> u32 {
        self.stream_id
    }

    /// The link key the commands are signed with (the robot's state must carry its tag).
    pub fn key(&self) -> Option<&LinkKey> {
        self.key.as_ref()
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// The sending socket (a robot's state packets come back to it).
    pub fn socket(&self) -> &UdpSocket {
        &self.socket
    }

    /// Sends one tick's command; returns whether it left.
    pub fn send(&mut self, cmd: &CommandOut<'_>) -> bool {
        encode_into(cmd, self.names_hash, self.stream_id, self.key.as_ref(), &mut self.buf);
        match self.socket.send_to(&self.buf, self.to) {
            Ok(_) => {
                self.sent += 1;
                true
            }
            Err(_) => {
                self.send_failures += 1;
                false
            }
        }
    }
}
