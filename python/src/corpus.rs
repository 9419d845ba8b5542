//! Corpus jobs from Python: one shard of a `retarget` run in this process (what a Ray
//! task runs), and the merge of the shards' manifests. The same library calls as
//! `bodyhand retarget --shard I/N` and `--merge-shards N`, so the folder they fill is the
//! one the command fills.

use crate::{err_line, msg_err, AnyError, PyCalibration, PyRobot};
use bodyhand_retarget::shard::{merge_manifests, Shard};
use bodyhand_retarget::{retarget_batch_shard, Export, IkConfig, Manifest, Retargeter};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};

fn summary<'py>(py: Python<'py>, m: &Manifest) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("clips", m.clips.len())?;
    d.set_item("resumed", m.clips.iter().filter(|c| c.resumed).count())?;
    d.set_item("frames", m.clips.iter().map(|c| c.frames).sum::<usize>())?;
    let failed: Vec<(String, String)> = m.failed.clone();
    d.set_item("failed", failed)?;
    d.set_item("files", m.clips.iter().map(|c| c.file.clone()).collect::<Vec<_>>())?;
    Ok(d)
}

/// The motion files `input` names (the file, or a folder's motion files sorted), as the
/// command lists them.
#[pyfunction]
fn motion_files(input: PathBuf) -> PyResult<Vec<PathBuf>> {
    crate::inputs::motion_files(&input).map_err(|e| err_line(&e))
}

/// Retargets the inputs of `input` that `shard` ("I/N", or None for all) owns into `out`,
/// resuming what an earlier run finished; writes that shard's manifest. Returns a summary
/// dict (clips, resumed, frames, failed, files).
#[pyfunction]
#[pyo3(signature = (robot, calibration, input, out, shard=None, exports=vec![], rigs=None))]
#[allow(clippy::too_many_arguments)]
fn retarget_shard<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    calibration: &PyCalibration,
    input: PathBuf,
    out: PathBuf,
    shard: Option<&str>,
    exports: Vec<String>,
    rigs: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let shard: Option<Shard> = shard.map(|s| s.parse()).transpose().map_err(msg_err)?;
    let exports: Vec<Export> = exports.iter().map(|e| e.parse()).collect::<Result<_, _>>().map_err(msg_err)?;
    let (robot, cal) = (robot.robot.clone(), calibration.cal.clone());
    let mut source = crate::inputs::MotionSource::default();
    if let Some(r) = rigs {
        source.rigs = r;
    }
    let m = py.detach(move || -> Result<Manifest, AnyError> {
        let files = crate::inputs::motion_files(&input)?;
        let input_dir = if input.is_dir() { input.clone() } else { input.parent().map(Path::to_path_buf).unwrap_or_default() };
        let labels = crate::inputs::corpus_labels(&input_dir);
        let retargeter = Retargeter::new(&robot, &cal, IkConfig::default())?;
        // The command's loader: a clip without a regime takes its corpus manifest's label.
        let load = |p: &Path| {
            let mut clip = source.load(p).map_err(|e| crate::inputs::error_line(&e))?;
            if clip.regime.is_none() {
                let stem = p.file_name().and_then(|s| s.to_str()).unwrap_or("").split('.').next().unwrap_or("");
                clip.regime = labels.get(stem).cloned();
            }
            Ok(clip)
        };
        let m = retarget_batch_shard(&retargeter, &files, &out, &exports, shard, load, || {});
        m.map_err(|e| format!("writing into {}: {e}", out.display()).into())
    });
    summary(py, &m.map_err(|e| err_line(&*e))?)
}

/// Joins the `count` shard manifests in `out` into `manifest.json` (entries in the order
/// of `input`'s files); refuses while a shard's manifest is missing.
#[pyfunction]
fn merge_retarget_shards<'py>(py: Python<'py>, input: PathBuf, out: PathBuf, count: usize) -> PyResult<Bound<'py, PyDict>> {
    let files = crate::inputs::motion_files(&input).map_err(|e| err_line(&e))?;
    let m = merge_manifests(&out, count, &files).map_err(msg_err)?;
    summary(py, &m)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(motion_files, m)?)?;
    m.add_function(wrap_pyfunction!(retarget_shard, m)?)?;
    m.add_function(wrap_pyfunction!(merge_retarget_shards, m)?)?;
    Ok(())
}
