//! The action gate on synthesized clips of every regime (several seeds, so several
//! subjects): m^M high while manipulating (one hand or both), m^L high while walking,
//! each low in the other regime, and gate-transition clips swinging between the two.
//! Run with --nocapture to see the per-regime table.

use crate::common;

use bodyhand_coordination::{gate_clip, GateConfig, GateOutput, GATE_FPS};
use bodyhand_motion::synth::Regime;
use common::{clip50, mean, percentile};

const SEEDS: std::ops::Range<u64> = 0..8;
const SECONDS: f64 = 12.0;

struct RegimeStats {
    /// Per seed: clip means of m^M, m^L, and the m^M mean over labelled event frames.
    clip_manip: Vec<f64>,
    clip_loco: Vec<f64>,
    event_manip: Vec<f64>,
    /// Per seed: the m^L mean over frames with a foot off the floor (NaN if none).
    stepping_loco: Vec<f64>,
    outputs: Vec<Vec<GateOutput>>,
}

fn stats(regime: Regime) -> RegimeStats {
    let cfg = GateConfig::default();
    let mut s = RegimeStats { clip_manip: vec![], clip_loco: vec![], event_manip: vec![], stepping_loco: vec![], outputs: vec![] };
    for seed in SEEDS {
        let c = clip50(regime, SECONDS, seed);
        let out = gate_clip(&cfg, &c.frames);
        assert_eq!(out.len(), c.frames.len());
        s.clip_manip.push(mean(out.iter().map(|o| o.m_manip)));
        s.clip_loco.push(mean(out.iter().map(|o| o.m_loco)));
        let events = c.event_frames();
        s.event_manip.push(if events.is_empty() { f64::NAN } else { mean(events.into_iter().map(|k| out[k].m_manip)) });
        let k120 = |k: usize| ((k as f64 / GATE_FPS * bodyhand_motion::synth::SYNTH_FPS).round() as usize).min(c.synth.planted.len() - 1);
        let stepping: Vec<usize> = (0..out.len()).filter(|&k| !(c.synth.planted[k120(k)][0] && c.synth.planted[k120(k)][1])).collect();
        s.stepping_loco.push(if stepping.is_empty() { f64::NAN } else { mean(stepping.into_iter().map(|k| out[k].m_loco)) });
        s.outputs.push(out);
    }
    eprintln!(
        "{:16} m^M clip mean {:.3} (seeds {}), in events {:.3} | m^L clip mean {:.3} (seeds {}), while stepping {:.3}",
        regime.name(),
        mean(s.clip_manip.iter().copied()),
        s.clip_manip.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>().join(" "),
        mean(s.event_manip.iter().copied()),
        mean(s.clip_loco.iter().copied()),
        s.clip_loco.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>().join(" "),
        mean(s.stepping_loco.iter().copied()),
    );
    s
}

#[test]
fn manipulation_clips_raise_upper_body_authority_only() {
    let s = stats(Regime::Manipulation);
    assert!(mean(s.clip_manip.iter().copied()) > 0.78, "mean m^M {:?}", s.clip_manip);
    for seed in 0..s.clip_manip.len() {
        assert!(s.clip_manip[seed] > 0.75, "seed {seed}: m^M clip mean {}", s.clip_manip[seed]);
        assert!(s.event_manip[seed] > 0.8, "seed {seed}: m^M event mean {}", s.event_manip[seed]);
        assert!(s.clip_loco[seed] < 0.55, "seed {seed}: m^L {} while standing", s.clip_loco[seed]);
    }
}

#[test]
fn close_bimanual_clips_raise_upper_body_authority() {
    let s = stats(Regime::CloseBimanual);
    // A clip may end with idle seconds when its next event does not fit: judge the
    // clip mean over all seeds, and each seed inside its events.
    assert!(mean(s.clip_manip.iter().copied()) > 0.75, "mean m^M {:?}", s.clip_manip);
    for seed in 0..s.clip_manip.len() {
        assert!(s.event_manip[seed] > 0.8, "seed {seed}: m^M event mean {}", s.event_manip[seed]);
        assert!(s.clip_loco[seed] < 0.55, "seed {seed}: m^L {} while standing", s.clip_loco[seed]);
    }
}

#[test]
fn locomotion_clips_raise_leg_authority_only() {
    let s = stats(Regime::Locomotion);
    // A walking programme may stand still for seconds: judge the clip mean over all
    // seeds, and each seed over the frames in which a foot is off the floor.
    assert!(mean(s.clip_loco.iter().copied()) > 0.78, "mean m^L {:?}", s.clip_loco);
    for seed in 0..s.clip_loco.len() {
        assert!(s.stepping_loco[seed] > 0.75, "seed {seed}: m^L while stepping {}", s.stepping_loco[seed]);
        assert!(s.clip_manip[seed] < 0.6, "seed {seed}: m^M clip mean {} while walking", s.clip_manip[seed]);
    }
}

#[test]
fn low_activity_clips_keep_the_legs_at_the_floor() {
    let s = stats(Regime::LowActivity);
    for seed in 0..s.clip_loco.len() {
        assert!(s.clip_loco[seed] < 0.55, "seed {seed}: m^L {}", s.clip_loco[seed]);
        assert!(s.clip_manip[seed] < 0.75, "seed {seed}: m^M {} for gestures", s.clip_manip[seed]);
    }
}

#[test]
fn gate_transition_clips_swing_between_the_groups() {
    let s = stats(Regime::GateTransition);
    for (seed, out) in s.outputs.iter().enumerate() {
        let mm: Vec<f64> = out.iter().map(|o| o.m_manip).collect();
        let ml: Vec<f64> = out.iter().map(|o| o.m_loco).collect();
        let (span_m, span_l) = (percentile(&mm, 0.95) - percentile(&mm, 0.05), percentile(&ml, 0.95) - percentile(&ml, 0.05));
        assert!(span_m > 0.35 && span_l > 0.35, "seed {seed}: P95-P5 spans m^M {span_m:.3}, m^L {span_l:.3}");
        // Each group leads for a second or more, and not at the same time.
        let manip_led = out.iter().filter(|o| o.m_manip > 0.85 && o.m_loco < 0.65).count() as f64 / GATE_FPS;
        let loco_led = out.iter().filter(|o| o.m_loco > 0.85 && o.m_manip < 0.65).count() as f64 / GATE_FPS;
        assert!(manip_led > 1.0 && loco_led > 1.0, "seed {seed}: manipulation led {manip_led:.2} s, locomotion {loco_led:.2} s");
    }
}

#[test]
fn multipliers_stay_within_floor_and_one() {
    let cfg = GateConfig::default();
    for regime in Regime::ALL {
        let c = clip50(regime, regime.min_seconds().max(6.0), 11);
        for o in gate_clip(&cfg, &c.frames) {
            for v in [o.m_manip, o.m_loco] {
                assert!((0.5..=1.0).contains(&v), "{regime}: m = {v}");
            }
            for v in [o.g_manip, o.g_loco] {
                assert!((0.0..=1.0).contains(&v), "{regime}: g = {v}");
            }
        }
    }
}
