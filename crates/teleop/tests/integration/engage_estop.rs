//! Engage, disengage, e-stop and re-engage over a replayed clip, on a driven clock, with
//! a robot that reports its measured state (lagging its commands, and starting away from
//! the hold pose): the operator's mode byte and the runtime's local control drive the
//! transitions. Every command, the first included, is within the rate limits of the
//! robot's start pose or the previous command; the e-stop holds within one tick and
//! nothing moves the robot until it is re-engaged; every transition is reported.

use bodyhand_motion::canonical::{ClipFlags, HumanClip, HumanFrame};
use bodyhand_motion::ops::sample;
use bodyhand_motion::synth::{synthesize_clip, Regime, SYNTH_FPS};
use bodyhand_plant::control::{ReferenceWindow, RobotState};
use bodyhand_robot::Robot;
use bodyhand_teleop::command_stream::CommandOut;
use bodyhand_teleop::config::TeleopConfig;
use bodyhand_teleop::convert::CanonicalToXr;
use bodyhand_teleop::protocol::{encode, XrPacket};
use bodyhand_teleop::runtime::{CommandSink, CommandSource, RequestSource, Runtime};
use bodyhand_teleop::safety::SafetyFilter;
use bodyhand_teleop::{Authentication, EngageRequest, Engagement, LinkKey, OperatorMode, CONTROL_DT, WINDOW_PAST};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

/// Targets that move with the operator's pelvis and record the authority they got.
struct Follow {
    hold: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    ticks: Vec<(u32, f64)>,
    now: u32,
}
impl CommandSource for Follow {
    fn tick(&mut self, w: &[HumanFrame], authority: f64, state: Option<&RobotState>, out: &mut [f64]) {
        assert!(state.is_some(), "the robot's state is passed on");
        self.ticks.push((self.now, authority));
        let p = w[WINDOW_PAST].body_pos[0];
        for i in 0..out.len() {
            out[i] = (self.hold[i] + 0.5 * (2.0 * p[0] + p[1] + 0.3 * i as f64).sin()).clamp(self.lo[i], self.hi[i]);
        }
    }
}

/// A position-controlled robot: its measured joints move a third of the way to the
/// command each tick (so the measured pose lags the command), from a start pose away
/// from the hold pose.
struct LaggingRobot {
    state: RobotState,
    qpos_adr: Vec<usize>,
    sent: Vec<(Engagement, Vec<f64>, Vec<f64>)>,
    engagement: Engagement,
}
impl LaggingRobot {
    fn measured(&self) -> Vec<f64> {
        self.qpos_adr.iter().map(|&a| self.state.qpos[a]).collect()
    }
}
impl CommandSink for LaggingRobot {
    fn send(&mut self, c: &CommandOut<'_>, _: Option<&dyn ReferenceWindow>) {
        let measured_before = self.measured();
        if !c.targets.is_empty() {
            for (i, &a) in self.qpos_adr.iter().enumerate() {
                self.state.qpos[a] += (c.targets[i] - self.state.qpos[a]) / 3.0;
            }
        }
        assert_eq!(c.estop, self.engagement == Engagement::EStopped);
        self.sent.push((self.engagement, c.targets.to_vec(), measured_before));
    }
    fn poll_state(&mut self) -> Option<bool> {
        Some(true)
    }
    fn state(&self) -> Option<&RobotState> {
        Some(&self.state)
    }
}

