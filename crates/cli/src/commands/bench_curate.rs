//! `bodyhand bench curate`: throughput of the whole per-clip curation pipeline plus
//! selection (load, geometric validation, repair, alignment, screening with MuJoCo
//! replay, descriptors, curated-clip and record writes, decisions) over a corpus of
//! retargeted clips: clips/s and frames/s per worker thread. The corpus is `--input`,
//! or synthesized (seeded) and retargeted with the triaxial calibration first; only
//! the curation is timed, and plots are not drawn.

use crate::report::Ctx;
use anyhow::{Context, Result};
use bodyhand_calibrate::{calibrate, Mode, PairSet};
use bodyhand_curate::{curate_corpus, list_clips, select_corpus, worker_threads, write_decisions, CurateConfig, Curator};
use bodyhand_motion::source::{motion_files, MotionSource};
use bodyhand_robot::Robot;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    /// Calibration pairs used to retarget a synthesized corpus.
    #[arg(long, default_value = "assets/calibration/ao29_pairs.json")]
    pairs: PathBuf,
    /// Directory of `*.retarget.npz` clips; default: synthesize and retarget a corpus.
    #[arg(long)]
    input: Option<PathBuf>,
    /// Work directory (synthesized corpus, its retargeting, the curation output,
    /// which is cleared before the timed run so nothing is resumed).
    #[arg(long, default_value = "out/bench/curate")]
    work: PathBuf,
    /// Synthesized clips per motion regime (5 regimes).
    #[arg(long, default_value_t = 2)]
    per_regime: usize,
    /// Seconds per synthesized clip.
    #[arg(long, default_value_t = 12.0)]
    seconds: f64,
    #[arg(long, default_value_t = 7)]
    seed: u64,
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    let robot = Robot::load(&a.robot)?;
    let input = match &a.input {
        Some(dir) => dir.clone(),
        None => {
            let corpus = a.work.join("corpus");
            ctx.info(format!(
                "bench curate: synthesizing {} clips per regime ({} s, seed {}) into {}",
                a.per_regime,
                a.seconds,
                a.seed,
                corpus.display()
            ));
            bodyhand_motion::synth::synth_corpus(&corpus, a.per_regime, a.seed, a.seconds, |_| {})?;
            let pairs = PairSet::load(&a.pairs)?;
            let cal = calibrate(&robot, &pairs, Mode::Triaxial, &a.pairs)?;
            let files = motion_files(&corpus)?;
            let source = MotionSource::default();
            let dir = a.work.join("retarget");
            super::retarget::run_batch(ctx, &robot, &cal, &files, &corpus, &source, &dir, &[], "retarget")?;
            dir
        }
    };
    let files = list_clips(&input)?;
    let out = a.work.join("curated");
    if out.exists() {
        std::fs::remove_dir_all(&out).with_context(|| format!("clearing {}", out.display()))?;
    }
    let curator = Curator::new(&robot, CurateConfig::default())?;
    let threads = worker_threads();
    let pb = ctx.progress(files.len() as u64, "curate");
    let t0 = Instant::now();
    let mut results = curate_corpus(&curator, &files, &out, || pb.inc(1))?;
    let (coverage_ratio, _) = select_corpus(&mut results, &curator.cfg.selection, None);
    write_decisions(&results, &out)?;
    let secs = t0.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let hours: f64 = results.iter().map(|r| r.hours).sum();
    let frames: usize = results.iter().map(|r| r.frames).sum();
    let kept = results.iter().filter(|r| r.passed(bodyhand_curate::SELECTION)).count();
    let v = json!({
        "input": input.display().to_string(),
        "clips": files.len(),
        "frames": frames,
        "hours": hours,
        "kept": kept,
        "coverage_ratio": coverage_ratio,
        "seconds": secs,
        "threads": threads,
        "clips_per_s": files.len() as f64 / secs.max(1e-12),
        "frames_per_s": frames as f64 / secs.max(1e-12),
        "frames_per_s_per_core": frames as f64 / secs.max(1e-12) / threads as f64,
    });
    ctx.emit(&v, || {
        format!(
            "curation: {} clips ({frames} frames, {:.1} min) in {secs:.2} s on {threads} threads = {:.1} clips/s, {:.0} frames/s, {:.0} frames/s per core; {kept} kept",
            files.len(),
            hours * 60.0,
            files.len() as f64 / secs.max(1e-12),
            frames as f64 / secs.max(1e-12),
            frames as f64 / secs.max(1e-12) / threads as f64
        )
    });
    Ok(())
}
