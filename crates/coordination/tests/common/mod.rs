//! Synthesized test clips at the gate's 50 Hz.

#![allow(dead_code)]

use bodyhand_coordination::GATE_FPS;
use bodyhand_motion::canonical::{HumanClip, HumanFrame};
use bodyhand_motion::synth::{synthesize_clip, Regime, SynthClip};

/// A synthesized clip and its frames resampled to 50 Hz.
pub struct Clip50 {
    pub synth: SynthClip,
    pub frames: Vec<HumanFrame>,
}

pub fn clip50(regime: Regime, seconds: f64, seed: u64) -> Clip50 {
    let synth = synthesize_clip(regime, seconds, seed).unwrap();
    let clip = HumanClip {
        name: format!("{regime}-{seed}"),
        fps: bodyhand_motion::synth::SYNTH_FPS,
        frames: synth.canonical_frames(),
        subject_height: synth.subject.height,
        source: String::new(),
        mapping: String::new(),
        regime: Some(regime.name().into()),
        flags: Default::default(),
        mirror_of: None,
    };
    let frames = bodyhand_motion::ops::resample(&clip, GATE_FPS).unwrap().frames;
    Clip50 { synth, frames }
}

impl Clip50 {
    /// 50 Hz frame indices inside the clip's labelled events.
    pub fn event_frames(&self) -> Vec<usize> {
        (0..self.frames.len())
            .filter(|&k| {
                let t = k as f64 / GATE_FPS;
                self.synth.events.iter().any(|e| t >= e.start && t <= e.end)
            })
            .collect()
    }
}

pub fn mean(v: impl IntoIterator<Item = f64>) -> f64 {
    let (s, n) = v.into_iter().fold((0.0, 0usize), |a, x| (a.0 + x, a.1 + 1));
    s / n.max(1) as f64
}

/// Linear-interpolation percentile, q in [0, 1].
pub fn percentile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let pos = q * (s.len() - 1) as f64;
    let i = pos.floor() as usize;
    if i + 1 >= s.len() {
        s[s.len() - 1]
    } else {
        s[i] + (pos - i as f64) * (s[i + 1] - s[i])
    }
}
