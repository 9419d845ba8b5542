//! Body IK over a list of motion files, every core busy: each file read by the motion
//! source rules, labelled with its regime, retargeted into `out` (resumable, see
//! `bodyhand_retarget::retarget_batch_shard`).

use crate::progress::Progress;
use bodyhand_calibrate::Calibration;
use bodyhand_motion::source::MotionSource;
use bodyhand_retarget::shard::Shard;
use bodyhand_retarget::{retarget_batch_shard, Export, IkConfig, Manifest, Retargeter, SetupError};
use bodyhand_robot::Robot;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Why a batch could not run.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    #[error(transparent)]
    Setup(#[from] SetupError),
    #[error("writing into {}", dir.display())]
    Write { dir: PathBuf, source: std::io::Error },
}

/// Retargets `files` (the ones `shard` owns, or all) with `cal` into `out`. A clip whose
/// file carries no regime gets the one `labels` gives its file stem. Clips that fail are
/// listed in the manifest's `failed` and reported through `progress`.
#[allow(clippy::too_many_arguments)]
pub fn retarget_files(
    robot: &Robot,
    cal: &Calibration,
    files: &[PathBuf],
    labels: &HashMap<String, String>,
    source: &MotionSource,
    out: &Path,
    exports: &[Export],
    shard: Option<Shard>,
    what: &str,
    progress: &dyn Progress,
) -> Result<Manifest, BatchError> {
    let retargeter = Retargeter::new(robot, cal, IkConfig::default())?;
    let count = shard.map(|s| s.select(files).len()).unwrap_or(files.len());
    progress.begin(what, count as u64);
    let manifest = retarget_batch_shard(
        &retargeter,
        files,
        out,
        exports,
        shard,
        |p| {
            let mut clip = source.load(p).map_err(|e| bodyhand_fileio::error_line(&e))?;
            if clip.regime.is_none() {
                let stem = p.file_name().and_then(|s| s.to_str()).unwrap_or("").split('.').next().unwrap_or("");
                clip.regime = labels.get(stem).cloned();
            }
            Ok::<_, String>(clip)
        },
        || progress.step(),
    )
    .map_err(|source| BatchError::Write { dir: out.to_path_buf(), source })?;
    progress.end();
    for (src, e) in &manifest.failed {
        progress.info(&format!("failed: {src}: {e}"));
    }
    Ok(manifest)
}
