//! `bodyhand suite build`: a held-out residual-benchmark suite (design.md §12.1) made by the
//! project's own pipeline: synthesized motions (5 regimes, seeds recorded), triaxial
//! calibration, body IK, curation; the first N curated motions of each regime are listed
//! in `suite.json`. `--shard I/N` builds one shard's motions and `--merge-shards N`
//! joins the shards into what one process builds. `bodyhand suite wrap` lists an existing retargeted/curated corpus
//! with regime labels as a suite.

use crate::inputs::MotionSource;
use crate::report::Ctx;
use anyhow::{anyhow, Context, Result};
use bodyhand_calibrate::{calibrate, Mode, PairSet};
use bodyhand_curate::shard::{curate_shard, merge_shards};
use bodyhand_curate::{curate_corpus, CurateConfig, Curator};
use bodyhand_motion::synth::{corpus_clip_name, corpus_manifest, synth_corpus_clips, CorpusEntry, CorpusManifest, Regime};
use bodyhand_plant::suite::{SuiteManifest, SuiteMotion, REGIMES};
use bodyhand_retarget::shard::{merge_manifests, Shard};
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
    match build_suite_job(ctx, robot_path, pairs_path, out, spec, curate_config, self_collision, SuiteJob::Whole)? {
        Built::Suite(m) => Ok(m),
        Built::Shard { .. } => unreachable!("a whole build makes the suite"),
    }
}

/// How much of a suite build one process does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SuiteJob {
    /// Everything, here.
    Whole,
    /// The clips shard I of N owns (by name; a mirror is a clip of its own name): their
    /// synthesis, mirror, retargeting and per-clip curation stages, into the shared folder.
    Shard(Shard),
    /// After N shards have finished: the corpus manifest, the retarget manifest, the
    /// curation decisions and `suite.json`, as a whole build writes them.
    Merge(usize),
}

/// What [`build_suite_job`] made.
pub enum Built {
    Suite(SuiteManifest),
    Shard { shard: Shard, synthesized: usize, retargeted: usize, curated: usize },
}

/// Shard I's record file in a suite folder.
fn shard_record_file(shard: Shard) -> String {
    shard.file_named("suite")
}

