//! The operator link under attack and faults, on a driven clock with real localhost
//! sockets: an injector (another socket) sends well-formed packets with higher sequence
//! numbers and times signed with a wrong key or none, replays captured packets of this
//! and an earlier session, and sends garbage; without a key a second sender is refused.
//! The commands keep following the operator and every rejection is counted by reason.
//! Also: a sender restart (new stream id) and a backwards clock step are re-joined with a
//! rate-limited blend instead of a hold; absurd poses are invalid frames; a flood is
//! bounded per tick and its backlog drains.

use bodyhand_motion::canonical::{ClipFlags, HumanClip, HumanFrame};
use bodyhand_motion::ops::sample;
use bodyhand_motion::synth::{synthesize_clip, Regime, SYNTH_FPS};
use bodyhand_plant::control::{ReferenceWindow, RobotState};
use bodyhand_robot::Robot;
use bodyhand_teleop::command_stream::CommandOut;
use bodyhand_teleop::config::TeleopConfig;
use bodyhand_teleop::convert::CanonicalToXr;
use bodyhand_teleop::protocol::{encode, XrPacket};
use bodyhand_teleop::runtime::{CommandSink, CommandSource, Runtime};
use bodyhand_teleop::safety::SafetyFilter;
use bodyhand_teleop::{Authentication, Engagement, LinkKey, LinkState, OperatorMode, CONTROL_DT, WINDOW_PAST};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

fn ao29() -> Robot {
    Robot::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/robots/ao29/ao29.toml")).unwrap()
}

fn walking_clip(seconds: f64, seed: u64) -> HumanClip {
    let s = synthesize_clip(Regime::Locomotion, seconds, seed).unwrap();
    HumanClip {
        name: "operator".into(),
        fps: SYNTH_FPS,
        frames: s.canonical_frames(),
        subject_height: s.subject.height,
        source: "synth".into(),
        mapping: "synth".into(),
        regime: Some("locomotion".into()),
        flags: ClipFlags::default(),
        mirror_of: None,
    }
}

/// Commands that follow the operator: each joint's target moves with the pelvis of the
/// window's current frame (within the joint's limits).
struct Follow {
    hold: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    pelvis: Vec<[f64; 3]>,
}
impl Follow {
    fn of(safety: &SafetyFilter) -> Follow {
        Follow { hold: safety.hold_pose().to_vec(), lo: safety.limits().0.to_vec(), hi: safety.limits().1.to_vec(), pelvis: Vec::new() }
    }
    fn command(&self, p: [f64; 3], out: &mut [f64]) {
        for i in 0..out.len() {
            let v = self.hold[i] + 0.4 * (p[0] * (1.0 + (i % 3) as f64) + p[1]).sin();
            out[i] = v.clamp(self.lo[i], self.hi[i]);
        }
    }
}
impl CommandSource for Follow {
    fn tick(&mut self, w: &[HumanFrame], _authority: f64, _state: Option<&RobotState>, out: &mut [f64]) {
        let p = w[WINDOW_PAST].body_pos[0];
        self.pelvis.push(p);
        self.command(p, out);
    }
}

#[derive(Default)]
struct Record(Vec<Vec<f64>>);
impl CommandSink for Record {
    fn send(&mut self, c: &CommandOut<'_>, _: Option<&dyn ReferenceWindow>) {
        self.0.push(c.targets.to_vec());
    }
}

