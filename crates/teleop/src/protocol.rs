//! The XR input packet (docs/teleop-protocol.md): one datagram per tracking sample,
//! little-endian, versioned. A header (magic, version, flags, sequence, sender time) is
//! followed by the sections the flags mark valid, in order: the SMPL-24 body, the left
//! hand, the right hand (OpenXR 26 joints each). Every pose is position xyz (m) and
//! orientation wxyz, f32, in the XR world frame (OpenXR: Y up, -Z forward, X right).
//!
//! Decoding checks everything (length, magic, version, flags, finiteness, unit
//! quaternions) and returns a [`DecodeError`]; no input makes it panic.

/// First four bytes of every XR packet.
pub const MAGIC: [u8; 4] = *b"BHXR";
/// The protocol version this crate reads and writes.
pub const VERSION: u16 = 1;
/// magic (4) + version (2) + flags (2) + sequence (4) + sender time (8).
pub const HEADER_BYTES: usize = 20;
/// Floats per pose: position xyz, quaternion wxyz.
pub const POSE_FLOATS: usize = 7;
/// SMPL-24 body joints: the 22 canonical ones, then l_hand, r_hand.
pub const BODY_JOINTS: usize = 24;
/// OpenXR hand joints (XR_HAND_JOINT_COUNT_EXT).
pub const HAND_JOINTS: usize = 26;
pub const BODY_SECTION_BYTES: usize = BODY_JOINTS * POSE_FLOATS * 4;
pub const HAND_SECTION_BYTES: usize = HAND_JOINTS * POSE_FLOATS * 4;
/// The largest packet: all three sections present.
pub const MAX_PACKET_BYTES: usize = HEADER_BYTES + BODY_SECTION_BYTES + 2 * HAND_SECTION_BYTES;

/// Flag bits.
pub const FLAG_BODY: u16 = 1;
pub const FLAG_LEFT_HAND: u16 = 2;
pub const FLAG_RIGHT_HAND: u16 = 4;
const KNOWN_FLAGS: u16 = FLAG_BODY | FLAG_LEFT_HAND | FLAG_RIGHT_HAND;

/// Quaternions whose norm is further than this from 1 are rejected (f32 senders
/// normalize to ~1e-7; anything this far off is not a rotation).
pub const QUAT_NORM_TOLERANCE: f32 = 1e-2;

/// OpenXR hand joint names in XR_HAND_JOINT order.
pub const XR_HAND_JOINT_NAMES: [&str; HAND_JOINTS] = [
    "palm", "wrist", "thumb_metacarpal", "thumb_proximal", "thumb_distal", "thumb_tip", "index_metacarpal",
    "index_proximal", "index_intermediate", "index_distal", "index_tip", "middle_metacarpal", "middle_proximal",
    "middle_intermediate", "middle_distal", "middle_tip", "ring_metacarpal", "ring_proximal", "ring_intermediate",
    "ring_distal", "ring_tip", "little_metacarpal", "little_proximal", "little_intermediate", "little_distal",
    "little_tip",
];

/// SMPL-24 joint names: the canonical 22, then the two hand joints.
pub const SMPL24_NAMES: [&str; BODY_JOINTS] = [
    "pelvis", "l_hip", "r_hip", "spine1", "l_knee", "r_knee", "spine2", "l_ankle", "r_ankle", "spine3", "l_foot",
    "r_foot", "neck", "l_collar", "r_collar", "head", "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_wrist",
    "r_wrist", "l_hand", "r_hand",
];

/// One pose: position (m) and orientation (w, x, y, z), XR world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XrPose {
    pub pos: [f32; 3],
    pub quat: [f32; 4],
}

impl XrPose {
    pub const IDENTITY: XrPose = XrPose { pos: [0.0; 3], quat: [1.0, 0.0, 0.0, 0.0] };
}

