//! A residual-benchmark suite or a training corpus (docs/design.md §12.1), made by the
//! project's own pipeline: synthesized motions (5 regimes, seeds recorded), left-right
//! mirrors (optional), triaxial calibration, body IK, curation; the first N curated
//! motions of each regime are listed in `suite.json`.

use crate::progress::Progress;
use crate::retarget_batch::{retarget_files, BatchError};
use bodyhand_calibrate::{calibrate, CalibError, Mode, PairSet};
use bodyhand_curate::shard::{curate_shard, merge_shards};
use bodyhand_curate::{curate_corpus, CurateConfig, CurateError, Curator};
use bodyhand_motion::source::{InputError, MotionSource};
use bodyhand_motion::synth::{corpus_clip_name, corpus_manifest, synth_corpus_clips, CorpusEntry, CorpusManifest, Regime};
use bodyhand_motion::MotionError;
use bodyhand_plant::suite::{SuiteManifest, SuiteMotion, REGIMES};
use bodyhand_retarget::shard::{merge_manifests, Shard};
use bodyhand_retarget::MergeError;
use bodyhand_robot::Robot;
use serde_json::json;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

/// The file a suite folder records what it was built from in.
pub const SUITE_FINGERPRINT_FILE: &str = "suite.fingerprint";

/// What to synthesize and keep.
pub struct SuiteSpec<'a> {
    pub per_regime: usize,
    pub seed: u64,
    /// Seconds per motion (gate-transition motions need at least 12).
    pub seconds: f64,
    /// Extra motions synthesized per regime, as a share of `per_regime`, to cover
    /// curation rejections.
    pub spare: f64,
    /// Regimes to keep (empty: all five).
    pub regimes: &'a [String],
    /// Add the left-right mirror of every motion (training corpora).
    pub mirror: bool,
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
    Shard { shard: Shard, record: PathBuf, synthesized: usize, retargeted: usize, curated: usize },
}

