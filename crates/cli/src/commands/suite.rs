//! `bodyhand suite build`: a held-out residual-benchmark suite (design.md §12.1) made by the
//! project's own pipeline: synthesized motions (5 regimes, seeds recorded), triaxial
//! calibration, body IK, curation; the first N curated motions of each regime are listed
//! in `suite.json`. `bodyhand suite wrap` lists an existing retargeted/curated corpus
//! with regime labels as a suite.

use crate::inputs::MotionSource;
use crate::report::Ctx;
use anyhow::{anyhow, Context, Result};
use bodyhand_calibrate::{calibrate, Mode, PairSet};
use bodyhand_curate::{curate_corpus, CurateConfig, Curator};
use bodyhand_plant::suite::{SuiteManifest, SuiteMotion, REGIMES};
use bodyhand_robot::Robot;
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// Synthesize, calibrate, retarget and curate a suite of 5 regimes x N motions.
    Build(BuildArgs),
    /// List a directory of retargeted clips with regime labels as a suite (writes suite.json there).
    Wrap {
        dir: PathBuf,
        #[arg(long, default_value = "wrapped")]
        name: String,
    },
}

#[derive(clap::Args)]
pub struct BuildArgs {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    #[arg(long, default_value = "assets/calibration/ao29_pairs.json")]
    pairs: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Motions per regime in the suite.
    #[arg(long, default_value_t = 10)]
    per_regime: usize,
    /// Corpus seed; benchmark suites must use seeds no training corpus uses.
    #[arg(long, default_value_t = 9001)]
    seed: u64,
    /// Seconds per motion (gate-transition motions need at least 12).
    #[arg(long, default_value_t = 12.0)]
    seconds: f64,
    /// Extra motions synthesized per regime to cover curation rejections.
    #[arg(long, default_value_t = 0.6)]
    spare: f64,
    /// Regimes to keep (comma-separated; default all five).
    #[arg(long, value_delimiter = ',')]
    regimes: Vec<String>,
    /// Add the left-right mirror of every motion (training corpora).
    #[arg(long)]
    mirror: bool,
    /// Curation thresholds (TOML; any subset of configs/curate.toml, the rest default).
    #[arg(long)]
    curate_config: Option<PathBuf>,
    #[command(flatten)]
    self_collision: super::curate::SelfCollisionArgs,
}

/// The file a suite folder records what it was built from in.
pub const SUITE_FINGERPRINT_FILE: &str = "suite.fingerprint";

/// What to synthesize and keep.
pub struct SuiteSpec<'a> {
    pub per_regime: usize,
    pub seed: u64,
    pub seconds: f64,
    pub spare: f64,
    pub regimes: &'a [String],
    pub mirror: bool,
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    match a.cmd {
        Cmd::Build(b) => build(ctx, b),
        Cmd::Wrap { dir, name } => {
            let m = SuiteManifest::wrap(&dir, &name)?;
            bodyhand_fileio::write_json_atomic(&dir.join("suite.json"), &m)?;
            let v = json!({"suite": dir.join("suite.json").display().to_string(), "motions": m.motions.len()});
            ctx.emit(&v, || format!("{} motions listed in {}", m.motions.len(), dir.join("suite.json").display()));
            Ok(())
        }
    }
}

/// The whole pipeline into `out` with the default curation settings (and the robot
/// profile's self-collision settings); returns the manifest.
pub fn build_suite(ctx: &Ctx, robot_path: &Path, pairs_path: &Path, out: &Path, spec: &SuiteSpec) -> Result<SuiteManifest> {
    build_suite_with(ctx, robot_path, pairs_path, out, spec, None, &super::curate::SelfCollisionArgs::default())
}