/// One decoded XR packet. Sections whose flag is clear hold no data (their contents
/// are unspecified and must not be read).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XrPacket {
    pub seq: u32,
    /// Sender clock (s); only differences matter.
    pub time: f64,
    pub flags: u16,
    pub body: [XrPose; BODY_JOINTS],
    /// Left hand, then right hand.
    pub hands: [[XrPose; HAND_JOINTS]; 2],
}

impl Default for XrPacket {
    fn default() -> Self {
        XrPacket {
            seq: 0,
            time: 0.0,
            flags: 0,
            body: [XrPose::IDENTITY; BODY_JOINTS],
            hands: [[XrPose::IDENTITY; HAND_JOINTS]; 2],
        }
    }
}

impl XrPacket {
    pub fn body_valid(&self) -> bool {
        self.flags & FLAG_BODY != 0
    }

    /// Hand `side` (0 left, 1 right) is valid.
    pub fn hand_valid(&self, side: usize) -> bool {
        self.flags & if side == 0 { FLAG_LEFT_HAND } else { FLAG_RIGHT_HAND } != 0
    }

    /// Bytes this packet occupies on the wire.
    pub fn encoded_len(&self) -> usize {
        encoded_len(self.flags)
    }
}

/// Wire length for a flag set.
pub fn encoded_len(flags: u16) -> usize {
    let mut n = HEADER_BYTES;
    if flags & FLAG_BODY != 0 {
        n += BODY_SECTION_BYTES;
    }
    if flags & FLAG_LEFT_HAND != 0 {
        n += HAND_SECTION_BYTES;
    }
    if flags & FLAG_RIGHT_HAND != 0 {
        n += HAND_SECTION_BYTES;
    }
    n
}

/// Which section a bad value was found in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Section {
    Header,
    Body,
    LeftHand,
    RightHand,
}

impl std::fmt::Display for Section {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Section::Header => "header",
            Section::Body => "body",
            Section::LeftHand => "left hand",
            Section::RightHand => "right hand",
        })
    }
}

/// Why a datagram is not a valid XR packet.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("packet of {got} bytes is shorter than the {need} its header requires")]
    Truncated { need: usize, got: usize },
    #[error("packet of {got} bytes is longer than the {expected} its flags describe")]
    Oversized { expected: usize, got: usize },
    #[error("bad magic {0:02x?} (expected \"BHXR\")")]
    BadMagic([u8; 4]),
    #[error("protocol version {0} is not supported (this build reads version {VERSION})")]
    WrongVersion(u16),
    #[error("unknown flag bits {0:#06x}")]
    UnknownFlags(u16),
    #[error("non-finite sender time")]
    NonFiniteTime,
    #[error("{section} joint {joint}: non-finite value")]
    NonFinite { section: Section, joint: usize },
    #[error("{section} joint {joint}: quaternion norm {norm} is not 1")]
    NotUnitQuaternion { section: Section, joint: usize, norm: f32 },
}

