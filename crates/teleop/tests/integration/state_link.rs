//! The robot's state coming back over the command link (BHST, docs/teleop-protocol.md
//! §3): a robot on localhost answers the command stream; its packets become the state
//! the controller observes, and malformed, mismatched, stale and foreign packets are
//! counted and dropped.

use bodyhand_robot::Robot;
use bodyhand_teleop::command_stream::{names_hash, CommandOut};
use bodyhand_teleop::runtime::CommandSink;
use bodyhand_teleop::state_stream::{encode, StatePacket};
use bodyhand_teleop::{Authentication, LinkKey, RobotLink};
use std::net::UdpSocket;
use std::time::Duration;

fn ao29() -> Robot {
    Robot::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/robots/ao29/ao29.toml")).unwrap()
}

/// Polls until a datagram sent to the link has been read (the loopback delivers at once,
/// but the read is non-blocking). Bounded by a count of polls, not by a deadline: a
/// loaded machine only makes it poll longer.
fn poll_until(link: &mut RobotLink, received: u64) -> bool {
    let mut fresh = false;
    for _ in 0..5000 {
        fresh |= link.poll_state().expect("the link carries state");
        if link.counters.received >= received {
            return fresh;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    panic!("no datagram arrived");
}

#[test]
fn state_packets_become_the_robot_state_and_bad_ones_are_counted() {
    let robot = ao29();
    let names: Vec<&str> = robot.body_joints.iter().chain(&robot.hand_joints).map(|j| j.name.as_str()).collect();
    let n = names.len();
    let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
    peer.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    let mut link = RobotLink::new(&robot, peer.local_addr().unwrap(), &Authentication::FirstSenderOnly).unwrap();
    assert!(link.state().is_none(), "no state before the robot reports one");
    let targets = vec![0.0; n];
    link.send(
        &CommandOut { seq: 0, time: 0.0, state: 0, tracking: true, engaged: true, estop: false, authority: 1.0, targets: &targets },
        None,
    );
    let mut buf = [0u8; 4096];
    let (_, link_addr) = peer.recv_from(&mut buf).unwrap();

    let mut p = StatePacket {
        seq: 1,
        stream_id: 5,
        time: 10.0,
        names_hash: names_hash(&names),
        base_quat: [0.0, 0.0, 0.0, 1.0],
        base_ang_vel: [0.1, -0.2, 0.3],
        base_pos: None,
        joint_pos: (0..n).map(|i| 0.01 * i as f32).collect(),
        joint_vel: (0..n).map(|i| -0.02 * i as f32).collect(),
    };
    peer.send_to(&encode(&p, None), link_addr).unwrap();
    assert!(poll_until(&mut link, 1));
    let s = link.state().expect("a state arrived").clone();
    assert!(!s.base_position_known);
    assert_eq!(s.root_quat(), [0.0, 0.0, 0.0, 1.0]);
    assert!((s.base_ang_vel().y + 0.2).abs() < 1e-6);
    for (i, j) in robot.body_joints.iter().chain(&robot.hand_joints).enumerate() {
        assert!((s.qpos[j.qpos_adr] - 0.01 * i as f64).abs() < 1e-6, "{}", j.name);
        assert!((s.qvel[j.dof_adr] + 0.02 * i as f64).abs() < 1e-6, "{}", j.name);
    }

    // Replayed (not newer), another joint list, garbage, and a packet from another host.
    peer.send_to(&encode(&p, None), link_addr).unwrap();
    let mut other = p.clone();
    other.seq = 2;
    other.time = 10.02;
    other.names_hash ^= 1;
    peer.send_to(&encode(&other, None), link_addr).unwrap();
    peer.send_to(b"BHST not a state packet", link_addr).unwrap();
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    p.seq = 3;
    p.time = 10.04;
    p.base_pos = Some([5.0, 5.0, 5.0]);
    stranger.send_to(&encode(&p, None), link_addr).unwrap();
    assert!(!poll_until(&mut link, 5), "none of these is a new state");
    let c = link.counters;
    assert_eq!((c.accepted, c.stale, c.mismatched, c.malformed, c.foreign), (1, 1, 1, 1, 1), "{c:?}");
    assert_eq!(link.state().unwrap(), &s, "the state is unchanged");

    // The next good one, now with the base position.
    peer.send_to(&encode(&p, None), link_addr).unwrap();
    assert!(poll_until(&mut link, 6));
    let s = link.state().unwrap();
    assert!(s.base_position_known);
    assert_eq!(s.root_pos(), [5.0, 5.0, 5.0]);
}

/// With a link key the state must carry a tag made with that key: an unsigned packet, one
/// signed with another key and a signed one altered on the way are counted as bad MACs
/// and change nothing; the same packet signed with the link's key becomes the state. The
/// commands the link sends are signed with its key too.
#[test]
fn a_keyed_link_takes_only_state_signed_with_its_key() {
    let robot = ao29();
    let names: Vec<&str> = robot.body_joints.iter().chain(&robot.hand_joints).map(|j| j.name.as_str()).collect();
    let n = names.len();
    let key = LinkKey::from_bytes(&[7u8; 32]).unwrap();
    let wrong = LinkKey::from_bytes(&[8u8; 32]).unwrap();
    let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
    peer.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut link = RobotLink::new(&robot, peer.local_addr().unwrap(), &Authentication::Key(key.clone())).unwrap();
    let targets = vec![0.0; n];
    link.send(
        &CommandOut { seq: 0, time: 0.0, state: 0, tracking: true, engaged: true, estop: false, authority: 1.0, targets: &targets },
        None,
    );
    let mut buf = [0u8; 4096];
    let (len, link_addr) = peer.recv_from(&mut buf).unwrap();
    assert!(key.verify_datagram(&buf[..len]), "the command is signed with the link's key");
    assert!(!wrong.verify_datagram(&buf[..len]));

    let p = StatePacket {
        seq: 1,
        stream_id: 5,
        time: 10.0,
        names_hash: names_hash(&names),
        base_quat: [1.0, 0.0, 0.0, 0.0],
        base_ang_vel: [0.0; 3],
        base_pos: Some([0.5, -0.25, 0.75]),
        joint_pos: (0..n).map(|i| 0.01 * i as f32).collect(),
        joint_vel: vec![0.0; n],
    };
    let mut altered = encode(&p, Some(&key));
    altered[bodyhand_teleop::state_stream::encoded_len(n) - 1] ^= 0x10; // a bit of the last joint's velocity
    for bytes in [encode(&p, None), encode(&p, Some(&wrong)), altered] {
        peer.send_to(&bytes, link_addr).unwrap();
    }
    assert!(!poll_until(&mut link, 3), "no unsigned, foreign-keyed or altered state is taken");
    let c = link.counters;
    assert_eq!((c.bad_mac, c.accepted, c.malformed), (3, 0, 0), "{c:?}");
    assert!(link.state().is_none());

    peer.send_to(&encode(&p, Some(&key)), link_addr).unwrap();
    assert!(poll_until(&mut link, 4), "the signed state is taken");
    assert_eq!((link.counters.bad_mac, link.counters.accepted), (3, 1));
    let s = link.state().unwrap();
    assert_eq!(s.root_pos(), [0.5, -0.25, 0.75]);
    let last = robot.hand_joints.last().unwrap();
    assert!((s.qpos[last.qpos_adr] - 0.01 * (n - 1) as f64).abs() < 1e-6);
}

/// The residual's authority follows the robot state's freshness as well as the input
/// link's: with the operator's stream live but the state stopped, it fades to zero and
/// the commands go on; when the state returns it ramps back.
#[test]
fn residual_authority_fades_when_the_robot_state_goes_stale() {
    use bodyhand_motion::canonical::HumanFrame;
    use bodyhand_motion::synth::{synthesize_clip, Regime};
    use bodyhand_plant::control::{ReferenceWindow, RobotState};
    use bodyhand_teleop::config::TeleopConfig;
    use bodyhand_teleop::convert::CanonicalToXr;
    use bodyhand_teleop::protocol::{encode as encode_xr, XrPacket};
    use bodyhand_teleop::runtime::{CommandSource, Runtime};
    use bodyhand_teleop::{LinkState, SafetyFilter, CONTROL_DT};
    use std::time::Instant;

    struct Authority(Vec<(f64, bool)>);
    impl CommandSource for Authority {
        fn tick(&mut self, _: &[HumanFrame], authority: f64, state: Option<&RobotState>, out: &mut [f64]) {
            self.0.push((authority, state.is_some()));
            out.fill(0.0);
        }
    }
    /// A robot whose state arrives on the ticks `fresh` says.
    struct Robotic {
        state: RobotState,
        tick: usize,
        fresh: fn(usize) -> bool,
    }
    impl CommandSink for Robotic {
        fn send(&mut self, _: &CommandOut<'_>, _: Option<&dyn ReferenceWindow>) {}
        fn poll_state(&mut self) -> Option<bool> {
            self.tick += 1;
            Some((self.fresh)(self.tick))
        }
        fn state(&self) -> Option<&RobotState> {
            Some(&self.state)
        }
    }

    let robot = ao29();
    let frames = synthesize_clip(Regime::LowActivity, 2.0, 4).unwrap().canonical_frames();
    let cfg = TeleopConfig::default();
    let link = cfg.link.clone();
    let safety = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    let mut rt = Runtime::bind("127.0.0.1:0".parse().unwrap(), cfg, safety, &frames[0], Authentication::FirstSenderOnly).unwrap();
    let to = rt.local_addr().unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let conv = CanonicalToXr::new();
    let mut packet = XrPacket::default();
    let mut source = Authority(Vec::new());
    // State on ticks 1..=100, none on 101..=200, back from 201.
    let mut sink = Robotic { state: RobotState::new(&robot), tick: 0, fresh: |t| t <= 100 || t > 200 };
    let t0 = Instant::now();
    let mut states = Vec::new();
    for k in 0..300u32 {
        conv.convert(&frames[k as usize % frames.len()], k, k as f64 * CONTROL_DT, &mut packet);
        tx.send_to(&encode_xr(&packet, None), to).unwrap();
        std::thread::sleep(Duration::from_micros(200));
        states.push(rt.tick_at(t0 + Duration::from_secs_f64(k as f64 * CONTROL_DT), &mut source, &mut sink).state);
    }
    assert!(states[20..].iter().all(|s| *s == LinkState::Live), "the operator's stream stays live");
    let a = |i: usize| source.0[i].0;
    let ticked = source.0.len();
    assert!(ticked > 250);
    // The source's ticks lag the runtime's by the buffer's start; index from the end.
    let off = 300 - ticked;
    assert!(a(95 - off) > 0.9, "full authority while the state is fresh: {}", a(95 - off));
    let faded = (link.stale_after_s + link.fade_s) / CONTROL_DT;
    assert_eq!(a((100.0 + faded) as usize + 5 - off), 0.0, "faded out without state");
    assert!(a(199 - off) == 0.0 && a(299 - off) > 0.9, "back once the state returns: {}", a(299 - off));
    let r = rt.report();
    assert!(r.state_link.to_stale >= 1 && r.state_link.to_live >= 2, "{:?}", r.state_link);
}
