//! The outgoing command stream (`bodyhand teleop --send`, docs/teleop-protocol.md): one
//! little-endian datagram per control tick with the safe joint position targets (rad)
//! in the robot profile's order (body joints, then hand joints), the link state and
//! residual authority, and a hash of the joint-name list so a receiver can check that
//! its joint order matches.

use std::net::{SocketAddr, UdpSocket};

pub const MAGIC: [u8; 4] = *b"BHCM";
pub const VERSION: u16 = 1;
/// magic 4, version 2, state 1, flags 1, seq 4, time 8, authority 4, names hash 8,
/// count 2.
pub const HEADER_BYTES: usize = 34;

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
    pub authority: f32,
    pub targets: &'a [f64],
}

/// Flags bit 0: see [`CommandOut::tracking`].
pub const FLAG_TRACKING: u8 = 1;

pub fn encoded_len(n: usize) -> usize {
    HEADER_BYTES + 8 * n
}

/// Writes a command datagram into `out` (cleared first; no allocation once it has grown).
pub fn encode_into(cmd: &CommandOut<'_>, names_hash: u64, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.push(cmd.state);
    out.push(if cmd.tracking { FLAG_TRACKING } else { 0 });
    out.extend_from_slice(&cmd.seq.to_le_bytes());
    out.extend_from_slice(&cmd.time.to_le_bytes());
    out.extend_from_slice(&cmd.authority.to_le_bytes());
    out.extend_from_slice(&names_hash.to_le_bytes());
    out.extend_from_slice(&(cmd.targets.len() as u16).to_le_bytes());
    for v in cmd.targets {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// A decoded command datagram (for robot-side bridges and tests).
#[derive(Debug, Clone, PartialEq)]
pub struct CommandPacket {
    pub seq: u32,
    pub time: f64,
    pub state: u8,
    pub tracking: bool,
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
    let n = u16::from_le_bytes([b[32], b[33]]) as usize;
    if b.len() != encoded_len(n) {
        return Err(CommandDecodeError::Length { need: encoded_len(n), got: b.len() });
    }
    Ok(CommandPacket {
        state: b[6],
        tracking: b[7] & FLAG_TRACKING != 0,
        seq: u32_at(8),
        time: f64::from_bits(u64_at(12)),
        authority: f32::from_bits(u32_at(20)),
        names_hash: u64_at(24),
        targets: (0..n).map(|k| f64::from_bits(u64_at(HEADER_BYTES + 8 * k))).collect(),
    })
}

/// Sends command datagrams without ever blocking the loop: a full socket buffer drops
/// the datagram (counted) instead of waiting.
pub struct CommandSender {
    socket: UdpSocket,
    to: SocketAddr,
    names_hash: u64,
    buf: Vec<u8>,
    pub sent: u64,
    pub send_failures: u64,
}

impl CommandSender {
    pub fn new<S: AsRef<str>>(to: SocketAddr, joint_names: &[S]) -> std::io::Result<CommandSender> {
        let bind: SocketAddr = if to.is_ipv4() { "0.0.0.0:0".parse().expect("literal") } else { "[::]:0".parse().expect("literal") };
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        Ok(CommandSender {
            socket,
            to,
            names_hash: names_hash(joint_names),
            buf: Vec::with_capacity(encoded_len(joint_names.len())),
            sent: 0,
            send_failures: 0,
        })
    }

    pub fn names_hash(&self) -> u64 {
        self.names_hash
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
        encode_into(cmd, self.names_hash, &mut self.buf);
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
