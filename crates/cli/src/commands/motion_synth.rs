//! `bodyhand motion synth` and `bodyhand motion synth-corpus`: synthetic SOMA-rig BVH
//! from the motion synthesizer (bodyhand_motion::synth). The argument structs and run
//! functions are used as variants of the `motion` subcommand.

use crate::report::Ctx;
use anyhow::{Context, Result};
use bodyhand_motion::synth::{synth_corpus, synthesize_clip, Regime};
use serde_json::json;
use std::path::PathBuf;

fn parse_regime(s: &str) -> Result<Regime, String> {
    s.parse::<Regime>().map_err(|e| e.to_string())
}

#[derive(clap::Args)]
pub struct SynthArgs {
    /// low-activity | locomotion | manipulation | close-bimanual | gate-transition
    #[arg(long, value_parser = parse_regime)]
    pub regime: Regime,
    /// Clip length in seconds (each regime has a minimum; gate-transition 12 s).
    #[arg(long, default_value_t = 12.0)]
    pub seconds: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output BVH (SOMA rig, centimetres, Y-up, 120 Hz).
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(clap::Args)]
pub struct SynthCorpusArgs {
    /// Output directory: <regime>-<index>.bvh and manifest.json.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 2)]
    pub per_regime: usize,
    /// Corpus seed; each clip's seed derives from it, its regime and index.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Length of every clip in seconds.
    #[arg(long, default_value_t = 12.0)]
    pub seconds: f64,
}

pub fn run_synth(ctx: &Ctx, a: SynthArgs) -> Result<()> {
    let clip = synthesize_clip(a.regime, a.seconds, a.seed)?;
    let bvh = clip.to_bvh()?;
    bvh.save(&a.out).with_context(|| format!("writing {}", a.out.display()))?;
    let value = json!({
        "out": a.out.display().to_string(),
        "regime": a.regime.name(),
        "seed": a.seed,
        "fps": bvh.fps(),
        "frames": clip.num_frames(),
        "duration_s": clip.duration(),
        "joints": bvh.joints.len(),
        "subject": clip.subject,
        "events": clip.events,
        "unreached_arm_frames": clip.unreached_arm_frames,
    });
    ctx.emit(&value, || {
        format!(
            "wrote {} ({} clip, {:.1} s, {} frames at 120 Hz, subject {:.3} m, {} events)",
            a.out.display(),
            a.regime,
            clip.duration(),
            clip.num_frames(),
            clip.subject.height,
            clip.events.len()
        )
    });
    Ok(())
}

pub fn run_synth_corpus(ctx: &Ctx, a: SynthCorpusArgs) -> Result<()> {
    let pb = ctx.progress((a.per_regime * Regime::ALL.len()) as u64, "synth");
    let manifest = synth_corpus(&a.out, a.per_regime, a.seed, a.seconds, |_| pb.inc(1))?;
    pb.finish_and_clear();
    let frames: usize = manifest.clips.iter().map(|c| c.frames).sum();
    let heights: Vec<f64> = manifest.clips.iter().map(|c| c.subject_height).collect();
    let (hmin, hmax) = heights.iter().fold((f64::MAX, f64::MIN), |(lo, hi), &h| (lo.min(h), hi.max(h)));
    let seconds: f64 = manifest.clips.iter().map(|c| c.duration).sum();
    let value = json!({
        "out": a.out.display().to_string(),
        "manifest": a.out.join("manifest.json").display().to_string(),
        "corpus_seed": a.seed,
        "per_regime": a.per_regime,
        "clips": manifest.clips.len(),
        "frames": frames,
        "total_seconds": seconds,
        "fps": manifest.fps,
        "subject_height_m": [hmin, hmax],
        "regimes": Regime::ALL.map(|r| r.name()),
    });
    ctx.emit(&value, || {
        format!(
            "wrote {} clips ({:.1} s, {} frames) and manifest.json to {}; subject heights {:.3}-{:.3} m",
            manifest.clips.len(),
            seconds,
            frames,
            a.out.display(),
            hmin,
            hmax
        )
    });
    Ok(())
}
