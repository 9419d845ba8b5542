//! Corpus retargeting: clips in parallel on all cores, resumable (finished clips are
//! skipped; every output is written atomically), with a manifest.

use crate::clip::RetargetedClip;
use crate::error::ParseError;
use crate::export::{export_beyondmimic, export_soma_csv};
use crate::pipeline::Retargeter;
use bodyhand_motion::canonical::HumanClip;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Export {
    Beyondmimic,
    SomaCsv,
}

impl std::str::FromStr for Export {
    type Err = ParseError;
    fn from_str(s: &str) -> Result<Self, ParseError> {
        match s {
            "beyondmimic" => Ok(Export::Beyondmimic),
            "soma-csv" => Ok(Export::SomaCsv),
            _ => Err(ParseError::Export(s.to_string())),
        }
    }
}

/// Why one clip of a batch failed; it goes into the manifest's `failed` as text.
#[derive(Debug, thiserror::Error)]
enum ClipFailure {
    /// The loader's own message (it names the file and the problem).
    #[error("{0}")]
    Load(String),
    #[error("{stem}: export failed: {source}")]
    Export { stem: String, source: std::io::Error },
    #[error("{}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
}

/// Frame-wise post-IK errors of one clip, grouped as in Table I (design.md §6.5).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ErrorSums {
    pub frames: usize,
    /// Σ over frames of root position error (m).
    pub root: f64,
    /// Σ over frames and wrist effectors.
    pub wrist: f64,
    pub wrist_count: usize,
    pub ankle: f64,
    pub ankle_count: usize,
    pub max_wrist: f64,
}

