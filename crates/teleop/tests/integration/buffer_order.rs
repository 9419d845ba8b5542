//! The receive buffer: sequence ordering, duplicates, out-of-order packets, the
//! 25-frame window on the 50 Hz grid ~180 ms behind the newest packet, and holding.

use bodyhand_motion::canonical::{HandFrame, HumanFrame};
use bodyhand_teleop::buffer::*;

/// A frame whose pelvis x encodes `x` (so interpolation is checkable).
fn frame(x: f64) -> HumanFrame {
    let hand = HandFrame { keypoints: [[0.0; 3]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] };
    let mut f = HumanFrame { body_pos: [[0.0; 3]; 22], body_quat: [[1.0, 0.0, 0.0, 0.0]; 22], hands: [hand, hand] };
    f.body_pos[0][0] = x;
    f
}

fn buffer() -> ReceiveBuffer {
    ReceiveBuffer::new(BufferConfig::default(), &frame(0.0)).unwrap()
}

#[test]
fn duplicates_and_out_of_order_are_ignored() {
    let mut b = buffer();
    assert_eq!(b.push(10, 1.0, &frame(1.0)), PushOutcome::Accepted);
    assert_eq!(b.push(11, 1.1, &frame(2.0)), PushOutcome::Accepted);
    assert_eq!(b.push(11, 1.1, &frame(2.0)), PushOutcome::Duplicate);
    assert_eq!(b.push(9, 0.9, &frame(0.0)), PushOutcome::OutOfOrder);
    assert_eq!(b.push(14, 1.4, &frame(5.0)), PushOutcome::Accepted);
    assert_eq!(b.push(13, 1.3, &frame(4.0)), PushOutcome::OutOfOrder);
    // Newer sequence number but not a later sender time: rejected too.
    assert_eq!(b.push(15, 1.4, &frame(6.0)), PushOutcome::OutOfOrder);
    assert_eq!(b.len(), 3);
    assert_eq!(b.newest_seq(), Some(14));
    let c = b.counters();
    assert_eq!((c.accepted, c.duplicates, c.out_of_order), (3, 1, 3));
    // Sequence numbers wrap.
    let mut w = buffer();
    assert_eq!(w.push(u32::MAX, 0.0, &frame(0.0)), PushOutcome::Accepted);
    assert_eq!(w.push(0, 0.01, &frame(0.0)), PushOutcome::Accepted);
    assert_eq!(w.push(u32::MAX - 1, 0.02, &frame(0.0)), PushOutcome::OutOfOrder);
    assert!(seq_newer(0, u32::MAX) && !seq_newer(u32::MAX, 0));
    // After a reset a restarted sender is accepted.
    w.reset_stream();
    assert_eq!(w.push(0, 0.0, &frame(0.0)), PushOutcome::Accepted);
}

#[test]
fn window_is_on_the_control_grid_behind_the_newest_packet() {
    let mut b = buffer();
    assert!(b.advance().is_none(), "no window before the first packet");
    // A 60 Hz sender whose pelvis x equals its timestamp; a 50 Hz consumer.
    let rate = 60.0;
    let mut k = 0u32;
    let mut last_playback: Option<f64> = None;
    for tick in 0..300 {
        let now = tick as f64 * CONTROL_DT;
        while (k as f64) / rate <= now {
            let t = k as f64 / rate;
            assert_eq!(b.push(k, t, &frame(t)), PushOutcome::Accepted);
            k += 1;
        }
        let newest = b.newest_time().unwrap();
        let w = b.advance().expect("window").to_vec();
        assert_eq!(w.len(), WINDOW_LEN);
        let tau = b.playback_time().unwrap();
        if let Some(p) = last_playback {
            assert!(tau >= p, "playback ran backwards");
        }
        last_playback = Some(tau);
        if tick > 100 {
            // Steady state: about 9 frames behind, within one packet interval.
            let lag = newest - tau;
            assert!((lag - 0.18).abs() < 1.0 / rate + 1e-9, "lag {lag}");
            for (i, f) in w.iter().enumerate() {
                let ti = tau + (i as f64 - WINDOW_PAST as f64) * CONTROL_DT;
                let expect = ti.min(newest);
                assert!((f.body_pos[0][0] - expect).abs() < 1e-9, "tick {tick} frame {i}: {} vs {expect}", f.body_pos[0][0]);
            }
        }
    }
}

#[test]
fn a_stalled_stream_holds_the_newest_frame() {
    let mut b = buffer();
    for k in 0..50u32 {
        let t = k as f64 * 0.02;
        b.push(k, t, &frame(t));
        b.advance();
    }
    let newest = b.newest_time().unwrap();
    let mut prev = b.playback_time().unwrap();
    for _ in 0..100 {
        let w = b.advance().unwrap();
        let cur = w[WINDOW_PAST].body_pos[0][0];
        assert!(cur <= newest + 1e-12);
        let tau = b.playback_time().unwrap();
        assert!(tau >= prev && tau <= newest + 1e-12);
        prev = tau;
    }
    // Eventually the whole future and the current frame hold the newest frame.
    let w = b.advance().unwrap();
    for f in &w[WINDOW_PAST..] {
        assert!((f.body_pos[0][0] - newest).abs() < 1e-12);
    }
    // The stream resumes after a long outage: playback resyncs forward.
    let resyncs = b.counters().resyncs;
    b.push(1000, 10.0, &frame(10.0));
    b.advance();
    assert_eq!(b.counters().resyncs, resyncs + 1);
    assert!((b.playback_time().unwrap() - (10.0 - BufferConfig::default().lag_s)).abs() < 1e-12);
}

#[test]
fn config_is_checked() {
    let bad = BufferConfig { capacity: 2, ..Default::default() };
    assert!(ReceiveBuffer::new(bad, &frame(0.0)).is_err());
    let bad = BufferConfig { lag_s: f64::NAN, ..Default::default() };
    assert!(bad.validate().is_err());
}
