//! A short clip replayed over localhost UDP with 20% loss and 30 ms jitter into the
//! runtime: the buffer still yields a continuous 50 Hz window that follows the clip,
//! with no jumps.

use bodyhand_motion::canonical::{ClipFlags, HumanClip, HumanFrame};
use bodyhand_motion::ops::sample;
use bodyhand_motion::synth::{synthesize_clip, Regime, SYNTH_FPS};
use bodyhand_robot::Robot;
use bodyhand_teleop::command_stream::CommandOut;
use bodyhand_teleop::config::TeleopConfig;
use bodyhand_teleop::replay::{replay, ReplayControl, ReplayOptions};
use bodyhand_teleop::runtime::{CommandSink, CommandSource, Runtime};
use bodyhand_teleop::safety::SafetyFilter;
use bodyhand_teleop::{Authentication, LinkState, CONTROL_DT, WINDOW_LEN, WINDOW_PAST};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// This test checks the input side only: the command asked for is the hold pose.
struct HoldPose(Vec<f64>);
impl CommandSource for HoldPose {
    fn tick(&mut self, window: &[HumanFrame], authority: f64, _state: Option<&bodyhand_plant::control::RobotState>, out: &mut [f64]) {
        assert_eq!(window.len(), WINDOW_LEN);
        assert!((0.0..=1.0).contains(&authority));
        out.copy_from_slice(&self.0);
    }
}
struct Discard;
impl CommandSink for Discard {
    fn send(&mut self, _: &CommandOut<'_>, _reference: Option<&dyn bodyhand_plant::control::ReferenceWindow>) {}
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn lossy_jittery_stream_gives_a_continuous_window() {
    let synth = synthesize_clip(Regime::Locomotion, 4.0, 21).unwrap();
    let clip = HumanClip {
        name: "udp-test".into(),
        fps: SYNTH_FPS,
        frames: synth.canonical_frames(),
        subject_height: synth.subject.height,
        source: "synth".into(),
        mapping: "synth".into(),
        regime: Some("locomotion".into()),
        flags: ClipFlags::default(),
        mirror_of: None,
    };
    // Largest per-joint displacement over one control period in the clip.
    let mut max_step = [0.0f64; 22];
    let mut t = 0.0;
    while t + CONTROL_DT <= clip.duration() {
        let (a, b) = (sample(&clip, t), sample(&clip, t + CONTROL_DT));
        for j in 0..22 {
            max_step[j] = max_step[j].max(dist(a.body_pos[j], b.body_pos[j]));
        }
        t += 0.005;
    }

    let robot = Robot::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/robots/ao29/ao29.toml")).unwrap();
    let mut cfg = TeleopConfig::default();
    cfg.loop_.stream_end_s = 0.5;
    let safety = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    let mut source = HoldPose(safety.hold_pose().to_vec());
    let mut rt = Runtime::bind("127.0.0.1:0".parse().unwrap(), cfg, safety, &clip.frames[0], Authentication::FirstSenderOnly).unwrap();
    let to = rt.local_addr().unwrap();

    let opts = ReplayOptions { rate_hz: 60.0, drop: 0.2, jitter_s: 0.03, seed: 5, speed: 1.0, ..Default::default() };
    let control = Arc::new(ReplayControl::default());
    let sender = {
        let (clip, control, opts) = (clip.clone(), control.clone(), opts.clone());
        std::thread::spawn(move || replay(&clip, to, &opts, &control))
    };

    let mut prev: Option<(f64, HumanFrame)> = None;
    let mut window_ticks = 0;
    let mut max_err = 0.0f64;
    let mut worst_tick_step = 0.0f64;
    let mut worst_window_step = 0.0f64;
    let mut next = Instant::now();
    let deadline = next + Duration::from_secs_f64(clip.duration() + 5.0);
    while !rt.stream_ended() && Instant::now() < deadline {
        let r = rt.tick(&mut source, &mut Discard);
        if r.state != LinkState::Lost {
            let b = rt.buffer();
            let (tau, newest) = (b.playback_time().unwrap(), b.newest_time().unwrap());
            let w = rt.window();
            window_ticks += 1;
            for i in 0..WINDOW_LEN {
                let ti = tau + (i as f64 - WINDOW_PAST as f64) * CONTROL_DT;
                // Sender stamps are clip times (speed 1); frames past the newest hold it.
                let truth = sample(&clip, ti.clamp(0.0, newest));
                max_err = max_err.max(dist(w[i].body_pos[0], truth.body_pos[0]));
                if i > 0 {
                    for j in 0..22 {
                        let step = dist(w[i].body_pos[j], w[i - 1].body_pos[j]);
                        worst_window_step = worst_window_step.max(step / (max_step[j] + 2e-3));
                    }
                }
            }
            let cur = &w[WINDOW_PAST];
            if let Some((ptau, pcur)) = &prev {
                let dtau = tau - ptau;
                assert!((0.0..=0.035).contains(&dtau), "playback stepped {dtau} s in one tick");
                for j in 0..22 {
                    let step = dist(cur.body_pos[j], pcur.body_pos[j]);
                    worst_tick_step = worst_tick_step.max(step / (max_step[j] + 2e-3));
                }
            }
            prev = Some((tau, cur.clone()));
        } else if prev.is_some() {
            // Lost after having been live: only at the end of the stream.
            prev = None;
        }
        next += Duration::from_secs_f64(CONTROL_DT);
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    control.stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent = sender.join().unwrap().unwrap();
    let rx = rt.receive_counters();
    let report = rt.report();
    eprintln!("{sent:?}\n{rx:?}\nwindow ticks {window_ticks}, pelvis error {max_err:.4} m, steps {worst_tick_step:.2} / {worst_window_step:.2} of the clip's");

    assert!(sent.dropped > 0 && sent.reordered > 0, "loss and reordering happened");
    assert_eq!(rx.malformed, 0);
    assert!(rx.missing > 0 && rx.out_of_order > 0);
    assert!(window_ticks as f64 > 0.8 * clip.duration() / CONTROL_DT, "the window existed through the clip");
    assert_eq!(report.playback_resyncs, 1, "playback never jumped after the start");
    assert_eq!(report.link.to_lost, 1, "lost only when the stream ended");
    // The window follows the clip despite loss (interpolated across gaps).
    assert!(max_err < 0.01, "pelvis off the clip by {max_err} m");
    // No jumps: per tick and within the window, joints move no faster than in the clip
    // (tick-to-tick up to the playback clock's catch-up rate).
    assert!(worst_window_step <= 1.05, "window step {worst_window_step} x the clip's");
    assert!(worst_tick_step <= 1.8, "tick step {worst_tick_step} x the clip's");
}
