//! The XR input packet (docs/teleop-protocol.md §1): one datagram per tracking sample,
//! little-endian, versioned. A header (magic, version, flags, sequence, sender time,
//! stream id, operator mode) is followed by the sections the flags mark valid, in order:
//! the SMPL-24 body, the left hand, the right hand (OpenXR 26 joints each), and, when
//! flag bit 15 is set, a 32-byte HMAC-SHA256 tag over everything before it ([`crate::auth`]).
//! Every pose is position xyz (m) and orientation wxyz, f32, in the XR world frame
//! (OpenXR: Y up, -Z forward, X right).
//!
//! Decoding checks the structure (length, magic, version, flags, finiteness, unit
//! quaternions) and returns a [`DecodeError`]; no input makes it panic. Whether the tag
//! is right, whether the packet is newer than the last one and whether its poses are
//! those of a person ([`check_plausible`]) are the receiver's further checks.

use crate::auth::{LinkKey, MAC_BYTES};
use bodyhand_fileio::InvalidSetting;
use bodyhand_motion::canonical;

/// First four bytes of every XR packet.
pub const MAGIC: [u8; 4] = *b"BHXR";
/// The protocol version this crate reads and writes (1: no stream id, operator mode or tag).
pub const VERSION: u16 = 2;
/// magic (4) + version (2) + flags (2) + sequence (4) + sender time (8) + stream id (4)
/// + operator mode (1) + reserved (1).
pub const HEADER_BYTES: usize = 26;
/// Floats per pose: position xyz, quaternion wxyz.
pub const POSE_FLOATS: usize = 7;
/// SMPL-24 body joints: the 22 canonical ones, then l_hand, r_hand.
pub const BODY_JOINTS: usize = 24;
/// OpenXR hand joints (XR_HAND_JOINT_COUNT_EXT).
pub const HAND_JOINTS: usize = 26;
pub const BODY_SECTION_BYTES: usize = BODY_JOINTS * POSE_FLOATS * 4;
pub const HAND_SECTION_BYTES: usize = HAND_JOINTS * POSE_FLOATS * 4;
/// The largest packet: all three sections and the tag present.
pub const MAX_PACKET_BYTES: usize = HEADER_BYTES + BODY_SECTION_BYTES + 2 * HAND_SECTION_BYTES + MAC_BYTES;

/// Flag bits.
pub const FLAG_BODY: u16 = 1;
pub const FLAG_LEFT_HAND: u16 = 2;
pub const FLAG_RIGHT_HAND: u16 = 4;
/// A 32-byte HMAC-SHA256 tag follows the sections.
pub const FLAG_MAC: u16 = 1 << 15;
const KNOWN_FLAGS: u16 = FLAG_BODY | FLAG_LEFT_HAND | FLAG_RIGHT_HAND | FLAG_MAC;

/// What the operator asks of the robot (header byte 24). The runtime acts on changes
/// of this value between accepted packets (and on its first value).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum OperatorMode {
    /// Not commanding: the robot blends to (or stays at) its hold pose.
    Disengaged,
    /// Follow the operator. The default, so that a plain streaming sender engages.
    #[default]
    Engaged,
    /// Stop: hold the measured pose now; only a later Engaged re-engages.
    EStop,
}

impl OperatorMode {
    pub fn code(self) -> u8 {
        match self {
            OperatorMode::Disengaged => 0,
            OperatorMode::Engaged => 1,
            OperatorMode::EStop => 2,
        }
    }

    pub fn from_code(c: u8) -> Option<OperatorMode> {
        match c {
            0 => Some(OperatorMode::Disengaged),
            1 => Some(OperatorMode::Engaged),
            2 => Some(OperatorMode::EStop),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            OperatorMode::Disengaged => "disengaged",
            OperatorMode::Engaged => "engaged",
            OperatorMode::EStop => "estop",
        }
    }
}

/// Quaternions whose norm is further than this from 1 are rejected (f32 senders
/// normalize to ~1e-7; anything this far off is not a rotation).
pub const QUAT_NORM_TOLERANCE: f32 = 1e-2;