/// Every consecutive pair of sent commands (the first from the hold pose, where a
/// robot without a state is assumed) moves each joint at most its rate limit.
fn assert_within_rate(cmds: &[Vec<f64>], start: &[f64], max_step: &[f64]) -> usize {
    let mut prev = start.to_vec();
    let mut pairs = 0;
    for (t, c) in cmds.iter().enumerate() {
        if c.is_empty() {
            continue;
        }
        for i in 0..c.len() {
            assert!((c[i] - prev[i]).abs() <= max_step[i] + 1e-9, "tick {t} joint {i}: {} -> {} exceeds {}", prev[i], c[i], max_step[i]);
        }
        prev.clone_from(c);
        pairs += 1;
    }
    pairs
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

struct Operator {
    conv: CanonicalToXr,
    packet: XrPacket,
    clip: HumanClip,
}
impl Operator {
    fn new(clip: HumanClip, stream_id: u32) -> Operator {
        Operator { conv: CanonicalToXr::new(), packet: XrPacket { stream_id, ..XrPacket::default() }, clip }
    }
    /// The packet for clip time `t`, with sequence `seq` and sender time `stamp`.
    fn packet(&mut self, t: f64, seq: u32, stamp: f64, key: Option<&LinkKey>) -> Vec<u8> {
        self.conv.convert(&sample(&self.clip, t), seq, stamp, &mut self.packet);
        encode(&self.packet, key)
    }
}

/// Drives one tick at `k` control periods after `t0`, after loopback delivery.
fn tick(
    rt: &mut Runtime,
    t0: Instant,
    k: u32,
    source: &mut dyn CommandSource,
    sink: &mut dyn CommandSink,
) -> bodyhand_teleop::runtime::TickReport {
    std::thread::sleep(Duration::from_micros(300));
    rt.tick_at(t0 + Duration::from_secs_f64(k as f64 * CONTROL_DT), source, sink)
}

#[test]
fn an_injector_never_takes_over_a_keyed_link() {
    let robot = ao29();
    let clip = walking_clip(8.0, 31);
    let key = LinkKey::from_bytes(b"operator and robot share this key").unwrap();
    let wrong = LinkKey::from_bytes(b"the injector guesses another one").unwrap();
    let cfg = TeleopConfig::default();
    let safety = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    let (hold, max_step) = (safety.hold_pose().to_vec(), safety.max_step().to_vec());
    let mut source = Follow::of(&safety);
    let mut sink = Record::default();
    let mut rt = Runtime::bind("127.0.0.1:0".parse().unwrap(), cfg, safety, &clip.frames[0], Authentication::Key(key.clone())).unwrap();
    let to = rt.local_addr().unwrap();
    let operator_sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let injector = UdpSocket::bind("127.0.0.1:0").unwrap();
    let t0 = Instant::now();

    // An earlier session (stream 50) whose packets the injector captured.
    let mut earlier = Operator::new(clip.clone(), 50);
    let old_session: Vec<Vec<u8>> = (0..40).map(|k| earlier.packet(k as f64 * CONTROL_DT, k, k as f64 * CONTROL_DT, Some(&key))).collect();
    // This session: stream 100.
    let mut op = Operator::new(clip.clone(), 100);
    let mut forger = Operator::new(clip.clone(), 100);
    let mut captured: Vec<Vec<u8>> = Vec::new();
    let mut sent = (0u64, 0u64); // (operator, injector) datagrams
    let mut expect = [0u64; 5]; // bad_mac, out_of_order, duplicate, old_stream, malformed
    let mut live_ticks = 0;
    let mut max_err = 0.0f64;
    let n_ticks = 350u32;
    for k in 0..n_ticks {
        let t = k as f64 * CONTROL_DT;
        let bytes = op.packet(t, k, t, Some(&key));
        operator_sock.send_to(&bytes, to).unwrap();
        captured.push(bytes);
        sent.0 += 1;
        // Well-formed, newer, an e-stop, and the body half a metre off: with a wrong key and unsigned.
        forger.packet.mode = OperatorMode::EStop;
        forger.conv.convert(&sample(&clip, (t - 2.0).max(0.0)), k + 1000, t + 10.0, &mut forger.packet);
        for p in forger.packet.body.iter_mut() {
            p.pos[0] += 0.5;
        }
        for forged in [encode(&forger.packet, Some(&wrong)), encode(&forger.packet, None)] {
            injector.send_to(&forged, to).unwrap();
            sent.1 += 1;
            expect[0] += 1;
        }
        if k % 11 == 0 {
            forger.packet.stream_id = 101; // a "restart" it cannot sign
            injector.send_to(&encode(&forger.packet, Some(&wrong)), to).unwrap();
            forger.packet.stream_id = 100;
            sent.1 += 1;
            expect[0] += 1;
        }
        if k % 3 == 0 && k >= 5 {
            injector.send_to(&captured[k as usize - 5], to).unwrap();
            sent.1 += 1;
            expect[1] += 1;
        }
        if k % 10 == 0 {
            injector.send_to(&captured[k as usize], to).unwrap();
            sent.1 += 1;
            expect[2] += 1;
        }
        if k % 7 == 0 {
            injector.send_to(&old_session[(k / 7) as usize % old_session.len()], to).unwrap();
            sent.1 += 1;
            expect[3] += 1;
        }
        if k % 13 == 0 {
            injector.send_to(b"BHXR\x02\x00garbage", to).unwrap();
            sent.1 += 1;
            expect[4] += 1;
        }
        let r = tick(&mut rt, t0, k, &mut source, &mut sink);
        assert_ne!(r.engagement, Engagement::EStopped, "tick {k}: the injector's e-stop was obeyed");
        if r.tracking {
            live_ticks += 1;
            let tau = rt.buffer().playback_time().unwrap();
            let truth = sample(&clip, tau).body_pos[0];
            max_err = max_err.max(dist(rt.window()[WINDOW_PAST].body_pos[0], truth));
        }
    }
    // A few more ticks read anything still on its way (counts are then exact).
    for k in n_ticks..n_ticks + 3 {
        tick(&mut rt, t0, k, &mut source, &mut sink);
    }
    let c = rt.receive_counters();
    let report = rt.report();
    eprintln!(
        "keyed link: packets tried {} (operator {}, injector {}), accepted {}, rejected {:?}, commands out of rate {}, limit violations {}, pelvis error {max_err:.4} m over {live_ticks} tracking ticks",
        sent.0 + sent.1,
        sent.0,
        sent.1,
        c.accepted,
        report.rejected,
        report.commands_out_of_rate,
        report.limit_violations
    );
    assert_eq!(c.datagrams, sent.0 + sent.1, "every datagram was read");
    assert_eq!(c.accepted, sent.0, "every operator packet, and only those, became a frame");
    assert_eq!([c.bad_mac, c.out_of_order, c.duplicates, c.old_stream, c.malformed], expect, "{c:?}");
    assert_eq!((c.wrong_peer, c.implausible, c.flood_overflow, c.stream_restarts, c.clock_steps), (0, 0, 0, 0, 0));
    assert_eq!(report.peer, Some(operator_sock.local_addr().unwrap()));
    // The robot's commands follow the operator: the window is the operator's motion
    // (the injector's is 0.5 m off), and the loop stays engaged and tracking.
    assert!(max_err < 0.01, "window off the operator by {max_err} m");
    assert!(live_ticks as u32 > n_ticks - 20);
    assert_eq!(report.transitions.len(), 1, "only the operator's engage: {:?}", report.transitions);
    assert_eq!(report.final_state, LinkState::Live);
    let last = sink.0.last().unwrap();
    let mut want = vec![0.0; last.len()];
    source.command(*source.pelvis.last().unwrap(), &mut want);
    for i in 0..want.len() {
        assert!((last[i] - want[i]).abs() < 1e-9, "joint {i} follows the operator's command");
    }
    assert!(assert_within_rate(&sink.0, &hold, &max_step) as u32 == n_ticks + 3);
    assert_eq!(report.commands_out_of_rate, 0);
}

#[test]
fn without_a_key_only_the_first_sender_is_believed() {
    let robot = ao29();
    let clip = walking_clip(4.0, 32);
    let cfg = TeleopConfig::default();
    let safety = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    let mut source = Follow::of(&safety);
    let mut sink = Record::default();
    let mut rt = Runtime::bind("127.0.0.1:0".parse().unwrap(), cfg, safety, &clip.frames[0], Authentication::FirstSenderOnly).unwrap();
    let to = rt.local_addr().unwrap();
    let operator_sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let injector = UdpSocket::bind("127.0.0.1:0").unwrap();
    let t0 = Instant::now();
    let mut op = Operator::new(clip.clone(), 7);
    let mut forger = Operator::new(clip.clone(), 8);
    let mut injected = 0;
    let mut max_err = 0.0f64;
    for k in 0..150u32 {
        let t = k as f64 * CONTROL_DT;
        operator_sock.send_to(&op.packet(t, k, t, None), to).unwrap();
        if k > 0 {
            // Newer stream id, sequence and time, an e-stop, poses off: from another address.
            forger.packet.mode = OperatorMode::EStop;
            let b = forger.packet(t, k + 500, t + 100.0, None);
            injector.send_to(&b, to).unwrap();
            injected += 1;
        }
        let r = tick(&mut rt, t0, k, &mut source, &mut sink);
        assert_ne!(r.engagement, Engagement::EStopped);
        if r.tracking {
            let truth = sample(&clip, rt.buffer().playback_time().unwrap()).body_pos[0];
            max_err = max_err.max(dist(rt.window()[WINDOW_PAST].body_pos[0], truth));
        }
    }
    let c = rt.receive_counters();
    eprintln!("unauthenticated link: packets tried {}, accepted {}, rejected {:?}", c.datagrams, c.accepted, rt.report().rejected);
    assert_eq!(c.wrong_peer, injected);
    assert_eq!(c.accepted, 150);
    assert_eq!(c.stream_restarts, 0, "the injector's stream id was never looked at");
    assert!(max_err < 0.01, "{max_err}");
    assert!(!rt.report().authenticated);
}

/// The sender's clock steps back by 50 s mid-stream, later the sender restarts (new
/// stream id, sequence and clock from 0): both are re-joined at once with the resume
/// blend; the link never goes Lost, nothing is held, every command is within rate.
#[test]
fn clock_steps_and_sender_restarts_are_rejoined_with_a_blend() {
    let robot = ao29();
    let clip = walking_clip(8.0, 33);
    let key = LinkKey::from_bytes(&[3u8; 32]).unwrap();
    let cfg = TeleopConfig::default();
    let resume_ticks = (cfg.safety.resume_blend_s / CONTROL_DT).ceil() as usize;
    let safety = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    let (hold, max_step) = (safety.hold_pose().to_vec(), safety.max_step().to_vec());
    let mut source = Follow::of(&safety);
    let mut sink = Record::default();
    let mut rt = Runtime::bind("127.0.0.1:0".parse().unwrap(), cfg, safety, &clip.frames[0], Authentication::Key(key.clone())).unwrap();
    let to = rt.local_addr().unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let t0 = Instant::now();
    let mut first = Operator::new(clip.clone(), 1_000);
    let mut restarted = Operator::new(clip.clone(), 2_000);
    let mut reports = Vec::new();
    let mut tracking_since_event = Vec::new();
    for k in 0..360u32 {
        // The operator moves on continuously; only the sender's stamps change.
        let t = k as f64 * CONTROL_DT;
        let bytes = match k {
            0..=119 => first.packet(t, k, t, Some(&key)),
            120..=239 => first.packet(t, k, t - 50.0, Some(&key)),
            _ => restarted.packet(t, k - 240, (k - 240) as f64 * CONTROL_DT, Some(&key)),
        };
        tx.send_to(&bytes, to).unwrap();
        let r = tick(&mut rt, t0, k, &mut source, &mut sink);
        if k == 120 || k == 240 {
            assert!(!rt.safety().tracking(), "tick {k}: re-joining with the blend");
            tracking_since_event.push(k);
        }
        reports.push(r);
    }
    let report = rt.report();
    eprintln!(
        "restart/clock step: {:?}, commands out of rate {}, hold ticks {}",
        rt.receive_counters(),
        report.commands_out_of_rate,
        report.hold_ticks
    );
    assert_eq!((report.clock_steps, report.stream_restarts), (1, 1));
    let live_from = reports.iter().position(|r| r.state == LinkState::Live).unwrap();
    assert!(reports[live_from..].iter().all(|r| r.state == LinkState::Live && r.tracking), "never held, never lost");
    assert_eq!(report.hold_ticks as usize, live_from, "hold only before the stream was live");
    for k in tracking_since_event {
        let back = (k as usize..reports.len()).find(|&i| rt_tracking_at(&sink.0, &source, i)).unwrap_or(usize::MAX);
        assert!(back <= k as usize + resume_ticks + 1, "tick {k}: tracking again after the blend ({back})");
    }
    assert_eq!(assert_within_rate(&sink.0, &hold, &max_step), 360);
    assert_eq!(report.commands_out_of_rate, 0);
    assert_eq!(rt.receive_counters().accepted, 360);
}

/// Whether the sent command at tick `i` is exactly the source's (the blend is over).
fn rt_tracking_at(cmds: &[Vec<f64>], source: &Follow, i: usize) -> bool {
    // The source ticks on every tick once live; index its pelvis log from the end.
    let off = cmds.len() - source.pelvis.len();
    if i < off {
        return false;
    }
    let mut want = vec![0.0; cmds[i].len()];
    source.command(source.pelvis[i - off], &mut want);
    cmds[i].iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-9)
}