/// [`build_suite`] with a curation config file and self-collision flags.
pub fn build_suite_with(
    ctx: &Ctx,
    robot_path: &Path,
    pairs_path: &Path,
    out: &Path,
    spec: &SuiteSpec,
    curate_config: Option<&Path>,
    self_collision: &super::curate::SelfCollisionArgs,
) -> Result<SuiteManifest> {
    let SuiteSpec { per_regime, seed, seconds, spare, .. } = *spec;
    if per_regime == 0 {
        return Err(anyhow!("--per-regime must be at least 1"));
    }
    let regimes: Vec<&str> = if spec.regimes.is_empty() { REGIMES.to_vec() } else { spec.regimes.iter().map(String::as_str).collect() };
    for r in &regimes {
        if !REGIMES.contains(r) {
            return Err(anyhow!("unknown regime '{r}' (known: {})", REGIMES.join(", ")));
        }
    }
    let robot = Robot::load(robot_path)?;
    let base_cfg = match curate_config {
        Some(p) => CurateConfig::load(p)?,
        None => CurateConfig::default(),
    };
    let curate_cfg = self_collision.apply(&robot, base_cfg)?;
    let synth_n = per_regime + ((per_regime as f64 * spare).ceil() as usize).max(1);
    let corpus = out.join("corpus");
    // A rerun (after a kill) resumes: synthesis is deterministic and rewrites the same
    // clips, retargeting and curation skip finished clips. Other settings would mix two
    // suites under one set of clip names, so they are refused.
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    for d in [out, corpus.as_path()] {
        bodyhand_fileio::remove_stale_temporaries(d).with_context(|| format!("cleaning {}", d.display()))?;
    }
    let fingerprint = bodyhand_fileio::Fingerprint::new()
        .part(robot.signature())
        .file(pairs_path)?
        .json(&(per_regime, synth_n, seed, seconds, spec.mirror))
        .json(&regimes)
        .json(&curate_cfg)
        .hex();
    bodyhand_fileio::claim_folder(
        out,
        SUITE_FINGERPRINT_FILE,
        &fingerprint,
        "it holds a suite built with another seed, size, robot, calibration pairs or curation configuration",
        "build into a new --out folder or empty this one",
    )?;
    ctx.info(format!("suite: synthesizing {synth_n} motions per regime (seed {seed}, {seconds} s) into {}", corpus.display()));
    let pb = ctx.progress((synth_n * REGIMES.len()) as u64, "synthesize");
    let synth = bodyhand_motion::synth::synth_corpus(&corpus, synth_n, seed, seconds, |_| pb.inc(1))?;
    pb.finish_and_clear();
    let pairs = PairSet::load(pairs_path)?;
    let cal = calibrate(&robot, &pairs, Mode::Triaxial, pairs_path)?;
    bodyhand_fileio::write_json_atomic(&out.join("calibration.json"), &cal)?;
    let source = MotionSource::default();
    let mut files: Vec<PathBuf> = Vec::new();
    for entry in synth.clips.iter().filter(|c| regimes.contains(&c.regime.name())) {
        let path = corpus.join(&entry.file);
        if spec.mirror {
            let clip = source.load(&path)?;
            let mut m = bodyhand_motion::ops::mirror(&clip);
            m.name = format!("{}-mirror", entry.name);
            m.regime = Some(entry.regime.name().to_string());
            let mp = corpus.join(format!("{}.hclip", m.name));
            bodyhand_motion::clipfile::save_clip(&m, &mp)?;
            files.push(mp);
        }
        files.push(path);
    }
    files.sort();
    let retargeted = out.join("retarget");
    super::retarget::run_batch(ctx, &robot, &cal, &files, &corpus, &source, &retargeted, &[], "retarget")?;
    let curated = out.join("curated");
    let curator = Curator::new(&robot, curate_cfg).map_err(anyhow::Error::msg)?;
    let clips = bodyhand_curate::list_clips(&retargeted).map_err(anyhow::Error::msg)?;
    let pb = ctx.progress(clips.len() as u64, "curate");
    let results = curate_corpus(&curator, &clips, &curated, || pb.inc(1)).map_err(anyhow::Error::msg)?;
    pb.finish_and_clear();
    bodyhand_curate::write_decisions(&results, &curated).map_err(anyhow::Error::msg)?;
    let mut motions = Vec::new();
    let mut shortfall = Vec::new();
    for regime in regimes.iter().copied() {
        let mut picked = 0;
        for entry in synth.clips.iter().filter(|c| c.regime.name() == regime) {
            if picked == per_regime {
                break;
            }
            let mut found = false;
            let names = [entry.name.clone(), format!("{}-mirror", entry.name)];
            for name in names.iter().take(if spec.mirror { 2 } else { 1 }) {
                let Some(r) = results.iter().find(|r| &r.clip == name) else { continue };
                let Some(output) = &r.output else { continue };
                let rel = Path::new(output).strip_prefix(out).map(Path::to_path_buf).unwrap_or_else(|_| PathBuf::from(output));
                motions.push(SuiteMotion {
                    name: name.clone(),
                    regime: regime.to_string(),
                    file: rel.display().to_string(),
                    seed: Some(entry.seed),
                });
                found = true;
            }
            picked += found as usize;
        }
        if picked < per_regime {
            shortfall.push(format!("{regime}: {picked} of {per_regime}"));
        }
    }
    if !shortfall.is_empty() {
        ctx.info(format!("warning: curation left too few motions ({}); raise --spare", shortfall.join(", ")));
    }
    let manifest = SuiteManifest {
        name: out.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
        corpus_seed: Some(seed),
        per_regime,
        motions,
    };
    bodyhand_fileio::write_json_atomic(&out.join("suite.json"), &manifest)?;
    Ok(manifest)
}

fn build(ctx: &Ctx, a: BuildArgs) -> Result<()> {
    let spec =
        SuiteSpec { per_regime: a.per_regime, seed: a.seed, seconds: a.seconds, spare: a.spare, regimes: &a.regimes, mirror: a.mirror };
    let m = build_suite_with(ctx, &a.robot, &a.pairs, &a.out, &spec, a.curate_config.as_deref(), &a.self_collision)
        .with_context(|| format!("building the suite in {}", a.out.display()))?;
    let mut per_regime = serde_json::Map::new();
    for r in REGIMES {
        per_regime.insert(r.into(), json!(m.motions.iter().filter(|x| x.regime == r).count()));
    }
    let v = json!({"suite": a.out.join("suite.json").display().to_string(), "motions": m.motions.len(), "per_regime": per_regime, "corpus_seed": a.seed});
    ctx.emit(&v, || format!("suite: {} motions in {}", m.motions.len(), a.out.join("suite.json").display()));
    Ok(())
}
