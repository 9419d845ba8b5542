//! The XR packet codec: exact round trips, and a typed error (never a panic) for any
//! other input — random bytes, every truncation, NaN/inf fields, wrong magic/version.

use bodyhand_teleop::protocol::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_unit_quat(rng: &mut ChaCha8Rng) -> [f32; 4] {
    let q: [f32; 4] = [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)];
    let n = q.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-3);
    q.map(|x| x / n)
}

fn random_packet(rng: &mut ChaCha8Rng, flags: u16) -> XrPacket {
    let mut p = XrPacket { seq: rng.gen(), time: rng.gen_range(0.0..1e5), flags, ..Default::default() };
    for pose in p.body.iter_mut().chain(p.hands.iter_mut().flatten()) {
        *pose = XrPose { pos: [rng.gen_range(-3.0..3.0), rng.gen_range(0.0..2.0), rng.gen_range(-3.0..3.0)], quat: random_unit_quat(rng) };
    }
    p
}

/// Equal on every section the flags mark valid.
fn same_valid(a: &XrPacket, b: &XrPacket) -> bool {
    a.seq == b.seq
        && a.time.to_bits() == b.time.to_bits()
        && a.flags == b.flags
        && (!a.body_valid() || a.body == b.body)
        && (0..2).all(|s| !a.hand_valid(s) || a.hands[s] == b.hands[s])
}

#[test]
fn round_trip_is_exact_for_every_flag_combination() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for flags in 0..8u16 {
        let p = random_packet(&mut rng, flags);
        let bytes = encode(&p, None);
        assert_eq!(bytes.len(), encoded_len(flags));
        let q = decode(&bytes).expect("valid packet decodes");
        assert!(same_valid(&p, &q), "flags {flags}");
        assert!(!q.tagged());
    }
    assert_eq!(encoded_len(7 | FLAG_MAC), MAX_PACKET_BYTES);
}

#[test]
fn every_truncation_and_extension_is_an_error() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let bytes = encode(&random_packet(&mut rng, FLAG_BODY | FLAG_LEFT_HAND | FLAG_RIGHT_HAND), None);
    for n in 0..bytes.len() {
        match decode(&bytes[..n]) {
            Err(DecodeError::Truncated { got, .. }) => assert_eq!(got, n),
            other => panic!("length {n}: expected Truncated, got {other:?}"),
        }
    }
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(matches!(decode(&longer), Err(DecodeError::Oversized { .. })));
}

#[test]
fn random_bytes_never_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut ok = 0;
    for i in 0..20_000 {
        let len = rng.gen_range(0..MAX_PACKET_BYTES + 64);
        let mut b: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
        // Half the inputs get a valid header so that the section parsing is reached.
        if i % 2 == 0 && b.len() >= HEADER_BYTES {
            b[..4].copy_from_slice(&MAGIC);
            b[4..6].copy_from_slice(&VERSION.to_le_bytes());
            b[6..8].copy_from_slice(&(rng.gen_range(0..8u16)).to_le_bytes());
            b[24] = rng.gen_range(0..3);
            b[25] = 0;
        }
        if decode(&b).is_ok() {
            ok += 1;
        }
    }
    // Random floats are almost never unit quaternions: nothing with a section decodes.
    assert!(ok < 100, "{ok} random inputs decoded");
}

#[test]
fn flipped_bytes_of_a_valid_packet_never_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let good = encode(&random_packet(&mut rng, FLAG_BODY | FLAG_RIGHT_HAND), None);
    for _ in 0..20_000 {
        let mut b = good.clone();
        for _ in 0..rng.gen_range(1..4) {
            let at = rng.gen_range(0..b.len());
            b[at] ^= 1 << rng.gen_range(0..8);
        }
        let _ = decode(&b);
    }
}

fn with_float(bytes: &[u8], float_index: usize, v: f32) -> Vec<u8> {
    let mut b = bytes.to_vec();
    let at = HEADER_BYTES + 4 * float_index;
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
    b
}

#[test]
fn non_finite_fields_name_their_section_and_joint() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let bytes = encode(&random_packet(&mut rng, FLAG_BODY | FLAG_LEFT_HAND | FLAG_RIGHT_HAND), None);
    let body_floats = BODY_JOINTS * POSE_FLOATS;
    let hand_floats = HAND_JOINTS * POSE_FLOATS;
    for (idx, section, joint) in [
        (0, Section::Body, 0),
        (3 * POSE_FLOATS + 5, Section::Body, 3),
        (body_floats + 2, Section::LeftHand, 0),
        (body_floats + 25 * POSE_FLOATS + 6, Section::LeftHand, 25),
        (body_floats + hand_floats + 10 * POSE_FLOATS + 1, Section::RightHand, 10),
    ] {
        for v in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let e = decode(&with_float(&bytes, idx, v)).unwrap_err();
            assert_eq!(e, DecodeError::NonFinite { section, joint }, "float {idx} = {v}");
        }
    }
    let mut b = bytes.clone();
    b[12..20].copy_from_slice(&f64::NAN.to_le_bytes());
    assert_eq!(decode(&b).unwrap_err(), DecodeError::NonFiniteTime);
    // A quaternion that is not a rotation.
    let e = decode(&with_float(&bytes, 3, 3.0)).unwrap_err();
    assert!(matches!(e, DecodeError::NotUnitQuaternion { section: Section::Body, joint: 0, .. }), "{e:?}");
}