/// OpenXR hand joint names in XR_HAND_JOINT order.
pub const XR_HAND_JOINT_NAMES: [&str; HAND_JOINTS] = [
    "palm",
    "wrist",
    "thumb_metacarpal",
    "thumb_proximal",
    "thumb_distal",
    "thumb_tip",
    "index_metacarpal",
    "index_proximal",
    "index_intermediate",
    "index_distal",
    "index_tip",
    "middle_metacarpal",
    "middle_proximal",
    "middle_intermediate",
    "middle_distal",
    "middle_tip",
    "ring_metacarpal",
    "ring_proximal",
    "ring_intermediate",
    "ring_distal",
    "ring_tip",
    "little_metacarpal",
    "little_proximal",
    "little_intermediate",
    "little_distal",
    "little_tip",
];

/// SMPL-24 joint names: the canonical 22 ([`canonical::BODY_JOINTS`], one list for
/// both), then the two hand joints.
pub const SMPL24_NAMES: [&str; BODY_JOINTS] = {
    const _: () = assert!(canonical::BODY_JOINTS.len() + 2 == BODY_JOINTS);
    let mut names = [""; BODY_JOINTS];
    let mut i = 0;
    while i < canonical::BODY_JOINTS.len() {
        names[i] = canonical::BODY_JOINTS[i];
        i += 1;
    }
    names[BODY_JOINTS - 2] = "l_hand";
    names[BODY_JOINTS - 1] = "r_hand";
    names
};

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
    /// Section flags (body, hands); the tag flag is set by the encoder when it signs.
    pub flags: u16,
    /// Chosen by the sender at its start and newer (serial order) after every restart
    /// or clock step, so the receiver re-joins it instead of taking it for a replay.
    pub stream_id: u32,
    pub mode: OperatorMode,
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
            stream_id: 0,
            mode: OperatorMode::default(),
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

    /// True when the datagram carried a tag (checked by the receiver, not the decoder).
    pub fn tagged(&self) -> bool {
        self.flags & FLAG_MAC != 0
    }

    /// Bytes this packet occupies on the wire unsigned (a signed one has [`MAC_BYTES`] more).
    pub fn encoded_len(&self) -> usize {
        encoded_len(self.flags & !FLAG_MAC)
    }
}