fn put_pose(out: &mut [u8], p: &XrPose) {
    let vals = [p.pos[0], p.pos[1], p.pos[2], p.quat[0], p.quat[1], p.quat[2], p.quat[3]];
    for (k, v) in vals.iter().enumerate() {
        out[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
    }
}

/// Writes `packet` into `out` and returns the byte count. `out` must hold
/// [`XrPacket::encoded_len`] bytes ([`MAX_PACKET_BYTES`] always suffices).
pub fn encode_into(packet: &XrPacket, out: &mut [u8]) -> usize {
    let n = packet.encoded_len();
    assert!(out.len() >= n, "encode buffer of {} bytes is smaller than the packet's {n}", out.len());
    out[0..4].copy_from_slice(&MAGIC);
    out[4..6].copy_from_slice(&VERSION.to_le_bytes());
    out[6..8].copy_from_slice(&packet.flags.to_le_bytes());
    out[8..12].copy_from_slice(&packet.seq.to_le_bytes());
    out[12..20].copy_from_slice(&packet.time.to_le_bytes());
    let mut at = HEADER_BYTES;
    let pose_bytes = POSE_FLOATS * 4;
    if packet.body_valid() {
        for p in &packet.body {
            put_pose(&mut out[at..at + pose_bytes], p);
            at += pose_bytes;
        }
    }
    for side in 0..2 {
        if packet.hand_valid(side) {
            for p in &packet.hands[side] {
                put_pose(&mut out[at..at + pose_bytes], p);
                at += pose_bytes;
            }
        }
    }
    debug_assert_eq!(at, n);
    n
}

/// The packet as a new byte vector.
pub fn encode(packet: &XrPacket) -> Vec<u8> {
    let mut v = vec![0u8; packet.encoded_len()];
    encode_into(packet, &mut v);
    v
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn read_section(bytes: &[u8], at: usize, section: Section, out: &mut [XrPose]) -> Result<(), DecodeError> {
    for (j, pose) in out.iter_mut().enumerate() {
        let base = at + j * POSE_FLOATS * 4;
        let mut v = [0f32; POSE_FLOATS];
        for (k, x) in v.iter_mut().enumerate() {
            *x = f32_at(bytes, base + 4 * k);
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(DecodeError::NonFinite { section, joint: j });
        }
        let norm = (v[3] * v[3] + v[4] * v[4] + v[5] * v[5] + v[6] * v[6]).sqrt();
        if (norm - 1.0).abs() > QUAT_NORM_TOLERANCE {
            return Err(DecodeError::NotUnitQuaternion { section, joint: j, norm });
        }
        *pose = XrPose { pos: [v[0], v[1], v[2]], quat: [v[3], v[4], v[5], v[6]] };
    }
    Ok(())
}

/// Decodes `bytes` into `out` without allocating. On error `out` may be partly
/// overwritten; it is only meaningful after `Ok`.
pub fn decode_into(bytes: &[u8], out: &mut XrPacket) -> Result<(), DecodeError> {
    if bytes.len() < HEADER_BYTES {
        return Err(DecodeError::Truncated { need: HEADER_BYTES, got: bytes.len() });
    }
    let magic = [bytes[0], bytes[1], bytes[2], bytes[3]];
    if magic != MAGIC {
        return Err(DecodeError::BadMagic(magic));
    }
    let version = u16::from_le_bytes([bytes[4], bytes[5]]);
    if version != VERSION {
        return Err(DecodeError::WrongVersion(version));
    }
    let flags = u16::from_le_bytes([bytes[6], bytes[7]]);
    if flags & !KNOWN_FLAGS != 0 {
        return Err(DecodeError::UnknownFlags(flags & !KNOWN_FLAGS));
    }
    let need = encoded_len(flags);
    if bytes.len() < need {
        return Err(DecodeError::Truncated { need, got: bytes.len() });
    }
    if bytes.len() > need {
        return Err(DecodeError::Oversized { expected: need, got: bytes.len() });
    }
    let seq = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    let mut t = [0u8; 8];
    t.copy_from_slice(&bytes[12..20]);
    let time = f64::from_le_bytes(t);
    if !time.is_finite() {
        return Err(DecodeError::NonFiniteTime);
    }
    let mut at = HEADER_BYTES;
    if flags & FLAG_BODY != 0 {
        read_section(bytes, at, Section::Body, &mut out.body)?;
        at += BODY_SECTION_BYTES;
    }
    for (side, (flag, section)) in [(FLAG_LEFT_HAND, Section::LeftHand), (FLAG_RIGHT_HAND, Section::RightHand)].into_iter().enumerate() {
        if flags & flag != 0 {
            read_section(bytes, at, section, &mut out.hands[side])?;
            at += HAND_SECTION_BYTES;
        }
    }
    out.seq = seq;
    out.time = time;
    out.flags = flags;
    Ok(())
}

/// Decodes `bytes` into a new packet.
pub fn decode(bytes: &[u8]) -> Result<XrPacket, DecodeError> {
    let mut p = XrPacket::default();
    decode_into(bytes, &mut p)?;
    Ok(p)
}