/// Finite but absurd poses (1e6 m, a joint 3 m from the pelvis) are invalid frames:
/// counted, never in the window, the link stays live on the good ones.
#[test]
fn absurd_poses_are_invalid_frames() {
    let robot = ao29();
    let clip = walking_clip(4.0, 34);
    let key = LinkKey::from_bytes(&[4u8; 32]).unwrap();
    let cfg = TeleopConfig::default();
    let safety = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    let mut source = Follow::of(&safety);
    let mut sink = Record::default();
    let mut rt = Runtime::bind("127.0.0.1:0".parse().unwrap(), cfg, safety, &clip.frames[0], Authentication::Key(key.clone())).unwrap();
    let to = rt.local_addr().unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let t0 = Instant::now();
    let mut op = Operator::new(clip.clone(), 9);
    let mut absurd = 0;
    for k in 0..150u32 {
        let t = k as f64 * CONTROL_DT;
        op.conv.convert(&sample(&clip, t), k, t, &mut op.packet);
        if k % 4 == 3 {
            if k % 8 == 3 {
                for p in op.packet.body.iter_mut() {
                    p.pos[1] += 1e6;
                }
            } else {
                op.packet.body[15].pos[1] += 3.0;
            }
            absurd += 1;
        }
        tx.send_to(&encode(&op.packet, Some(&key)), to).unwrap();
        let r = tick(&mut rt, t0, k, &mut source, &mut sink);
        if k > 10 {
            assert_eq!(r.state, LinkState::Live);
        }
        for f in rt.window() {
            assert!(f.body_pos.iter().all(|p| p.iter().all(|x| x.abs() < 10.0)), "tick {k}: an absurd pose reached the window");
        }
    }
    let c = rt.receive_counters();
    assert_eq!(c.implausible, absurd);
    assert_eq!(c.accepted, 150 - absurd);
}