/// Wire length for a flag set (the tag included when [`FLAG_MAC`] is set).
pub fn encoded_len(flags: u16) -> usize {
    let mut n = HEADER_BYTES;
    if flags & FLAG_MAC != 0 {
        n += MAC_BYTES;
    }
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
    #[error("operator mode {0} is not 0 (disengaged), 1 (engaged) or 2 (e-stop)")]
    BadMode(u8),
    #[error("reserved header byte is {0}, not 0")]
    Reserved(u8),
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

/// Writes `packet` into `out` and returns the byte count; with `key`, signed (flag bit
/// 15 and the tag). `out` must hold [`MAX_PACKET_BYTES`].
pub fn encode_into(packet: &XrPacket, key: Option<&LinkKey>, out: &mut [u8]) -> usize {
    let flags = (packet.flags & !FLAG_MAC) | if key.is_some() { FLAG_MAC } else { 0 };
    let n = encoded_len(flags);
    assert!(out.len() >= n, "encode buffer of {} bytes is smaller than the packet's {n}", out.len());
    out[0..4].copy_from_slice(&MAGIC);
    out[4..6].copy_from_slice(&VERSION.to_le_bytes());
    out[6..8].copy_from_slice(&flags.to_le_bytes());
    out[8..12].copy_from_slice(&packet.seq.to_le_bytes());
    out[12..20].copy_from_slice(&packet.time.to_le_bytes());
    out[20..24].copy_from_slice(&packet.stream_id.to_le_bytes());
    out[24] = packet.mode.code();
    out[25] = 0;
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
    if let Some(k) = key {
        let tag = k.tag(&out[..at]);
        out[at..at + MAC_BYTES].copy_from_slice(&tag);
        at += MAC_BYTES;
    }
    debug_assert_eq!(at, n);
    n
}

/// The packet as a new byte vector (signed with `key` if given).
pub fn encode(packet: &XrPacket, key: Option<&LinkKey>) -> Vec<u8> {
    let mut v = vec![0u8; MAX_PACKET_BYTES];
    let n = encode_into(packet, key, &mut v);
    v.truncate(n);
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

/// Decodes `bytes` into `out` without allocating (the tag, if any, is not checked: see
/// [`LinkKey::verify_datagram`]). On error `out` may be partly overwritten; it is only
/// meaningful after `Ok`.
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
    let stream_id = u32::from_le_bytes([bytes[20], bytes[21], bytes[22], bytes[23]]);
    let mode = OperatorMode::from_code(bytes[24]).ok_or(DecodeError::BadMode(bytes[24]))?;
    if bytes[25] != 0 {
        return Err(DecodeError::Reserved(bytes[25]));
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
    out.stream_id = stream_id;
    out.mode = mode;
    Ok(())
}

/// Decodes `bytes` into a new packet.
pub fn decode(bytes: &[u8]) -> Result<XrPacket, DecodeError> {
    let mut p = XrPacket::default();
    decode_into(bytes, &mut p)?;
    Ok(p)
}

/// Bounds of a plausible human body in the XR world (`[input]` of configs/teleop.toml).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlausibleBody {
    /// Largest distance (m) of any joint from the XR world origin (the stage floor).
    pub max_position_m: f32,
    /// Largest distance (m) of a body joint from the pelvis.
    pub max_body_extent_m: f32,
    /// Largest distance (m) of a hand joint from that hand's wrist joint.
    pub max_hand_extent_m: f32,
}

impl Default for PlausibleBody {
    fn default() -> Self {
        PlausibleBody { max_position_m: 20.0, max_body_extent_m: 2.0, max_hand_extent_m: 0.4 }
    }
}

impl PlausibleBody {
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        for (name, v) in [
            ("max_position_m", self.max_position_m),
            ("max_body_extent_m", self.max_body_extent_m),
            ("max_hand_extent_m", self.max_hand_extent_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(InvalidSetting::new(format!("input.{name}"), v, "must be a positive distance (m)"));
            }
        }
        Ok(())
    }
}

/// Where a decoded packet leaves the plausible human workspace.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{section} joint {joint} is {distance} m from {from}, more than the {limit} m a person reaches")]
pub struct Implausible {
    pub section: Section,
    pub joint: usize,
    pub distance: f32,
    pub limit: f32,
    pub from: &'static str,
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Checks that the valid sections are a person's: finite but absurd positions (1e6 m,
/// a body spread over metres, a hand far from its wrist) are refused.
pub fn check_plausible(p: &XrPacket, b: &PlausibleBody) -> Result<(), Implausible> {
    let far = |section, joint, distance, limit, from| Err(Implausible { section, joint, distance, limit, from });
    let sections: [(bool, Section, &[XrPose], usize, f32); 3] = [
        (p.body_valid(), Section::Body, &p.body, 0, b.max_body_extent_m),
        (p.hand_valid(0), Section::LeftHand, &p.hands[0], crate::convert::XR_WRIST, b.max_hand_extent_m),
        (p.hand_valid(1), Section::RightHand, &p.hands[1], crate::convert::XR_WRIST, b.max_hand_extent_m),
    ];
    for &(valid, section, poses, root, extent) in &sections {
        if !valid {
            continue;
        }
        let origin = poses[root].pos;
        for (j, pose) in poses.iter().enumerate() {
            let d0 = dist(pose.pos, [0.0; 3]);
            if !(d0 <= b.max_position_m) {
                return far(section, j, d0, b.max_position_m, "the XR origin");
            }
            let d = dist(pose.pos, origin);
            if !(d <= extent) {
                return far(section, j, d, extent, if section == Section::Body { "the pelvis" } else { "its wrist" });
            }
        }
    }
    Ok(())
}
