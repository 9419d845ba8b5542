//! The teleop links' authentication (docs/teleop-protocol.md §0). In: a pre-shared key
//! (a key file, hex or raw bytes) or the explicit choice to run unauthenticated. Out: an
//! HMAC-SHA256 tag over a datagram's bytes (header with its sequence number and stream
//! id included, so a tag cannot be moved to another packet or replayed under a new
//! sequence number), its constant-time check, and the (stream id, sequence) order
//! every receiver applies so that a captured packet replayed later is refused.

use hmac::{Hmac, Mac};
use sha2::Sha256;
use std::path::Path;

type HmacSha256 = Hmac<Sha256>;

/// Bytes of the tag appended to an authenticated datagram.
pub const MAC_BYTES: usize = 32;
/// Shortest key accepted (128 bits); 32 bytes are recommended.
pub const MIN_KEY_BYTES: usize = 16;

/// A link key file that cannot be used: the file and the problem, on one line.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {problem}")]
pub struct LinkKeyError {
    pub file: std::path::PathBuf,
    pub problem: KeyProblem,
}

/// What is wrong with a link key.
#[derive(Debug, thiserror::Error)]
pub enum KeyProblem {
    #[error("cannot read the link key: {0}")]
    Read(#[from] std::io::Error),
    #[error("the link key file is empty")]
    Empty,
    #[error("link key is {0} bytes; at least {MIN_KEY_BYTES} are required (32 random bytes recommended)")]
    TooShort(usize),
}

/// A pre-shared link key, keyed once so that tagging a packet allocates nothing.
#[derive(Clone)]
pub struct LinkKey {
    mac: HmacSha256,
}

impl std::fmt::Debug for LinkKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LinkKey(..)")
    }
}

impl LinkKey {
    /// From raw key bytes; at least [`MIN_KEY_BYTES`].
    pub fn from_bytes(key: &[u8]) -> Result<LinkKey, KeyProblem> {
        if key.len() < MIN_KEY_BYTES {
            return Err(KeyProblem::TooShort(key.len()));
        }
        let mac = HmacSha256::new_from_slice(key).expect("HMAC takes keys of any length");
        Ok(LinkKey { mac })
    }

    /// A key file: its text (surrounding whitespace ignored) as hex digits if it is
    /// only hex digits, else its raw bytes.
    pub fn parse_file_contents(bytes: &[u8]) -> Result<LinkKey, KeyProblem> {
        let text = std::str::from_utf8(bytes).ok().map(str::trim);
        match text {
            Some(t) if !t.is_empty() && t.len() % 2 == 0 && t.bytes().all(|b| b.is_ascii_hexdigit()) => {
                let key: Vec<u8> =
                    (0..t.len()).step_by(2).map(|i| u8::from_str_radix(&t[i..i + 2], 16).expect("checked hex digits")).collect();
                LinkKey::from_bytes(&key)
            }
            Some("") => Err(KeyProblem::Empty),
            _ => LinkKey::from_bytes(bytes),
        }
    }

    /// Reads a key file; errors name the file.
    pub fn load(path: &Path) -> Result<LinkKey, LinkKeyError> {
        let bad = |problem: KeyProblem| LinkKeyError { file: path.to_path_buf(), problem };
        let bytes = std::fs::read(path).map_err(|e| bad(KeyProblem::Read(e)))?;
        LinkKey::parse_file_contents(&bytes).map_err(bad)
    }

    /// The tag of `bytes`.
    pub fn tag(&self, bytes: &[u8]) -> [u8; MAC_BYTES] {
        let mut m = self.mac.clone();
        m.update(bytes);
        m.finalize().into_bytes().into()
    }

    /// True when `tag` is the tag of `bytes` (constant-time comparison).
    pub fn verify(&self, bytes: &[u8], tag: &[u8]) -> bool {
        let mut m = self.mac.clone();
        m.update(bytes);
        m.verify_slice(tag).is_ok()
    }

    /// Checks a datagram whose last [`MAC_BYTES`] are the tag of everything before.
    pub fn verify_datagram(&self, datagram: &[u8]) -> bool {
        datagram.len() >= MAC_BYTES && self.verify(&datagram[..datagram.len() - MAC_BYTES], &datagram[datagram.len() - MAC_BYTES..])
    }
}

/// How a receiver decides whom to believe.
#[derive(Debug, Clone)]
pub enum Authentication {
    /// Every datagram must carry a valid tag made with this key.
    Key(LinkKey),
    /// No key: only the first sender's address (IP and port) is accepted, for good.
    /// Chosen explicitly (`--allow-unauthenticated`): anyone who can spoof that
    /// address can still inject packets.
    FirstSenderOnly,
}

impl Authentication {
    pub fn key(&self) -> Option<&LinkKey> {
        match self {
            Authentication::Key(k) => Some(k),
            Authentication::FirstSenderOnly => None,
        }
    }

    pub fn is_authenticated(&self) -> bool {
        self.key().is_some()
    }
}

/// RFC 1982 serial-number order for u32 (sequence numbers, stream ids).
pub fn serial_newer(a: u32, b: u32) -> bool {
    a != b && a.wrapping_sub(b) < 1 << 31
}

/// Where a packet stands relative to the newest accepted one of its link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    /// The first packet, or the next one of the current stream.
    Next,
    /// Newer sequence number in the current stream, but its sender time is not later:
    /// the sender's clock stepped back.
    ClockStep,
    /// A newer stream id: the sender restarted.
    NewStream,
    /// Same stream and sequence number as the newest accepted packet.
    Duplicate,
    /// Older sequence number in the current stream (late, or a replay), or a newer one
    /// with the very same sender time.
    Older,
    /// An older stream id (a replay of an earlier session).
    OldStream,
}

impl Order {
    pub fn accepted(self) -> bool {
        matches!(self, Order::Next | Order::ClockStep | Order::NewStream)
    }
}

/// The newest accepted (stream id, sequence, sender time) of a link.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StreamOrder {
    last: Option<(u32, u32, f64)>,
}

impl StreamOrder {
    /// Classifies a packet and, when it is accepted, makes it the newest.
    pub fn admit(&mut self, stream: u32, seq: u32, time: f64) -> Order {
        let order = match self.last {
            None => Order::Next,
            Some((s, _, _)) if s != stream => {
                if serial_newer(stream, s) {
                    Order::NewStream
                } else {
                    Order::OldStream
                }
            }
            Some((_, q, _)) if q == seq => Order::Duplicate,
            Some((_, q, _)) if !serial_newer(seq, q) => Order::Older,
            Some((_, _, t)) if time < t => Order::ClockStep,
            // Same sender time as the newest: not a new sample.
            Some((_, _, t)) if time <= t => Order::Older,
            Some(_) => Order::Next,
        };
        if order.accepted() {
            self.last = Some((stream, seq, time));
        }
        order
    }

    /// The newest accepted packet's (stream id, sequence).
    pub fn newest(&self) -> Option<(u32, u32)> {
        self.last.map(|(s, q, _)| (s, q))
    }

    /// Forgets the newest packet (unauthenticated links, once lost: a sender restarted
    /// from the same address with sequence 0 is then accepted).
    pub fn forget(&mut self) {
        self.last = None;
    }
}

/// A stream id for a sender starting now: the Unix time in milliseconds (mod 2^32),
/// which increases across restarts in serial-number order for 24 days.
pub fn stream_id_now() -> u32 {
    let ms = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_millis()).unwrap_or(0);
    ms as u32
}