#[test]
fn engage_disengage_estop_reengage_stay_within_rate_and_the_estop_holds() {
    let robot = Robot::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/robots/ao29/ao29.toml")).unwrap();
    let s = synthesize_clip(Regime::Locomotion, 16.0, 41).unwrap();
    let clip = HumanClip {
        name: "operator".into(),
        fps: SYNTH_FPS,
        frames: s.canonical_frames(),
        subject_height: s.subject.height,
        source: "synth".into(),
        mapping: "synth".into(),
        regime: Some("locomotion".into()),
        flags: ClipFlags::default(),
        mirror_of: None,
    };
    let key = LinkKey::from_bytes(&[9u8; 32]).unwrap();
    let cfg = TeleopConfig::default();
    let hold_ticks = (cfg.safety.hold_blend_s / CONTROL_DT).ceil() as usize;
    let ramp = CONTROL_DT / cfg.link.ramp_up_s;
    let safety = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    let (lo, hi) = (safety.limits().0.to_vec(), safety.limits().1.to_vec());
    let (hold, max_step) = (safety.hold_pose().to_vec(), safety.max_step().to_vec());
    let joints: Vec<_> = robot.body_joints.iter().chain(&robot.hand_joints).collect();
    let mut state = RobotState::new(&robot);
    // The robot stands away from its hold pose: the first command must start there.
    for (i, j) in joints.iter().enumerate() {
        state.qpos[j.qpos_adr] = hold[i] + 0.3 * (hi[i] - hold[i]);
    }
    let start: Vec<f64> = joints.iter().map(|j| state.qpos[j.qpos_adr]).collect();
    let mut sink =
        LaggingRobot { state, qpos_adr: joints.iter().map(|j| j.qpos_adr).collect(), sent: Vec::new(), engagement: Engagement::Idle };
    let mut source = Follow { hold: hold.clone(), lo, hi, ticks: Vec::new(), now: 0 };
    let mut rt = Runtime::bind("127.0.0.1:0".parse().unwrap(), cfg, safety, &clip.frames[0], Authentication::Key(key.clone())).unwrap();
    let local = rt.local_control();
    let to = rt.local_addr().unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let conv = CanonicalToXr::new();
    let mut packet = XrPacket { stream_id: 1, ..XrPacket::default() };

    // (tick, the operator's mode from then on, a local request at that tick)
    let script: [(u32, Option<OperatorMode>, Option<EngageRequest>); 9] = [
        (0, Some(OperatorMode::Disengaged), None),
        (80, Some(OperatorMode::Engaged), None),     // engage mid-motion (operator)
        (200, None, Some(EngageRequest::Disengage)), // disengage (local)
        (330, None, Some(EngageRequest::Engage)),    // re-engage (local)
        (420, Some(OperatorMode::EStop), None),      // e-stop (operator)
        (440, None, Some(EngageRequest::Disengage)), // ignored while e-stopped
        (480, Some(OperatorMode::Engaged), None),    // re-engage (operator)
        (560, None, Some(EngageRequest::EStop)),     // e-stop (local); the operator still says engaged
        (640, None, Some(EngageRequest::Engage)),    // re-engage (local)
    ];
    let n_ticks = 760u32;
    let t0 = Instant::now();
    let mut mode = OperatorMode::Disengaged;
    for k in 0..n_ticks {
        for (at, m, r) in &script {
            if *at == k {
                if let Some(m) = m {
                    mode = *m;
                }
                if let Some(r) = r {
                    local.request(*r);
                }
            }
        }
        packet.mode = mode;
        let t = k as f64 * CONTROL_DT;
        conv.convert(&sample(&clip, t), k, t, &mut packet);
        tx.send_to(&encode(&packet, Some(&key)), to).unwrap();
        std::thread::sleep(Duration::from_micros(300));
        source.now = k;
        sink.engagement = expected_engagement(k);
        let r = rt.tick_at(t0 + Duration::from_secs_f64(t), &mut source, &mut sink);
        assert_eq!(r.engagement, expected_engagement(k), "tick {k}");
    }
    let report = rt.report();

    // The transitions, each at its tick, by whom.
    let got: Vec<(u64, Engagement, Engagement, RequestSource)> = report.transitions.iter().map(|t| (t.tick, t.from, t.to, t.by)).collect();
    use Engagement::*;
    use RequestSource::*;
    assert_eq!(
        got,
        vec![
            (80, Idle, Engaged, Operator),
            (200, Engaged, Disengaged, Local),
            (330, Disengaged, Engaged, Local),
            (420, Engaged, EStopped, Operator),
            (480, EStopped, Engaged, Operator),
            (560, Engaged, EStopped, Local),
            (640, EStopped, Engaged, Local),
        ]
    );

    // Every command within rate, the first one from where the robot stood.
    let cmds: Vec<&Vec<f64>> = sink.sent.iter().map(|(_, c, _)| c).collect();
    assert!(cmds.iter().all(|c| c.len() == hold.len()), "the robot's state was known from the first tick");
    let mut worst = 0.0f64;
    let mut prev = start.clone();
    for (t, c) in cmds.iter().enumerate() {
        for i in 0..c.len() {
            let step = (c[i] - prev[i]).abs();
            worst = worst.max(step / max_step[i]);
            assert!(step <= max_step[i] + 1e-9, "tick {t} joint {i}: step {step} > {}", max_step[i]);
        }
        prev.clone_from(c);
    }
    // Before the first engage the robot is held exactly where it stood.
    for c in &cmds[..80] {
        assert_eq!(**c, start, "idle: held at the measured start pose");
    }
    // The e-stops hold within one tick: the e-stop tick's command is the last one moved
    // toward the measured pose (one rate-limited step at most), and every later command
    // until the re-engage is that same one.
    for (e, until) in [(420usize, 480usize), (560, 640)] {
        let (before, stop, measured) = (cmds[e - 1], cmds[e], &sink.sent[e].2);
        for i in 0..stop.len() {
            let toward = (measured[i] - before[i]).clamp(-max_step[i], max_step[i]);
            assert!((stop[i] - (before[i] + toward)).abs() < 1e-9, "e-stop at {e}: joint {i} did not go to the measured pose");
        }
        for k in e + 1..until {
            assert_eq!(cmds[k], stop, "tick {k}: the e-stop did not hold");
        }
        // No residual and no source during the e-stop.
        assert!(!source.ticks.iter().any(|(t, _)| (*t as usize) >= e && (*t as usize) < until));
    }
    // Disengaged: the blend reaches the hold pose and stays there.
    for c in &cmds[200 + hold_ticks + 5..330] {
        for i in 0..hold.len() {
            assert!((c[i] - hold[i]).abs() < 1e-9, "disengaged: at the hold pose");
        }
    }
    // After every engage the residual authority ramps from 0, never jumps.
    for w in source.ticks.windows(2) {
        let ((t0, a0), (t1, a1)) = (w[0], w[1]);
        if t1 == t0 + 1 {
            assert!(a1 - a0 <= ramp + 1e-9, "authority jumped {a0} -> {a1} at tick {t1}");
        } else {
            assert!(a1 <= ramp + 1e-9, "authority after a re-engage at tick {t1}: {a1}");
        }
    }
    assert_eq!(report.commands_out_of_rate, 0);
    assert_eq!(report.limit_violations, 0);
    assert_eq!(report.estop_ticks, (480 - 420) + (640 - 560));
    eprintln!(
        "engage/e-stop: {} commands, worst step {:.3} of the rate limit, {} transitions, {} engaged ticks, {} e-stop ticks, commands out of rate {}, rate-limited joint values {}, rejected {:?}",
        cmds.len(),
        worst,
        report.transitions_total,
        report.engaged_ticks,
        report.estop_ticks,
        report.commands_out_of_rate,
        report.rate_violations,
        report.rejected
    );
}

fn expected_engagement(k: u32) -> Engagement {
    match k {
        0..=79 => Engagement::Idle,
        80..=199 => Engagement::Engaged,
        200..=329 => Engagement::Disengaged,
        330..=419 => Engagement::Engaged,
        420..=479 => Engagement::EStopped,
        480..=559 => Engagement::Engaged,
        560..=639 => Engagement::EStopped,
        _ => Engagement::Engaged,
    }
}
