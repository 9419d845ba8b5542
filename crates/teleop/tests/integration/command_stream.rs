//! The outgoing command datagram: exact round trip over UDP, checked lengths, and the
//! joint-name hash a robot-side bridge compares.

use bodyhand_teleop::command_stream::*;
use std::net::UdpSocket;
use std::time::Duration;

#[test]
fn names_hash_is_fnv1a_of_the_newline_joined_names() {
    // Published FNV-1a 64 test vectors.
    assert_eq!(names_hash(&[""; 0]), 0xcbf2_9ce4_8422_2325);
    assert_eq!(names_hash(&["a"]), 0xaf63_dc4c_8601_ec8c);
    assert_eq!(names_hash(&["foobar"]), 0x8594_4171_f739_67e8);
    assert_ne!(names_hash(&["ab", "c"]), names_hash(&["a", "bc"]));
}

#[test]
fn commands_round_trip_over_udp() {
    let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
    rx.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    let names: Vec<String> = (0..61).map(|i| format!("joint_{i}")).collect();
    let mut tx = CommandSender::new(rx.local_addr().unwrap(), &names, None).unwrap();
    let targets: Vec<f64> = (0..61).map(|i| (i as f64 * 0.37).sin()).collect();
    let cmd = CommandOut { seq: 42, time: 1.25, state: 1, tracking: true, engaged: true, estop: false, authority: 0.5, targets: &targets };
    assert!(tx.send(&cmd));
    let mut buf = [0u8; 2048];
    let n = rx.recv(&mut buf).unwrap();
    assert_eq!(n, encoded_len(61));
    let p = decode(&buf[..n]).unwrap();
    let stream_id = tx.stream_id();
    assert_eq!(
        p,
        CommandPacket {
            seq: 42,
            stream_id,
            time: 1.25,
            state: 1,
            tracking: true,
            engaged: true,
            estop: false,
            tagged: false,
            authority: 0.5,
            names_hash: names_hash(&names),
            targets
        }
    );
    assert!(matches!(decode(&buf[..n - 1]), Err(CommandDecodeError::Length { .. })));
    assert!(matches!(decode(&buf[..10]), Err(CommandDecodeError::Length { .. })));
    let mut bad = buf[..n].to_vec();
    bad[4] = 9;
    assert!(matches!(decode(&bad), Err(CommandDecodeError::WrongVersion(9))));
}

/// The robot side's check of a signed command stream: the tag, the joint list and the
/// (stream id, sequence) order; a captured command replayed later is refused, a
/// restarted runtime (newer stream id) accepted.
#[test]
fn signed_commands_are_checked_by_tag_and_order() {
    use bodyhand_teleop::auth::{LinkKey, Order};
    let key = LinkKey::from_bytes(b"0123456789abcdef0123456789abcdef").unwrap();
    let names: Vec<String> = (0..5).map(|i| format!("j{i}")).collect();
    let hash = names_hash(&names);
    let targets = [0.1, 0.2, 0.3, 0.4, 0.5];
    let packet = |seq: u32, stream: u32, k: Option<&LinkKey>| {
        let mut v = Vec::new();
        encode_into(
            &CommandOut {
                seq,
                time: seq as f64 * 0.02,
                state: 0,
                tracking: true,
                engaged: true,
                estop: false,
                authority: 1.0,
                targets: &targets,
            },
            hash,
            stream,
            k,
            &mut v,
        );
        v
    };
    let mut check = CommandCheck::new(Some(key.clone()), hash);
    let first = packet(1, 10, Some(&key));
    assert_eq!(first.len(), encoded_len(5) + 32);
    assert!(check.accept(&first).unwrap().tagged);
    assert!(check.accept(&packet(2, 10, Some(&key))).is_ok());
    assert_eq!(check.accept(&first), Err(CommandRejection::Order(Order::Older)), "replayed");
    assert_eq!(check.accept(&packet(3, 10, None)), Err(CommandRejection::BadMac), "unsigned");
    let wrong = LinkKey::from_bytes(&[1u8; 16]).unwrap();
    assert_eq!(check.accept(&packet(3, 10, Some(&wrong))), Err(CommandRejection::BadMac), "another key");
    let mut flipped = packet(3, 10, Some(&key));
    flipped[40] ^= 4;
    assert_eq!(check.accept(&flipped), Err(CommandRejection::BadMac), "a changed target");
    assert!(check.accept(&packet(0, 11, Some(&key))).is_ok(), "a restarted runtime");
    assert_eq!(check.accept(&packet(5, 10, Some(&key))), Err(CommandRejection::Order(Order::OldStream)));
    // No targets: nothing to command yet, still a valid datagram.
    let mut v = Vec::new();
    encode_into(
        &CommandOut { seq: 1, time: 0.0, state: 2, tracking: false, engaged: false, estop: false, authority: 0.0, targets: &[] },
        hash,
        12,
        Some(&key),
        &mut v,
    );
    assert!(check.accept(&v).unwrap().targets.is_empty());
}
