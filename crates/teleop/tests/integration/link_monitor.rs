//! Link monitor transitions: Live -> Stale (authority fades linearly) -> Lost -> Live
//! (after `resume_frames` frames, authority ramps back).

use bodyhand_teleop::link::*;

const DT: f64 = 0.02;

#[test]
fn live_stale_lost_live() {
    let cfg = LinkConfig::default();
    let mut m = LinkMonitor::new(cfg.clone()).unwrap();
    assert_eq!(m.state(), LinkState::Lost, "nothing received yet");
    let mut t = 0.0;
    // Frames every tick: Live after resume_frames frames, authority ramps to 1.
    let mut ticks_to_live = 0;
    while m.state() != LinkState::Live {
        m.update(t, 1);
        t += DT;
        ticks_to_live += 1;
        assert!(ticks_to_live < 100);
    }
    assert_eq!(ticks_to_live, cfg.resume_frames as usize);
    let mut prev = m.authority();
    for _ in 0..40 {
        m.update(t, 1);
        t += DT;
        assert!(m.authority() >= prev && m.authority() - prev <= DT / cfg.ramp_up_s + 1e-12);
        prev = m.authority();
    }
    assert_eq!(m.authority(), 1.0);
    let last_frame = t - DT;
    // Silence: Stale after stale_after_s, authority falls linearly, Lost after lost_after_s.
    let mut saw_stale = false;
    loop {
        m.update(t, 0);
        let since = t - last_frame;
        match m.state() {
            LinkState::Live => assert!(since <= cfg.stale_after_s + 1e-9),
            LinkState::Stale => {
                saw_stale = true;
                assert!(since > cfg.stale_after_s && since <= cfg.lost_after_s + 1e-9);
                assert!(m.authority() <= prev && prev - m.authority() <= DT / cfg.fade_s + 1e-12);
            }
            LinkState::Lost => {
                assert!(since > cfg.lost_after_s);
                assert_eq!(m.authority(), 0.0);
                break;
            }
        }
        prev = m.authority();
        t += DT;
    }
    assert!(saw_stale);
    // A single stray frame does not leave Lost; a run of them does.
    m.update(t, 1);
    t += 0.3;
    m.update(t, 0);
    assert_eq!(m.state(), LinkState::Lost);
    for i in 0..cfg.resume_frames {
        m.update(t, 1);
        t += DT;
        assert_eq!(m.state() == LinkState::Live, i + 1 >= cfg.resume_frames, "frame {i}");
    }
    assert!(m.authority() < 0.1, "authority ramps back from zero");
    let c = m.counters();
    assert_eq!((c.to_live, c.to_stale, c.to_lost), (2, 1, 1));
}

#[test]
fn stale_recovers_to_live_without_passing_through_lost() {
    let cfg = LinkConfig::default();
    let mut m = LinkMonitor::new(cfg.clone()).unwrap();
    let mut t = 0.0;
    for _ in 0..60 {
        m.update(t, 1);
        t += DT;
    }
    for _ in 0..10 {
        m.update(t, 0);
        t += DT;
    }
    assert_eq!(m.state(), LinkState::Stale);
    let faded = m.authority();
    assert!(faded < 1.0 && faded > 0.0);
    m.update(t, 1);
    assert_eq!(m.state(), LinkState::Live);
    assert!(m.authority() <= faded + DT / cfg.ramp_up_s + 1e-12, "no jump back to full authority");
}

#[test]
fn config_is_checked() {
    assert!(LinkMonitor::new(LinkConfig { lost_after_s: 0.05, ..Default::default() }).is_err());
    assert!(LinkMonitor::new(LinkConfig { fade_s: 0.0, ..Default::default() }).is_err());
    assert!(LinkMonitor::new(LinkConfig { resume_frames: 0, ..Default::default() }).is_err());
}