/// Thousands of datagrams in one tick: each tick reads at most its budget (checked) plus
/// its discard allowance (dropped unchecked, counted), the backlog drains within a few
/// ticks, and the operator's stream stays live.
#[test]
fn a_flood_is_bounded_per_tick_and_drains() {
    let robot = ao29();
    let clip = walking_clip(4.0, 35);
    let key = LinkKey::from_bytes(&[5u8; 32]).unwrap();
    let mut cfg = TeleopConfig::default();
    cfg.loop_.max_datagrams_per_tick = 16;
    cfg.loop_.max_discard_per_tick = 48;
    let per_tick = 16 + 48;
    let safety = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    let mut source = Follow::of(&safety);
    let mut sink = Record::default();
    let mut rt = Runtime::bind("127.0.0.1:0".parse().unwrap(), cfg, safety, &clip.frames[0], Authentication::Key(key.clone())).unwrap();
    let to = rt.local_addr().unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let flooder = UdpSocket::bind("127.0.0.1:0").unwrap();
    let t0 = Instant::now();
    let mut op = Operator::new(clip.clone(), 9);
    let mut reads = Vec::new();
    let mut flooded = 0u64;
    for k in 0..150u32 {
        let t = k as f64 * CONTROL_DT;
        if k == 60 {
            for i in 0..3000u32 {
                // Ignore a full socket buffer: the kernel drops what does not fit.
                flooded += flooder.send_to(&i.to_le_bytes(), to).is_ok() as u64;
            }
        }
        tx.send_to(&op.packet(t, k, t, Some(&key)), to).unwrap();
        let before = rt.receive_counters().datagrams;
        let r = tick(&mut rt, t0, k, &mut source, &mut sink);
        reads.push(rt.receive_counters().datagrams - before);
        if k > 10 {
            assert_eq!(r.state, LinkState::Live, "tick {k}");
        }
    }
    let c = rt.receive_counters();
    eprintln!("flood: {flooded} sent, {} read, reads per tick from 60: {:?}, {c:?}", c.datagrams, &reads[60..70]);
    assert!(reads.iter().all(|&n| n <= per_tick as u64));
    assert!(reads[60] == per_tick as u64, "the flood filled the first tick's budget");
    assert!(c.flood_overflow > 0);
    let drained = (60..reads.len()).find(|&k| reads[k] < per_tick as u64).unwrap();
    assert!(drained < 80, "the backlog drained by tick {drained}");
    assert!(reads[drained + 1..].iter().all(|&n| n == 1), "one operator packet per tick afterwards");
    assert!(c.accepted >= 140);
}
