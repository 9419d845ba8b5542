//! A synthetic corpus: `per_regime` clips of each regime as `<regime>-<index>.bvh` plus
//! `manifest.json`, generated in parallel and byte-identical for the same corpus seed.
//!
//! Each clip's seed is derived from (corpus seed, regime, index) by a SplitMix64-style
//! mix and recorded in the manifest, so corpora from different corpus seeds (a training
//! set and a benchmark set) draw disjoint clip seeds, and any clip can be regenerated
//! alone with `bodyhand motion synth --seed <clip seed>`.

use super::{synthesize_clip, Event, Regime, SYNTH_FPS};
use crate::error::{MotionError, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::seed::splitmix64 as splitmix;

/// The seed of clip `index` of `regime` in the corpus seeded `corpus_seed`.
pub fn clip_seed(corpus_seed: u64, regime: Regime, index: usize) -> u64 {
    splitmix(splitmix(splitmix(corpus_seed) ^ (regime.index() as u64 + 1)) ^ index as u64)
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CorpusEntry {
    pub name: String,
    pub file: String,
    pub regime: Regime,
    pub seed: u64,
    pub subject_height: f64,
    pub duration: f64,
    pub frames: usize,
    pub events: Vec<Event>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CorpusManifest {
    pub corpus_seed: u64,
    pub per_regime: usize,
    pub seconds: f64,
    pub fps: f64,
    /// The rig mapping that reads the clips.
    pub rig: String,
    pub clips: Vec<CorpusEntry>,
}

/// Writes the corpus into `out_dir`; `on_clip` is called (from worker threads) as each
/// clip is written. Clips are written atomically, the manifest last.
pub fn synth_corpus(
    out_dir: &Path,
    per_regime: usize,
    seed: u64,
    seconds: f64,
    on_clip: impl Fn(&CorpusEntry) + Sync,
) -> Result<CorpusManifest> {
    let clips = synth_corpus_clips(out_dir, per_regime, seed, seconds, |_| true, on_clip)?;
    let manifest = corpus_manifest(per_regime, seed, seconds, clips);
    let path = out_dir.join("manifest.json");
    bodyhand_fileio::write_json_atomic(&path, &manifest).map_err(|e| MotionError::io(&path, e))?;
    Ok(manifest)
}

/// The name of clip `index` of `regime` in a synthesized corpus (its file is `<name>.bvh`).
pub fn corpus_clip_name(regime: Regime, index: usize) -> String {
    format!("{}-{index:03}", regime.name())
}

/// The manifest [`synth_corpus`] writes, over the entries of its clips in corpus order.
pub fn corpus_manifest(per_regime: usize, seed: u64, seconds: f64, clips: Vec<CorpusEntry>) -> CorpusManifest {
    CorpusManifest { corpus_seed: seed, per_regime, seconds, fps: SYNTH_FPS, rig: "soma".into(), clips }
}

/// The clips of [`synth_corpus`] whose names `keep` accepts, written into `out_dir`
/// without a manifest (a shard of a corpus job writes its part); returns their entries
/// in corpus order (regime by regime, by index).
pub fn synth_corpus_clips(
    out_dir: &Path,
    per_regime: usize,
    seed: u64,
    seconds: f64,
    keep: impl Fn(&str) -> bool + Sync,
    on_clip: impl Fn(&CorpusEntry) + Sync,
) -> Result<Vec<CorpusEntry>> {
    if per_regime == 0 {
        return Err(MotionError::Invalid("--per-regime must be at least 1".into()));
    }
    for r in Regime::ALL {
        if !(seconds.is_finite() && seconds >= r.min_seconds()) {
            return Err(MotionError::Invalid(format!("{r} clips need at least {} s (asked for {seconds} s)", r.min_seconds())));
        }
    }
    std::fs::create_dir_all(out_dir).map_err(|e| MotionError::io(out_dir, e))?;
    let jobs: Vec<(Regime, usize)> =
        Regime::ALL.iter().flat_map(|&r| (0..per_regime).map(move |i| (r, i))).filter(|&(r, i)| keep(&corpus_clip_name(r, i))).collect();
    jobs.par_iter()
        .map(|&(regime, index)| {
            let cs = clip_seed(seed, regime, index);
            let clip = synthesize_clip(regime, seconds, cs)?;
            let name = corpus_clip_name(regime, index);
            let file = format!("{name}.bvh");
            clip.to_bvh()?.save(&out_dir.join(&file))?;
            let entry = CorpusEntry {
                name,
                file,
                regime,
                seed: cs,
                subject_height: clip.subject.height,
                duration: clip.duration(),
                frames: clip.num_frames(),
                events: clip.events,
            };
            on_clip(&entry);
            Ok(entry)
        })
        .collect::<Result<Vec<_>>>()
}