#[test]
fn wrong_magic_version_and_flags_are_rejected() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let bytes = encode(&random_packet(&mut rng, FLAG_BODY), None);
    let mut b = bytes.clone();
    b[0] = b'X';
    assert!(matches!(decode(&b), Err(DecodeError::BadMagic(_))));
    let mut b = bytes.clone();
    b[4..6].copy_from_slice(&1u16.to_le_bytes());
    assert_eq!(decode(&b).unwrap_err(), DecodeError::WrongVersion(1), "version 1 packets are refused");
    let mut b = bytes.clone();
    b[6..8].copy_from_slice(&(FLAG_BODY | 0x40).to_le_bytes());
    assert_eq!(decode(&b).unwrap_err(), DecodeError::UnknownFlags(0x40));
    // Errors print as one line.
    assert!(!decode(&b).unwrap_err().to_string().contains('\n'));
    // An operator mode other than 0, 1, 2 and a reserved byte other than 0.
    let mut b = bytes.clone();
    b[24] = 3;
    assert_eq!(decode(&b).unwrap_err(), DecodeError::BadMode(3));
    let mut b = bytes.clone();
    b[25] = 1;
    assert_eq!(decode(&b).unwrap_err(), DecodeError::Reserved(1));
}

/// A signed packet: the tag verifies with the key, not with another one, and not after
/// any change of the header (the sequence number and stream id are inside the MAC).
#[test]
fn signed_packets_verify_only_unchanged_and_with_their_key() {
    use bodyhand_teleop::auth::LinkKey;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let key = LinkKey::from_bytes(&[7u8; 32]).unwrap();
    let other = LinkKey::from_bytes(&[8u8; 32]).unwrap();
    let mut p = random_packet(&mut rng, FLAG_BODY | FLAG_LEFT_HAND);
    p.stream_id = 99;
    p.mode = OperatorMode::EStop;
    let bytes = encode(&p, Some(&key));
    assert_eq!(bytes.len(), encoded_len(FLAG_BODY | FLAG_LEFT_HAND) + 32);
    let q = decode(&bytes).unwrap();
    assert!(
        q.tagged() && same_valid(&p, &XrPacket { flags: q.flags & !FLAG_MAC, ..q }) && q.stream_id == 99 && q.mode == OperatorMode::EStop
    );
    assert!(key.verify_datagram(&bytes));
    assert!(!other.verify_datagram(&bytes));
    for at in [8, 12, 20, 24, HEADER_BYTES + 5, bytes.len() - 1] {
        let mut b = bytes.clone();
        b[at] ^= 1;
        assert!(!key.verify_datagram(&b), "byte {at} flipped");
    }
    // Without its tag (flag cleared, tag cut off) it is a valid but unsigned packet.
    let mut b = bytes[..bytes.len() - 32].to_vec();
    b[6..8].copy_from_slice(&(FLAG_BODY | FLAG_LEFT_HAND).to_le_bytes());
    assert!(!decode(&b).unwrap().tagged());
}

/// Finite but absurd poses are refused by the plausibility check, a person's are not.
#[test]
fn implausible_poses_are_refused() {
    let mut p = XrPacket { flags: FLAG_BODY | FLAG_LEFT_HAND, ..Default::default() };
    for (j, pose) in p.body.iter_mut().enumerate() {
        pose.pos = [0.1 * (j % 3) as f32, 0.9 + 0.03 * j as f32, 0.05];
    }
    for (j, pose) in p.hands[0].iter_mut().enumerate() {
        pose.pos = [-0.3 + 0.005 * j as f32, 1.3, 0.1];
    }
    let limits = PlausibleBody::default();
    assert_eq!(check_plausible(&p, &limits), Ok(()));
    let mut far = p;
    for pose in far.body.iter_mut().chain(far.hands[0].iter_mut()) {
        pose.pos[0] += 1e6;
    }
    let e = check_plausible(&far, &limits).unwrap_err();
    assert!(e.to_string().contains("XR origin"), "{e}");
    let mut spread = p;
    spread.body[15].pos[1] += 3.0;
    assert!(matches!(check_plausible(&spread, &limits), Err(Implausible { section: Section::Body, joint: 15, .. })));
    let mut hand = p;
    hand.hands[0][10].pos[2] += 1.0;
    assert!(matches!(check_plausible(&hand, &limits), Err(Implausible { section: Section::LeftHand, joint: 10, .. })));
    // A hand whose flag is clear is not looked at.
    hand.flags = FLAG_BODY;
    assert_eq!(check_plausible(&hand, &limits), Ok(()));
}

#[test]
fn body_section_order_is_the_canonical_body_then_the_two_hands() {
    // The body section's pose order is the wire format: the canonical 22 SMPL joints,
    // then l_hand, r_hand.
    assert_eq!(SMPL24_NAMES.len(), BODY_JOINTS);
    assert_eq!(SMPL24_NAMES[..22], bodyhand_motion::canonical::BODY_JOINTS);
    assert_eq!((SMPL24_NAMES[0], SMPL24_NAMES[15], SMPL24_NAMES[20], SMPL24_NAMES[21]), ("pelvis", "head", "l_wrist", "r_wrist"));
    assert_eq!(SMPL24_NAMES[22..], ["l_hand", "r_hand"]);
}