/// Refuses a merge while a shard's record is missing or holds another fingerprint.
fn check_shard_records(out: &Path, count: usize, fingerprint: &str) -> Result<()> {
    anyhow::ensure!(count > 0, "{}: merging 0 shards", out.display());
    for index in 0..count {
        let shard = Shard { index, count };
        let path = out.join(shard_record_file(shard));
        let text = std::fs::read_to_string(&path)
            .map_err(|e| anyhow!("{}: shard {shard} has not finished (no {}: {e})", out.display(), path.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| anyhow!("{}: not a suite shard record: {e}", path.display()))?;
        let theirs = v["fingerprint"].as_str().unwrap_or("");
        anyhow::ensure!(
            theirs == fingerprint,
            "{}: shard {shard} was built with another seed, size, robot, calibration pairs or curation configuration than this merge \
             (fingerprint {} there, {} now); rerun it with the merge's settings",
            path.display(),
            &theirs[..theirs.len().min(12)],
            &fingerprint[..12]
        );
    }
    Ok(())
}

/// Joins the corpus manifests of `count` shards into the one a whole build writes.
fn merge_corpus_manifests(corpus: &Path, count: usize, synth_n: usize, seed: u64, seconds: f64) -> Result<Vec<CorpusEntry>> {
    let mut by_name = std::collections::HashMap::new();
    for index in 0..count {
        let path = corpus.join(Shard { index, count }.manifest_file());
        let text = std::fs::read_to_string(&path).with_context(|| format!("{}: cannot read", path.display()))?;
        let m: CorpusManifest = serde_json::from_str(&text).with_context(|| format!("{}: not a corpus manifest", path.display()))?;
        by_name.extend(m.clips.into_iter().map(|e| (e.name.clone(), e)));
    }
    let mut clips = Vec::new();
    for regime in Regime::ALL {
        for index in 0..synth_n {
            let name = corpus_clip_name(regime, index);
            let e = by_name.remove(&name).ok_or_else(|| {
                anyhow!(
                    "{}: clip {name} is in no shard's corpus manifest (shard {} of {count})",
                    corpus.display(),
                    Shard::of_name(&name, count)
                )
            })?;
            clips.push(e);
        }
    }
    let path = corpus.join("manifest.json");
    bodyhand_fileio::write_json_atomic(&path, &corpus_manifest(synth_n, seed, seconds, clips.clone()))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(clips)
}

/// The whole pipeline, one shard of it, or the merge of its shards into `out`.
#[allow(clippy::too_many_arguments)]
pub fn build_suite_job(
    ctx: &Ctx,
    robot_path: &Path,
    pairs_path: &Path,
    out: &Path,
    spec: &SuiteSpec,
    curate_config: Option<&Path>,
    self_collision: &super::curate::SelfCollisionArgs,
    job: SuiteJob,
) -> Result<Built> {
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
    let fingerprint = bodyhand_fileio::Fingerprint::new()
        .part(robot.signature())
        .file(pairs_path)?
        .json(&(per_regime, synth_n, seed, seconds, spec.mirror))
        .json(&regimes)
        .json(&curate_cfg)
        .hex();
    if let SuiteJob::Merge(n) = job {
        check_shard_records(out, n, &fingerprint)?;
    }
    if !matches!(job, SuiteJob::Shard(_)) {
        // Shards may be writing beside each other, so their temporaries wait for the
        // merge, which runs once every shard has finished.
        for d in [out, corpus.as_path()] {
            bodyhand_fileio::remove_stale_temporaries(d).with_context(|| format!("cleaning {}", d.display()))?;
        }
    }
    bodyhand_fileio::claim_folder(
        out,
        SUITE_FINGERPRINT_FILE,
        &fingerprint,
        "it holds a suite built with another seed, size, robot, calibration pairs or curation configuration",
        "build into a new --out folder or empty this one",
    )?;
    let mirror_name = |name: &str| format!("{name}-mirror");
    let synth: Vec<CorpusEntry> = match job {
        SuiteJob::Whole => {
            ctx.info(format!("suite: synthesizing {synth_n} motions per regime (seed {seed}, {seconds} s) into {}", corpus.display()));
            let pb = ctx.progress((synth_n * REGIMES.len()) as u64, "synthesize");
            let m = bodyhand_motion::synth::synth_corpus(&corpus, synth_n, seed, seconds, |_| pb.inc(1))?;
            pb.finish_and_clear();
            m.clips
        }
        SuiteJob::Shard(s) => {
            // The clips this shard owns, and the source of every mirror it owns (another
            // shard may write the same source too: same bytes, each write atomic).
            let mut needed = std::collections::HashSet::new();
            for regime in Regime::ALL {
                for index in 0..synth_n {
                    let name = corpus_clip_name(regime, index);
                    if s.owns_name(&name) || (spec.mirror && regimes.contains(&regime.name()) && s.owns_name(&mirror_name(&name))) {
                        needed.insert(name);
                    }
                }
            }
            let pb = ctx.progress(needed.len() as u64, "synthesize");
            let clips = synth_corpus_clips(&corpus, synth_n, seed, seconds, |n| needed.contains(n), |_| pb.inc(1))?;
            pb.finish_and_clear();
            let owned: Vec<CorpusEntry> = clips.iter().filter(|e| s.owns_name(&e.name)).cloned().collect();
            let path = corpus.join(s.manifest_file());
            bodyhand_fileio::write_json_atomic(&path, &corpus_manifest(synth_n, seed, seconds, owned))
                .with_context(|| format!("writing {}", path.display()))?;
            clips
        }
        SuiteJob::Merge(n) => merge_corpus_manifests(&corpus, n, synth_n, seed, seconds)?,
    };
    let pairs = PairSet::load(pairs_path)?;
    let cal = calibrate(&robot, &pairs, Mode::Triaxial, pairs_path)?;
    bodyhand_fileio::write_json_atomic(&out.join("calibration.json"), &cal)?;
    let source = MotionSource::default();
    let makes = |name: &str| match job {
        SuiteJob::Whole => true,
        SuiteJob::Shard(s) => s.owns_name(name),
        SuiteJob::Merge(_) => false,
    };
    let mut files: Vec<PathBuf> = Vec::new();
    for entry in synth.iter().filter(|c| regimes.contains(&c.regime.name())) {
        let path = corpus.join(&entry.file);
        if spec.mirror {
            let name = mirror_name(&entry.name);
            let mp = corpus.join(format!("{name}.hclip"));
            if makes(&name) {
                let clip = source.load(&path)?;
                let mut m = bodyhand_motion::ops::mirror(&clip);
                m.name = name;
                m.regime = Some(entry.regime.name().to_string());
                bodyhand_motion::clipfile::save_clip(&m, &mp)?;
            }
            files.push(mp);
        }
        files.push(path);
    }
    files.sort();
    // The labels a whole build reads from the corpus manifest, known before a shard's
    // part of it is written.
    let labels: std::collections::HashMap<String, String> = synth.iter().map(|e| (e.name.clone(), e.regime.name().to_string())).collect();
    let retargeted = out.join("retarget");
    let retarget_manifest = match job {
        SuiteJob::Whole => {
            super::retarget::run_batch_labelled(ctx, &robot, &cal, &files, &labels, &source, &retargeted, &[], None, "retarget")?
        }
        SuiteJob::Shard(s) => {
            super::retarget::run_batch_labelled(ctx, &robot, &cal, &files, &labels, &source, &retargeted, &[], Some(s), "retarget")?
        }
        SuiteJob::Merge(n) => merge_manifests(&retargeted, n, &files)?,
    };
    let curated = out.join("curated");
    let curator = Curator::new(&robot, curate_cfg)?;
    let results = match job {
        SuiteJob::Whole => {
            let clips = bodyhand_curate::list_clips(&retargeted)?;
            let pb = ctx.progress(clips.len() as u64, "curate");
            let r = curate_corpus(&curator, &clips, &curated, || pb.inc(1))?;
            pb.finish_and_clear();
            r
        }
        SuiteJob::Shard(s) => {
            let pb = ctx.progress(retarget_manifest.clips.len() as u64, "curate");
            let r = curate_shard(&curator, &retargeted, &curated, s, || pb.inc(1))?;
            pb.finish_and_clear();
            let record = json!({
                "shard": s.to_string(),
                "fingerprint": fingerprint,
                "synthesized": synth.iter().filter(|e| s.owns_name(&e.name)).count(),
                "retargeted": retarget_manifest.clips.len(),
                "curated": r.iter().filter(|c| c.output.is_some()).count(),
            });
            bodyhand_fileio::write_json_atomic(&out.join(shard_record_file(s)), &record)?;
            return Ok(Built::Shard {
                shard: s,
                synthesized: record["synthesized"].as_u64().unwrap_or(0) as usize,
                retargeted: retarget_manifest.clips.len(),
                curated: record["curated"].as_u64().unwrap_or(0) as usize,
            });
        }
        SuiteJob::Merge(n) => merge_shards(&curator, &retargeted, &curated, n)?,
    };
    bodyhand_curate::write_decisions(&results, &curated)?;
    let mut motions = Vec::new();
    let mut shortfall = Vec::new();
    for regime in regimes.iter().copied() {
        let mut picked = 0;
        for entry in synth.iter().filter(|c| c.regime.name() == regime) {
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
    Ok(Built::Suite(manifest))
}

fn build(ctx: &Ctx, a: BuildArgs) -> Result<()> {
    let spec =
        SuiteSpec { per_regime: a.per_regime, seed: a.seed, seconds: a.seconds, spare: a.spare, regimes: &a.regimes, mirror: a.mirror };
    let job = match (a.shard, a.merge_shards) {
        (Some(s), _) => SuiteJob::Shard(s),
        (None, Some(n)) => SuiteJob::Merge(n),
        (None, None) => SuiteJob::Whole,
    };
    let built = build_suite_job(ctx, &a.robot, &a.pairs, &a.out, &spec, a.curate_config.as_deref(), &a.self_collision, job)
        .with_context(|| format!("building the suite in {}", a.out.display()))?;
    let m = match built {
        Built::Suite(m) => m,
        Built::Shard { shard, synthesized, retargeted, curated } => {
            let record = a.out.join(shard_record_file(shard));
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
