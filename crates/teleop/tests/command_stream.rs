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
    let mut tx = CommandSender::new(rx.local_addr().unwrap(), &names).unwrap();
    let targets: Vec<f64> = (0..61).map(|i| (i as f64 * 0.37).sin()).collect();
    let cmd = CommandOut { seq: 42, time: 1.25, state: 1, tracking: true, authority: 0.5, targets: &targets };
    assert!(tx.send(&cmd));
    let mut buf = [0u8; 2048];
    let n = rx.recv(&mut buf).unwrap();
    assert_eq!(n, encoded_len(61));
    let p = decode(&buf[..n]).unwrap();
    assert_eq!(p, CommandPacket { seq: 42, time: 1.25, state: 1, tracking: true, authority: 0.5, names_hash: names_hash(&names), targets });
    assert!(matches!(decode(&buf[..n - 1]), Err(CommandDecodeError::Length { .. })));
    assert!(matches!(decode(&buf[..10]), Err(CommandDecodeError::Length { .. })));
    let mut bad = buf[..n].to_vec();
    bad[4] = 9;
    assert!(matches!(decode(&bad), Err(CommandDecodeError::WrongVersion(9))));
}