/// Why a suite could not be built: one line naming the file or the setting, the cause
/// kept as its source.
#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    #[error("--per-regime must be at least 1")]
    NoMotions,
    #[error("unknown regime '{0}' (known: {known})", known = REGIMES.join(", "))]
    UnknownRegime(String),
    #[error(transparent)]
    Robot(#[from] bodyhand_robot::RobotError),
    #[error("{}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: merging 0 shards", dir.display())]
    NoShards { dir: PathBuf },
    #[error("{}: shard {shard} has not finished (no {}: {source})", dir.display(), record.display())]
    ShardMissing { dir: PathBuf, shard: Shard, record: PathBuf, source: std::io::Error },
    #[error("{}: not a suite shard record: {source}", record.display())]
    ShardRecord { record: PathBuf, source: serde_json::Error },
    #[error(
        "{}: shard {shard} was built with another seed, size, robot, calibration pairs or curation configuration than this merge \
         (fingerprint {theirs} there, {ours} now); rerun it with the merge's settings",
        record.display()
    )]
    ShardSettings { record: PathBuf, shard: Shard, theirs: String, ours: String },
    #[error("{}: not a corpus manifest", path.display())]
    CorpusManifest { path: PathBuf, source: serde_json::Error },
    #[error("{}: clip {name} is in no shard's corpus manifest (shard {owner} of {count})", dir.display())]
    ClipInNoShard { dir: PathBuf, name: String, owner: Shard, count: usize },
    #[error(transparent)]
    Motion(#[from] MotionError),
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Calibration(#[from] CalibError),
    #[error(transparent)]
    Retarget(#[from] BatchError),
    #[error(transparent)]
    RetargetMerge(#[from] MergeError),
    #[error(transparent)]
    Curate(#[from] CurateError),
}

type Result<T, E = SuiteError> = std::result::Result<T, E>;

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SuiteError + '_ {
    move |source| SuiteError::Io { path: path.to_path_buf(), source }
}

/// The whole pipeline into `out`; returns the manifest.
pub fn build_suite(
    robot_path: &Path,
    pairs_path: &Path,
    out: &Path,
    spec: &SuiteSpec,
    curate_cfg: CurateConfig,
    progress: &dyn Progress,
) -> Result<SuiteManifest> {
    match build_suite_job(robot_path, pairs_path, out, spec, curate_cfg, SuiteJob::Whole, progress)? {
        Built::Suite(m) => Ok(m),
        Built::Shard { .. } => unreachable!("a whole build makes the suite"),
    }
}

/// Shard I's record file in a suite folder.
fn shard_record_file(shard: Shard) -> String {
    shard.file_named("suite")
}

/// Refuses a merge while a shard's record is missing or holds another fingerprint.
fn check_shard_records(out: &Path, count: usize, fingerprint: &str) -> Result<()> {
    if count == 0 {
        return Err(SuiteError::NoShards { dir: out.to_path_buf() });
    }
    for index in 0..count {
        let shard = Shard { index, count };
        let record = out.join(shard_record_file(shard));
        let text = std::fs::read_to_string(&record).map_err(|source| SuiteError::ShardMissing {
            dir: out.to_path_buf(),
            shard,
            record: record.clone(),
            source,
        })?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|source| SuiteError::ShardRecord { record: record.clone(), source })?;
        let theirs = v["fingerprint"].as_str().unwrap_or("");
        if theirs != fingerprint {
            return Err(SuiteError::ShardSettings {
                record,
                shard,
                theirs: theirs[..theirs.len().min(12)].to_string(),
                ours: fingerprint[..12].to_string(),
            });
        }
    }
    Ok(())
}

/// Joins the corpus manifests of `count` shards into the one a whole build writes.
fn merge_corpus_manifests(corpus: &Path, count: usize, synth_n: usize, seed: u64, seconds: f64) -> Result<Vec<CorpusEntry>> {
    let mut by_name = HashMap::new();
    for index in 0..count {
        let path = corpus.join(Shard { index, count }.manifest_file());
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let m: CorpusManifest = serde_json::from_str(&text).map_err(|source| SuiteError::CorpusManifest { path: path.clone(), source })?;
        by_name.extend(m.clips.into_iter().map(|e| (e.name.clone(), e)));
    }
    let mut clips = Vec::new();
    for regime in Regime::ALL {
        for index in 0..synth_n {
            let name = corpus_clip_name(regime, index);
            let e = by_name.remove(&name).ok_or_else(|| SuiteError::ClipInNoShard {
                dir: corpus.to_path_buf(),
                owner: Shard::of_name(&name, count),
                name: name.clone(),
                count,
            })?;
            clips.push(e);
        }
    }
    let path = corpus.join("manifest.json");
    bodyhand_fileio::write_json_atomic(&path, &corpus_manifest(synth_n, seed, seconds, clips.clone())).map_err(io(&path))?;
    Ok(clips)
}

fn mirror_name(name: &str) -> String {
    format!("{name}-mirror")
}

/// The regimes a spec keeps, checked.
fn kept_regimes(spec: &SuiteSpec) -> Result<Vec<&'static str>> {
    if spec.per_regime == 0 {
        return Err(SuiteError::NoMotions);
    }
    if spec.regimes.is_empty() {
        return Ok(REGIMES.to_vec());
    }
    spec.regimes.iter().map(|r| REGIMES.iter().copied().find(|k| k == r).ok_or_else(|| SuiteError::UnknownRegime(r.clone()))).collect()
}

/// The synthesized clips of this job: all of them, the ones a shard needs (its own and
/// the sources of its mirrors), or the merge's record of every shard's.
fn synthesize(
    job: SuiteJob,
    corpus: &Path,
    spec: &SuiteSpec,
    synth_n: usize,
    regimes: &[&str],
    progress: &dyn Progress,
) -> Result<Vec<CorpusEntry>> {
    let (seed, seconds) = (spec.seed, spec.seconds);
    match job {
        SuiteJob::Whole => {
            progress
                .info(&format!("suite: synthesizing {synth_n} motions per regime (seed {seed}, {seconds} s) into {}", corpus.display()));
            progress.begin("synthesize", (synth_n * REGIMES.len()) as u64);
            let m = bodyhand_motion::synth::synth_corpus(corpus, synth_n, seed, seconds, |_| progress.step())?;
            progress.end();
            Ok(m.clips)
        }
        SuiteJob::Shard(s) => {
            // Another shard may write the same mirror source too: same bytes, each write atomic.
            let mut needed = HashSet::new();
            for regime in Regime::ALL {
                for index in 0..synth_n {
                    let name = corpus_clip_name(regime, index);
                    if s.owns_name(&name) || (spec.mirror && regimes.contains(&regime.name()) && s.owns_name(&mirror_name(&name))) {
                        needed.insert(name);
                    }
                }
            }
            progress.begin("synthesize", needed.len() as u64);
            let clips = synth_corpus_clips(corpus, synth_n, seed, seconds, |n| needed.contains(n), |_| progress.step())?;
            progress.end();
            let owned: Vec<CorpusEntry> = clips.iter().filter(|e| s.owns_name(&e.name)).cloned().collect();
            let path = corpus.join(s.manifest_file());
            bodyhand_fileio::write_json_atomic(&path, &corpus_manifest(synth_n, seed, seconds, owned)).map_err(io(&path))?;
            Ok(clips)
        }
        SuiteJob::Merge(n) => merge_corpus_manifests(corpus, n, synth_n, seed, seconds),
    }
}

/// The motion files of the kept regimes, with each one's mirror beside it (written here
/// when this job makes it), sorted.
fn motion_files(
    job: SuiteJob,
    corpus: &Path,
    synth: &[CorpusEntry],
    spec: &SuiteSpec,
    regimes: &[&str],
    source: &MotionSource,
) -> Result<Vec<PathBuf>> {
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
    Ok(files)
}

/// The first `per_regime` curated motions of each regime (a motion and its mirror count
/// as one); the regimes that fell short.
fn select(
    out: &Path,
    synth: &[CorpusEntry],
    results: &[bodyhand_curate::ClipResult],
    spec: &SuiteSpec,
    regimes: &[&str],
) -> (Vec<SuiteMotion>, Vec<String>) {
    let mut motions = Vec::new();
    let mut shortfall = Vec::new();
    for regime in regimes.iter().copied() {
        let mut picked = 0;
        for entry in synth.iter().filter(|c| c.regime.name() == regime) {
            if picked == spec.per_regime {
                break;
            }
            let mut found = false;
            let names = [entry.name.clone(), mirror_name(&entry.name)];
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
        if picked < spec.per_regime {
            shortfall.push(format!("{regime}: {picked} of {}", spec.per_regime));
        }
    }
    (motions, shortfall)
}

/// The whole pipeline, one shard of it, or the merge of its shards into `out`, with
/// `curate_cfg` (already resolved for the robot).
pub fn build_suite_job(
    robot_path: &Path,
    pairs_path: &Path,
    out: &Path,
    spec: &SuiteSpec,
    curate_cfg: CurateConfig,
    job: SuiteJob,
    progress: &dyn Progress,
) -> Result<Built> {
    let regimes = kept_regimes(spec)?;
    let robot = Robot::load(robot_path)?;
    let synth_n = spec.per_regime + ((spec.per_regime as f64 * spec.spare).ceil() as usize).max(1);
    let corpus = out.join("corpus");
    // A rerun (after a kill) resumes: synthesis is deterministic and rewrites the same
    // clips, retargeting and curation skip finished clips. Other settings would mix two
    // suites under one set of clip names, so they are refused.
    std::fs::create_dir_all(out).map_err(io(out))?;
    let fingerprint = bodyhand_fileio::Fingerprint::new()
        .part(robot.signature())
        .file(pairs_path)
        .map_err(io(pairs_path))?
        .json(&(spec.per_regime, synth_n, spec.seed, spec.seconds, spec.mirror))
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
            bodyhand_fileio::remove_stale_temporaries(d).map_err(io(d))?;
        }
    }
    bodyhand_fileio::claim_folder(
        out,
        SUITE_FINGERPRINT_FILE,
        &fingerprint,
        "it holds a suite built with another seed, size, robot, calibration pairs or curation configuration",
        "build into a new --out folder or empty this one",
    )
    .map_err(io(out))?;
    let synth = synthesize(job, &corpus, spec, synth_n, &regimes, progress)?;
    let pairs = PairSet::load(pairs_path)?;
    let cal = calibrate(&robot, &pairs, Mode::Triaxial, pairs_path)?;
    let cal_path = out.join("calibration.json");
    bodyhand_fileio::write_json_atomic(&cal_path, &cal).map_err(io(&cal_path))?;
    let source = MotionSource::default();
    let files = motion_files(job, &corpus, &synth, spec, &regimes, &source)?;
    // The labels a whole build reads from the corpus manifest, known before a shard's
    // part of it is written.
    let labels: HashMap<String, String> = synth.iter().map(|e| (e.name.clone(), e.regime.name().to_string())).collect();
    let retargeted = out.join("retarget");
    let retarget_manifest = match job {
        SuiteJob::Whole => retarget_files(&robot, &cal, &files, &labels, &source, &retargeted, &[], None, "retarget", progress)?,
        SuiteJob::Shard(s) => retarget_files(&robot, &cal, &files, &labels, &source, &retargeted, &[], Some(s), "retarget", progress)?,
        SuiteJob::Merge(n) => merge_manifests(&retargeted, n, &files)?,
    };
    let curated = out.join("curated");
    let curator = Curator::new(&robot, curate_cfg)?;
    let results = match job {
        SuiteJob::Whole => {
            let clips = bodyhand_curate::list_clips(&retargeted)?;
            progress.begin("curate", clips.len() as u64);
            let r = curate_corpus(&curator, &clips, &curated, || progress.step())?;
            progress.end();
            r
        }
        SuiteJob::Shard(s) => {
            progress.begin("curate", retarget_manifest.clips.len() as u64);
            let r = curate_shard(&curator, &retargeted, &curated, s, || progress.step())?;
            progress.end();
            let synthesized = synth.iter().filter(|e| s.owns_name(&e.name)).count();
            let curated = r.iter().filter(|c| c.output.is_some()).count();
            let record = out.join(shard_record_file(s));
            let v = json!({
                "shard": s.to_string(),
                "fingerprint": fingerprint,
                "synthesized": synthesized,
                "retargeted": retarget_manifest.clips.len(),
                "curated": curated,
            });
            bodyhand_fileio::write_json_atomic(&record, &v).map_err(io(&record))?;
            return Ok(Built::Shard { shard: s, record, synthesized, retargeted: retarget_manifest.clips.len(), curated });
        }
        SuiteJob::Merge(n) => merge_shards(&curator, &retargeted, &curated, n)?,
    };
    bodyhand_curate::write_decisions(&results, &curated)?;
    let (motions, shortfall) = select(out, &synth, &results, spec, &regimes);
    if !shortfall.is_empty() {
        progress.info(&format!("warning: curation left too few motions ({}); raise --spare", shortfall.join(", ")));
    }
    let manifest = SuiteManifest {
        name: out.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
        corpus_seed: Some(spec.seed),
        per_regime: spec.per_regime,
        motions,
    };
    let path = out.join("suite.json");
    bodyhand_fileio::write_json_atomic(&path, &manifest).map_err(io(&path))?;
    Ok(Built::Suite(manifest))
}
