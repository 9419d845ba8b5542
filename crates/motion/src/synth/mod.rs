//! The motion synthesizer: a parametric human (height 1.50-1.95 m, per-subject limb
//! proportions, articulated five-finger hands) performing motions in the five regimes of
//! design.md §3.3. In: a regime, a duration and a seed. Out: a SOMA-rig [`Bvh`] at 120 Hz
//! (centimetres, Y-up, as BONES-SEED ships) that goes through the same loader path as
//! real data (`assets/rigs/soma.toml`), the [`SubjectParams`], and labels (foot
//! contacts, events with their contact times). [`synth_corpus`] writes a corpus of such
//! clips plus a manifest, deterministically from one corpus seed.
//!
//! How motions are made: legs by analytic two-link IK to planned footholds (stance feet
//! never move; the pelvis height keeps them reachable), arms by two-link IK to wrist goals
//! (contacts between hands and pinches are constructed exactly from solved finger poses),
//! every transition a quintic ease, so clips are smooth at 120 Hz.

mod arms;
mod choreo;
mod corpus;
mod gait;
mod hand;
mod limb_ik;
mod render;
pub mod skeleton;
mod smooth;
mod stage;
pub mod subject;
#[cfg(test)]
mod tests;

pub use corpus::{clip_seed, corpus_clip_name, corpus_manifest, synth_corpus, synth_corpus_clips, CorpusEntry, CorpusManifest};
pub use skeleton::{BvhConvention, Pose, Skeleton, World};
pub use stage::Event;
pub use subject::{SubjectParams, MAX_HEIGHT, MIN_HEIGHT};

use crate::bvh::Bvh;
use crate::canonical::HumanFrame;
use crate::error::{MotionError, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Frame rate of synthesized clips.
pub const SYNTH_FPS: f64 = 120.0;

/// The file convention synthesized BVH uses: centimetres, Y-up.
pub const SYNTH_BVH: BvhConvention = BvhConvention { units_per_metre: 100.0, y_up: true };

/// Motion regimes (design.md §3.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Regime {
    LowActivity,
    Locomotion,
    Manipulation,
    CloseBimanual,
    GateTransition,
}

impl Regime {
    pub const ALL: [Regime; 5] =
        [Regime::LowActivity, Regime::Locomotion, Regime::Manipulation, Regime::CloseBimanual, Regime::GateTransition];

    pub fn name(self) -> &'static str {
        match self {
            Regime::LowActivity => "low-activity",
            Regime::Locomotion => "locomotion",
            Regime::Manipulation => "manipulation",
            Regime::CloseBimanual => "close-bimanual",
            Regime::GateTransition => "gate-transition",
        }
    }

    pub fn index(self) -> usize {
        Regime::ALL.iter().position(|r| *r == self).expect("listed")
    }

    /// The shortest clip that holds the regime's defining content.
    pub fn min_seconds(self) -> f64 {
        choreo::min_seconds(self)
    }
}

impl std::fmt::Display for Regime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Regime {
    type Err = MotionError;
    fn from_str(s: &str) -> Result<Regime> {
        Regime::ALL.into_iter().find(|r| r.name() == s).ok_or_else(|| {
            MotionError::Invalid(format!("unknown regime {s:?}: expected one of {}", Regime::ALL.map(|r| r.name()).join(", ")))
        })
    }
}

/// A synthesized clip with everything known about it.
#[derive(Debug, Clone)]
pub struct SynthClip {
    pub regime: Regime,
    pub seed: u64,
    pub subject: SubjectParams,
    pub skeleton: Skeleton,
    /// Joint-space frames at [`SYNTH_FPS`].
    pub poses: Vec<Pose>,
    /// Per frame, per foot (left, right): planted on the floor.
    pub planted: Vec<[bool; 2]>,
    pub events: Vec<Event>,
    /// Frames in which an arm goal was out of reach (the arm stopped short).
    pub unreached_arm_frames: usize,
}

impl SynthClip {
    pub fn num_frames(&self) -> usize {
        self.poses.len()
    }

    pub fn duration(&self) -> f64 {
        self.poses.len().saturating_sub(1) as f64 / SYNTH_FPS
    }

    /// Canonical frames by the synthesizer's own forward kinematics.
    pub fn canonical_frames(&self) -> Vec<HumanFrame> {
        let mut w = self.skeleton.new_world();
        self.poses
            .iter()
            .map(|p| {
                self.skeleton.fk(p, &mut w);
                self.skeleton.canonical(&w)
            })
            .collect()
    }

    /// World joint frames of every frame (synthesizer FK, project axes, metres).
    pub fn world_frames(&self) -> Vec<World> {
        self.poses
            .iter()
            .map(|p| {
                let mut w = self.skeleton.new_world();
                self.skeleton.fk(p, &mut w);
                w
            })
            .collect()
    }

    /// The clip as SOMA-rig BVH (centimetres, Y-up).
    pub fn to_bvh(&self) -> Result<Bvh> {
        self.skeleton.to_bvh(&self.poses, SYNTH_FPS, SYNTH_BVH)
    }
}

/// Synthesizes one clip of `seconds` (at least the regime's minimum) from `seed`.
pub fn synthesize_clip(regime: Regime, seconds: f64, seed: u64) -> Result<SynthClip> {
    if !(seconds.is_finite() && seconds >= regime.min_seconds()) {
        return Err(MotionError::Invalid(format!("{regime} clips need at least {} s (asked for {seconds} s)", regime.min_seconds())));
    }
    if seconds > 3600.0 {
        return Err(MotionError::Invalid(format!("clip length {seconds} s is over the 3600 s limit")));
    }
    // Independent streams: the subject does not depend on the regime or duration.
    let mut subject_rng = ChaCha8Rng::seed_from_u64(seed);
    subject_rng.set_stream(1);
    let subject = SubjectParams::sample(&mut subject_rng);
    let mut motion_rng = ChaCha8Rng::seed_from_u64(seed);
    motion_rng.set_stream(2 + regime.index() as u64);
    let skeleton = subject.skeleton();
    let n_frames = (seconds * SYNTH_FPS).round() as usize + 1;
    let duration = (n_frames - 1) as f64 / SYNTH_FPS;
    let stage = choreo::plan(regime, &subject, motion_rng, duration);
    let r = render::render(&stage, &skeleton, SYNTH_FPS, n_frames);
    let events = stage.events.iter().filter(|e| e.start < duration).cloned().collect();
    Ok(SynthClip {
        regime,
        seed,
        subject: subject.clone(),
        skeleton,
        poses: r.poses,
        planted: r.planted,
        events,
        unreached_arm_frames: r.unreached_arm_frames,
    })
}

/// Synthesizes one clip: the SOMA-rig BVH and the subject.
pub fn synthesize(regime: Regime, seconds: f64, seed: u64) -> Result<(Bvh, SubjectParams)> {
    let clip = synthesize_clip(regime, seconds, seed)?;
    Ok((clip.to_bvh()?, clip.subject))
}
