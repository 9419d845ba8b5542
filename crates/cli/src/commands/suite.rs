//! `bodyhand suite build`: a held-out residual-benchmark suite or a training corpus
//! (design.md §12.1), built by `bodyhand_pipeline`; `--shard I/N` builds one shard's
//! motions and `--merge-shards N` joins the shards into what one process builds.
//! `bodyhand suite wrap` lists an existing retargeted/curated corpus with regime labels as
//! a suite.

use crate::report::Ctx;
use anyhow::{Context, Result};
use bodyhand_curate::CurateConfig;
use bodyhand_pipeline::{build_suite_job, Built, SuiteJob, SuiteSpec};
use bodyhand_plant::suite::{SuiteManifest, REGIMES};
use bodyhand_retarget::shard::Shard;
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
    /// Build only the motions shard I of N owns (0-based, by name, as `retarget --shard`):
    /// their synthesis, mirror, retargeting and per-clip curation, into the shared --out;
    /// every shard may run at once. Join them with --merge-shards N and the same settings.
    #[arg(long, conflicts_with = "merge_shards")]
    shard: Option<Shard>,
    /// Join the N finished shards in --out into the suite one process builds (corpus and
    /// retarget manifests, curation decisions, suite.json); refused while a shard is
    /// missing or was built with other settings.
    #[arg(long, value_name = "N")]
    merge_shards: Option<usize>,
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

/// The curation settings of a suite build: the file (or the defaults), then the robot
/// profile's self-collision settings, then the flags.
fn curate_config(robot_path: &Path, file: Option<&Path>, self_collision: &super::curate::SelfCollisionArgs) -> Result<CurateConfig> {
    let robot = Robot::load(robot_path)?;
    let base = match file {
        Some(p) => CurateConfig::load(p)?,
        None => CurateConfig::default(),
    };
    self_collision.apply(&robot, base)
}

/// The whole pipeline into `out` with the default curation settings (and the robot
/// profile's self-collision settings), with progress bars; returns the manifest.
pub fn build_suite(ctx: &Ctx, robot_path: &Path, pairs_path: &Path, out: &Path, spec: &SuiteSpec) -> Result<SuiteManifest> {
    let cfg = curate_config(robot_path, None, &super::curate::SelfCollisionArgs::default())?;
    Ok(bodyhand_pipeline::build_suite(robot_path, pairs_path, out, spec, cfg, &ctx.bars())?)
}

fn build(ctx: &Ctx, a: BuildArgs) -> Result<()> {
    let spec =
        SuiteSpec { per_regime: a.per_regime, seed: a.seed, seconds: a.seconds, spare: a.spare, regimes: &a.regimes, mirror: a.mirror };
    let job = match (a.shard, a.merge_shards) {
        (Some(s), _) => SuiteJob::Shard(s),
        (None, Some(n)) => SuiteJob::Merge(n),
        (None, None) => SuiteJob::Whole,
    };
    let context = || format!("building the suite in {}", a.out.display());
    let cfg = curate_config(&a.robot, a.curate_config.as_deref(), &a.self_collision).with_context(context)?;
    let built = build_suite_job(&a.robot, &a.pairs, &a.out, &spec, cfg, job, &ctx.bars()).with_context(context)?;
    let m = match built {
        Built::Suite(m) => m,
        Built::Shard { shard, record, synthesized, retargeted, curated } => {
            let v = json!({"shard": shard.to_string(), "synthesized": synthesized, "retargeted": retargeted, "curated": curated,
                           "record": record.display().to_string()});
            ctx.emit(&v, || {
                format!(
                    "suite shard {shard}: {synthesized} motions synthesized, {retargeted} clips retargeted, {curated} through curation; {} \
                     (suite.json at --merge-shards {})",
                    record.display(),
                    shard.count
                )
            });
            return Ok(());
        }
    };
    let mut per_regime = serde_json::Map::new();
    for r in REGIMES {
        per_regime.insert(r.into(), json!(m.motions.iter().filter(|x| x.regime == r).count()));
    }
    let v = json!({"suite": a.out.join("suite.json").display().to_string(), "motions": m.motions.len(), "per_regime": per_regime, "corpus_seed": a.seed});
    ctx.emit(&v, || format!("suite: {} motions in {}", m.motions.len(), a.out.join("suite.json").display()));
    Ok(())
}