impl ErrorSums {
    pub fn of(clip: &RetargetedClip) -> ErrorSums {
        let names = &clip.meta.effectors;
        let mut s = ErrorSums { frames: clip.frames(), ..Default::default() };
        for pe in &clip.pos_err {
            for (k, n) in names.iter().enumerate() {
                if n == "root" {
                    s.root += pe[k];
                } else if n.contains("wrist") {
                    s.wrist += pe[k];
                    s.wrist_count += 1;
                    s.max_wrist = s.max_wrist.max(pe[k]);
                } else if n.contains("ankle") {
                    s.ankle += pe[k];
                    s.ankle_count += 1;
                }
            }
        }
        s
    }
    pub fn add(&mut self, o: &ErrorSums) {
        self.frames += o.frames;
        self.root += o.root;
        self.wrist += o.wrist;
        self.wrist_count += o.wrist_count;
        self.ankle += o.ankle;
        self.ankle_count += o.ankle_count;
        self.max_wrist = self.max_wrist.max(o.max_wrist);
    }
    pub fn root_mm(&self) -> f64 {
        1e3 * self.root / self.frames.max(1) as f64
    }
    pub fn wrist_mm(&self) -> f64 {
        1e3 * self.wrist / self.wrist_count.max(1) as f64
    }
    pub fn ankle_mm(&self) -> f64 {
        1e3 * self.ankle / self.ankle_count.max(1) as f64
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClipEntry {
    pub name: String,
    pub source: String,
    pub file: String,
    pub regime: Option<String>,
    pub mirror_of: Option<String>,
    pub frames: usize,
    pub fps: f64,
    pub duration_s: f64,
    pub root_mm: f64,
    pub wrist_mm: f64,
    pub ankle_mm: f64,
    pub mean_iterations: f64,
    /// Already present from an earlier run.
    pub resumed: bool,
    #[serde(skip)]
    pub errors: ErrorSums,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Manifest {
    pub robot: String,
    pub calibration_mode: bodyhand_calibrate::Mode,
    pub clips: Vec<ClipEntry>,
    pub failed: Vec<(String, String)>,
}

impl Manifest {
    pub fn totals(&self) -> ErrorSums {
        let mut t = ErrorSums::default();
        for c in &self.clips {
            t.add(&c.errors);
        }
        t
    }
}

pub(crate) fn out_name(input: &Path) -> String {
    let stem = input.file_name().and_then(|s| s.to_str()).unwrap_or("clip");
    let stem = stem.split('.').next().unwrap_or(stem);
    format!("{stem}.retarget.npz")
}

fn entry(clip: &RetargetedClip, file: &str, resumed: bool) -> ClipEntry {
    let errors = ErrorSums::of(clip);
    ClipEntry {
        name: clip.meta.name.clone(),
        source: clip.meta.source.clone(),
        file: file.to_string(),
        regime: clip.meta.regime.clone(),
        mirror_of: clip.meta.mirror_of.clone(),
        frames: clip.frames(),
        fps: clip.meta.fps,
        duration_s: clip.human.duration(),
        root_mm: errors.root_mm(),
        wrist_mm: errors.wrist_mm(),
        ankle_mm: errors.ankle_mm(),
        mean_iterations: clip.meta.mean_iterations,
        resumed,
        errors,
    }
}

/// The file a batch folder records its retargeter's fingerprint in.
pub const FINGERPRINT_FILE: &str = "retarget.fingerprint";

/// Retargets every input into `out_dir`, skipping clips an earlier run finished (and
/// making any of their exports that are missing).
/// `load` turns an input path into a canonical clip; `tick` is called per clip.
pub fn retarget_batch<L, E, T>(
    retargeter: &Retargeter,
    inputs: &[PathBuf],
    out_dir: &Path,
    exports: &[Export],
    load: L,
    tick: T,
) -> std::io::Result<Manifest>
where
    L: Fn(&Path) -> Result<HumanClip, E> + Sync,
    E: std::fmt::Display,
    T: Fn() + Sync,
{
    retarget_batch_shard(retargeter, inputs, out_dir, exports, None, load, tick)
}

/// [`retarget_batch`] over the inputs `shard` owns, writing that shard's manifest
/// ([`crate::shard`]); other shards may be writing into `out_dir` at the same time, so
/// stale temporaries are left to [`crate::shard::merge_manifests`].
pub fn retarget_batch_shard<L, E, T>(
    retargeter: &Retargeter,
    inputs: &[PathBuf],
    out_dir: &Path,
    exports: &[Export],
    shard: Option<crate::shard::Shard>,
    load: L,
    tick: T,
) -> std::io::Result<Manifest>
where
    L: Fn(&Path) -> Result<HumanClip, E> + Sync,
    E: std::fmt::Display,
    T: Fn() + Sync,
{
    std::fs::create_dir_all(out_dir)?;
    let owned;
    let (inputs, manifest_file) = match shard {
        Some(s) => {
            owned = s.select(inputs);
            (owned.as_slice(), s.manifest_file())
        }
        None => {
            // A run killed mid-write leaves temporaries; clips are written atomically, so a
            // clip is either whole (and resumed) or absent (and redone).
            bodyhand_fileio::remove_stale_temporaries(out_dir)?;
            (inputs, "manifest.json".to_string())
        }
    };
    bodyhand_fileio::claim_folder(
        out_dir,
        FINGERPRINT_FILE,
        &retargeter.fingerprint(),
        "its clips were retargeted with another robot, calibration or IK configuration",
        "retarget into a new --out folder or empty this one",
    )?;
    let results: Vec<Result<ClipEntry, (String, String)>> = inputs
        .par_iter()
        .map_init(
            || retargeter.solver(),
            |ik, input| {
                let file = out_name(input);
                let path = out_dir.join(&file);
                let src = input.display().to_string();
                let r = (|| {
                    let stem = file.trim_end_matches(".retarget.npz");
                    // Exports a killed run did not get to are made from the finished clip.
                    let write_exports = |clip: &RetargetedClip, only_missing: bool| -> Result<(), ClipFailure> {
                        for x in exports {
                            let target = match x {
                                Export::Beyondmimic => out_dir.join(format!("{stem}.motion.npz")),
                                Export::SomaCsv => out_dir.join(format!("{stem}.csv")),
                            };
                            if only_missing && target.is_file() {
                                continue;
                            }
                            match x {
                                Export::Beyondmimic => export_beyondmimic(retargeter.robot, clip, &target),
                                Export::SomaCsv => export_soma_csv(retargeter.robot, clip, &target),
                            }
                            .map_err(|source| ClipFailure::Export { stem: stem.to_string(), source })?;
                        }
                        Ok(())
                    };
                    if path.exists() {
                        if let Ok(done) = RetargetedClip::load(&path) {
                            write_exports(&done, true)?;
                            return Ok(entry(&done, &file, true));
                        }
                    }
                    let human = load(input).map_err(|e| ClipFailure::Load(e.to_string()))?;
                    let clip = retargeter.retarget(ik, &human);
                    clip.save(&path).map_err(|source| ClipFailure::Write { path: path.clone(), source })?;
                    write_exports(&clip, false)?;
                    Ok(entry(&clip, &file, false))
                })();
                tick();
                r.map_err(|e: ClipFailure| (src, e.to_string()))
            },
        )
        .collect();
    let mut clips = Vec::new();
    let mut failed = Vec::new();
    for r in results {
        match r {
            Ok(c) => clips.push(c),
            Err(f) => failed.push(f),
        }
    }
    let manifest = Manifest { robot: retargeter.robot.name.clone(), calibration_mode: retargeter.calibration.mode, clips, failed };
    bodyhand_fileio::write_json_atomic(&out_dir.join(&manifest_file), &manifest)?;
    Ok(manifest)
}
