//! Corpus jobs from Python: one shard of a `retarget` or `curate` run in this process
//! (what a Ray task runs), and the merges of the shards. The same library calls as
//! `bodyhand retarget|curate --shard I/N` and `--merge-shards N`, so the folder they fill
//! is the one the command fills.

use crate::{err_line, msg_err, AnyError, PyCalibration, PyRobot};
use bodyhand_curate::{CurateConfig, Curator, Target};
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
    bodyhand_motion::source::motion_files(&input).map_err(|e| err_line(&e))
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
    let shard: Option<Shard> = shard.map(|s| s.parse()).transpose().map_err(|e| err_line(&e))?;
    let exports: Vec<Export> = exports.iter().map(|e| e.parse()).collect::<Result<_, _>>().map_err(|e| err_line(&e))?;
    let (robot, cal) = (robot.robot.clone(), calibration.cal.clone());
    let mut source = bodyhand_motion::source::MotionSource::default();
    if let Some(r) = rigs {
        source.rigs = r;
    }
    let m = py.detach(move || -> Result<Manifest, AnyError> {
        let files = bodyhand_motion::source::motion_files(&input)?;
        let input_dir = if input.is_dir() { input.clone() } else { input.parent().map(Path::to_path_buf).unwrap_or_default() };
        let labels = bodyhand_motion::source::corpus_labels(&input_dir);
        let retargeter = Retargeter::new(&robot, &cal, IkConfig::default())?;
        // The command's loader: a clip without a regime takes its corpus manifest's label.
        let load = |p: &Path| {
            let mut clip = source.load(p).map_err(|e| bodyhand_fileio::error_line(&e))?;
            if clip.regime.is_none() {
                let stem = p.file_name().and_then(|s| s.to_str()).unwrap_or("").split('.').next().unwrap_or("");
                clip.regime = labels.get(stem).cloned();
            }
            Ok::<_, String>(clip)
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
    let files = bodyhand_motion::source::motion_files(&input).map_err(|e| err_line(&e))?;
    let m = merge_manifests(&out, count, &files).map_err(|e| err_line(&e))?;
    summary(py, &m)
}

/// The curation thresholds `config` names (any subset of configs/curate.toml), or the
/// defaults, with the robot profile's self-collision settings, as `bodyhand curate` reads them.
fn curate_config(robot: &bodyhand_robot::Robot, config: Option<&Path>) -> PyResult<CurateConfig> {
    let cfg = match config {
        Some(p) => CurateConfig::load(p).map_err(|e| msg_err(e.to_string()))?,
        None => CurateConfig::default(),
    };
    Ok(cfg.for_robot(robot))
}

/// A JSON value as the Python object `json.loads` makes of it.
fn to_python<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (v.to_string(),))
}

/// Runs curation's per-clip stages over the clips of `input` (a retargeted folder) that
/// `shard` ("I/N") owns into `out`, resuming what an earlier run finished, and writes that
/// shard's record (`bodyhand curate --shard I/N`). Returns a summary dict (shard, clips,
/// resumed, curated).
#[pyfunction]
#[pyo3(signature = (robot, input, out, shard, config=None))]
fn curate_shard<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    input: PathBuf,
    out: PathBuf,
    shard: &str,
    config: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let shard: Shard = shard.parse().map_err(|e| err_line(&e))?;
    let robot = robot.robot.clone();
    let cfg = curate_config(&robot, config.as_deref())?;
    let results = py.detach(move || -> Result<Vec<bodyhand_curate::ClipResult>, bodyhand_curate::CurateError> {
        let curator = Curator::new(&robot, cfg)?;
        bodyhand_curate::shard::curate_shard(&curator, &input, &out, shard, || {})
    });
    let results = results.map_err(|e| err_line(&e))?;
    let d = PyDict::new(py);
    d.set_item("shard", shard.to_string())?;
    d.set_item("clips", results.len())?;
    d.set_item("resumed", results.iter().filter(|r| r.resumed).count())?;
    d.set_item("curated", results.iter().filter(|r| r.output.is_some()).count())?;
    Ok(d)
}

/// Joins the `count` curate shards in `out` and runs selection, decisions, plots and
/// `report.json` over them (`bodyhand curate --merge-shards N`): the folder one `curate`
/// run over `input` makes. Returns the report as a dict; refuses while a shard is
/// missing or ran with other settings.
#[pyfunction]
#[pyo3(signature = (robot, input, out, count, config=None, target_clips=None, target_hours=None))]
#[allow(clippy::too_many_arguments)]
fn merge_curate_shards<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    input: PathBuf,
    out: PathBuf,
    count: usize,
    config: Option<PathBuf>,
    target_clips: Option<usize>,
    target_hours: Option<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let target = match (target_clips, target_hours) {
        (Some(_), Some(_)) => return Err(msg_err("give target_clips or target_hours, not both")),
        (Some(n), None) => Some(Target::Clips(n)),
        (None, Some(h)) if h.is_finite() && h >= 0.0 => Some(Target::Hours(h)),
        (None, Some(h)) => return Err(msg_err(format!("target_hours must be a non-negative number, got {h}"))),
        (None, None) => None,
    };
    let robot = robot.robot.clone();
    let cfg = curate_config(&robot, config.as_deref())?;
    let report = py.detach(move || -> Result<serde_json::Value, bodyhand_curate::CurateError> {
        let curator = Curator::new(&robot, cfg)?;
        let mut results = bodyhand_curate::shard::merge_shards(&curator, &input, &out, count)?;
        bodyhand_curate::finish_corpus(&curator, &mut results, &input, &out, target)
    });
    to_python(py, &report.map_err(|e| err_line(&e))?)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(curate_shard, m)?)?;
    m.add_function(wrap_pyfunction!(merge_curate_shards, m)?)?;
    m.add_function(wrap_pyfunction!(motion_files, m)?)?;
    m.add_function(wrap_pyfunction!(retarget_shard, m)?)?;
    m.add_function(wrap_pyfunction!(merge_retarget_shards, m)?)?;
    Ok(())
}
