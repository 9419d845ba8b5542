//! The loop under faults, on a driven clock: packets stop (Stale: authority fades;
//! Lost: smooth move to the hold pose), garbage and stale packets arrive (counted and
//! dropped), the sender restarts (Live again, smooth return). The command never leaves
//! the limits nor exceeds the rate limit.

use bodyhand_motion::canonical::HumanFrame;
use bodyhand_motion::synth::{synthesize_clip, Regime};
use bodyhand_robot::Robot;
use bodyhand_teleop::command_stream::CommandOut;
use bodyhand_teleop::config::TeleopConfig;
use bodyhand_teleop::convert::CanonicalToXr;
use bodyhand_teleop::protocol::{encode, XrPacket};
use bodyhand_teleop::runtime::{CommandSink, CommandSource, Runtime};
use bodyhand_teleop::safety::SafetyFilter;
use bodyhand_teleop::{Authentication, LinkState, CONTROL_DT};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

/// Asks for one fixed in-range pose; the test watches what the loop makes of it.
struct FixedPose(Vec<f64>, Vec<f64>);
impl CommandSource for FixedPose {
    fn tick(&mut self, _: &[HumanFrame], authority: f64, _state: Option<&bodyhand_plant::control::RobotState>, out: &mut [f64]) {
        self.1.push(authority);
        out.copy_from_slice(&self.0);
    }
}
#[derive(Default)]
struct Record(Vec<(u8, Vec<f64>)>);
impl CommandSink for Record {
    fn send(&mut self, c: &CommandOut<'_>, _reference: Option<&dyn bodyhand_plant::control::ReferenceWindow>) {
        self.0.push((c.state, c.targets.to_vec()));
    }
}

#[test]
fn outage_hold_and_recovery_are_smooth() {
    let frames = synthesize_clip(Regime::LowActivity, 2.0, 4).unwrap().canonical_frames();
    let robot = Robot::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/robots/ao29/ao29.toml")).unwrap();
    let cfg = TeleopConfig::default();
    let link = cfg.link.clone();
    let safety = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    let (lo, hi) = (safety.limits().0.to_vec(), safety.limits().1.to_vec());
    let max_step = safety.max_step().to_vec();
    let hold = safety.hold_pose().to_vec();
    let far: Vec<f64> = (0..lo.len()).map(|i| lo[i] + 0.7 * (hi[i] - lo[i])).collect();
    let mut source = FixedPose(far.clone(), Vec::new());
    let mut sink = Record::default();
    let mut rt = Runtime::bind("127.0.0.1:0".parse().unwrap(), cfg, safety, &frames[0], Authentication::FirstSenderOnly).unwrap();
    let to = rt.local_addr().unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let conv = CanonicalToXr::new();
    let mut packet = XrPacket::default();
    let mut send = |seq: u32, time: f64, k: usize| {
        conv.convert(&frames[k % frames.len()], seq, time, &mut packet);
        tx.send_to(&encode(&packet, None), to).unwrap();
    };

    let t0 = Instant::now();
    let mut states = Vec::new();
    let mut tick = 0u32;
    let mut step = |rt: &mut Runtime, source: &mut FixedPose, sink: &mut Record| {
        let at = t0 + Duration::from_secs_f64(tick as f64 * CONTROL_DT);
        tick += 1;
        // Let loopback delivery finish before the drain.
        std::thread::sleep(Duration::from_micros(200));
        let r = rt.tick_at(at, source, sink);
        r.state
    };

    // Phase 1: 3 s of packets every tick, with a duplicate and a late packet now and then.
    for k in 0..150u32 {
        send(k, k as f64 * CONTROL_DT, k as usize);
        if k % 10 == 5 {
            send(k, k as f64 * CONTROL_DT, k as usize);
            send(k - 3, (k - 3) as f64 * CONTROL_DT, k as usize);
        }
        states.push(step(&mut rt, &mut source, &mut sink));
    }
    assert_eq!(states[0], LinkState::Lost, "nothing received before the first frame");
    assert!(states[link.resume_frames as usize..].iter().all(|s| *s == LinkState::Live));
    let live_cmd = sink.0.last().unwrap().1.clone();
    for i in 0..far.len() {
        assert!((live_cmd[i] - far[i]).abs() < 1e-9, "tracking the source after the resume blend");
    }
    let c = rt.receive_counters();
    assert_eq!((c.duplicates, c.out_of_order), (15, 15));

    // Phase 2: silence, with garbage arriving from the sender and packets from another
    // address; Stale then Lost, moving to the hold pose.
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    let quiet_from = states.len();
    for k in 0..200 {
        if k % 20 == 0 {
            tx.send_to(b"not a packet", to).unwrap();
            let mut forged = XrPacket::default();
            conv.convert(&frames[0], 1000 + k, 100.0 + k as f64, &mut forged);
            stranger.send_to(&encode(&forged, None), to).unwrap();
        }
        states.push(step(&mut rt, &mut source, &mut sink));
    }
    let quiet = &states[quiet_from..];
    let first_stale = quiet.iter().position(|s| *s == LinkState::Stale).unwrap();
    let first_lost = quiet.iter().position(|s| *s == LinkState::Lost).unwrap();
    assert!(first_stale < first_lost && quiet[first_lost..].iter().all(|s| *s == LinkState::Lost));
    assert!((first_stale as f64 + 1.0) * CONTROL_DT >= link.stale_after_s);
    assert!((first_lost as f64 + 1.0) * CONTROL_DT >= link.lost_after_s);
    let at_rest = &sink.0.last().unwrap().1;
    for i in 0..hold.len() {
        assert!((at_rest[i] - hold[i]).abs() < 1e-9, "joint {i} reached the hold pose");
    }
    assert_eq!(rt.receive_counters().malformed, 10);
    assert_eq!(rt.receive_counters().wrong_peer, 10, "only the first sender is believed without a key");

    // Phase 3: the sender restarts from sequence 0 and clock 0: accepted, Live again.
    let back_from = states.len();
    for k in 0..120u32 {
        send(k, k as f64 * CONTROL_DT, k as usize);
        states.push(step(&mut rt, &mut source, &mut sink));
    }
    assert_eq!(states[back_from + link.resume_frames as usize - 1], LinkState::Live);
    let final_cmd = &sink.0.last().unwrap().1;
    for i in 0..far.len() {
        assert!((final_cmd[i] - far[i]).abs() < 1e-9, "back to tracking");
    }

    // Throughout: inside the limits, never faster than the rate limit.
    let mut prev = hold.clone();
    for (t, (_, cmd)) in sink.0.iter().enumerate() {
        for i in 0..cmd.len() {
            assert!(cmd[i] >= lo[i] && cmd[i] <= hi[i], "tick {t} joint {i} outside its limits");
            assert!((cmd[i] - prev[i]).abs() <= max_step[i] + 1e-12, "tick {t} joint {i} jumped");
        }
        prev.clone_from(cmd);
    }
    // Authority ramps and fades, never jumps.
    for w in source.1.windows(2) {
        assert!((w[1] - w[0]).abs() <= CONTROL_DT / link.fade_s.min(link.ramp_up_s) + 1e-9, "authority jumped {} -> {}", w[0], w[1]);
    }
    let report = rt.report();
    assert_eq!(report.link.to_lost, 1);
    assert_eq!(report.link.to_live, 2);
    assert_eq!(report.limit_violations, 0);
}
