//! The `bodyhand._bodyhand` extension module: the pipeline crates behind numpy arrays.
//! Clips, robots, calibrations, body and hand retargeting, the training environments
//! (as flat batches the Python `bodyhand.envs` wraps as a Gymnasium vector env) and the
//! XR packet sender. Every failure is a `bodyhand.BodyhandError` whose message is the
//! line the CLI prints after `error: `.
//!
//! Arrays out are float64 (float32 for environment observations, as the policies use),
//! C-ordered copies; arrays in are anything `numpy.asarray` takes.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

// The motion-source rules (rig detection, shipped mappings, SMPL body models) are the
// library's, so `load_motion` reads a file exactly as `bodyhand ... --input` does.
use bodyhand_motion::source as inputs;

mod corpus;
mod policy;

use bodyhand_motion::canonical::{HandFrame, HumanClip};

create_exception!(_bodyhand, BodyhandError, PyException, "A bodyhand input or pipeline error (the CLI's one-line message).");

/// The CLI's error line: the error and its chain of causes joined by ": ".
pub(crate) fn err_line(e: &(dyn std::error::Error + 'static)) -> PyErr {
    BodyhandError::new_err(bodyhand_fileio::error_line(e))
}

pub(crate) fn to_py<T, E: std::error::Error + 'static>(r: Result<T, E>) -> PyResult<T> {
    r.map_err(|e| err_line(&e))
}

/// The error of a closure that runs several loaders (without the GIL): any of theirs,
/// or a message.
pub(crate) type AnyError = Box<dyn std::error::Error + Send + Sync>;

pub(crate) fn msg_err(m: impl Into<String>) -> PyErr {
    BodyhandError::new_err(m.into())
}

/// `numpy.ascontiguousarray(obj, dtype=float64)`.
fn f64_array<'py>(obj: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    let np = obj.py().import("numpy")?;
    let a = np.call_method1("ascontiguousarray", (obj, "float64"))?;
    Ok(a.cast_into::<PyArrayDyn<f64>>()?.readonly())
}

pub(crate) fn f32_array<'py>(obj: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, f32>> {
    let np = obj.py().import("numpy")?;
    let a = np.call_method1("ascontiguousarray", (obj, "float32"))?;
    Ok(a.cast_into::<PyArrayDyn<f32>>()?.readonly())
}

/// A flat vector as an array of `shape`.
pub(crate) fn shaped<'py, T: numpy::Element>(py: Python<'py>, data: Vec<T>, shape: &[usize]) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    data.into_pyarray(py).reshape(shape.to_vec())
}

fn rows<'py>(py: Python<'py>, rows: &[Vec<f64>], width: usize) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let flat: Vec<f64> = rows.iter().flat_map(|r| r.iter().copied()).collect();
    shaped(py, flat, &[rows.len(), width])
}

// ---------------------------------------------------------------------------------------
// Motion

/// A canonical human clip: 22 body joints (world positions, orientations w,x,y,z) and two
/// hands of 21 keypoints per frame, Z up, metres.
#[pyclass(name = "Clip", module = "bodyhand", frozen)]
pub struct PyClip {
    pub(crate) clip: Arc<HumanClip>,
}

#[pymethods]
impl PyClip {
    /// Reads a canonical clip file (.hclip / .clip.json) as written by `Clip.save`.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PyClip> {
        let clip = to_py(bodyhand_motion::clipfile::load_clip(&path))?;
        Ok(PyClip { clip: Arc::new(clip) })
    }

    /// Writes the clip as a canonical clip file (atomically).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        to_py(bodyhand_motion::clipfile::save_clip(&self.clip, &path))
    }

    #[getter]
    fn name(&self) -> &str {
        &self.clip.name
    }
    #[getter]
    fn fps(&self) -> f64 {
        self.clip.fps
    }
    #[getter]
    fn subject_height(&self) -> f64 {
        self.clip.subject_height
    }
    #[getter]
    fn source(&self) -> &str {
        &self.clip.source
    }
    #[getter]
    fn mapping(&self) -> &str {
        &self.clip.mapping
    }
    #[getter]
    fn regime(&self) -> Option<&str> {
        self.clip.regime.as_deref()
    }
    #[getter]
    fn mirror_of(&self) -> Option<&str> {
        self.clip.mirror_of.as_deref()
    }
    /// `{"no_fingers_in_source", "mirrored", "finger_mask"}`.
    #[getter]
    fn flags<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let d = pyo3::types::PyDict::new(py);
        let f = &self.clip.flags;
        d.set_item("no_fingers_in_source", f.no_fingers_in_source)?;
        d.set_item("mirrored", f.mirrored)?;
        d.set_item("finger_mask", f.finger_mask.to_vec())?;
        Ok(d)
    }
    fn __len__(&self) -> usize {
        self.clip.frames.len()
    }
    /// (T, 22, 3) body joint positions (m).
    #[getter]
    fn body_pos<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let v: Vec<f64> = self.clip.frames.iter().flat_map(|f| f.body_pos.iter().flatten().copied()).collect();
        shaped(py, v, &[self.clip.frames.len(), 22, 3])
    }
    /// (T, 22, 4) body joint orientations (w, x, y, z).
    #[getter]
    fn body_quat<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let v: Vec<f64> = self.clip.frames.iter().flat_map(|f| f.body_quat.iter().flatten().copied()).collect();
        shaped(py, v, &[self.clip.frames.len(), 22, 4])
    }
    /// (T, 2, 21, 3) hand keypoints, left hand first (MANO order).
    #[getter]
    fn hand_keypoints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let v: Vec<f64> =
            self.clip.frames.iter().flat_map(|f| f.hands.iter().flat_map(|h| h.keypoints.iter().flatten().copied())).collect();
        shaped(py, v, &[self.clip.frames.len(), 2, 21, 3])
    }
    /// (T, 2, 4) wrist orientations, left hand first.
    #[getter]
    fn wrist_quat<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let v: Vec<f64> = self.clip.frames.iter().flat_map(|f| f.hands.iter().flat_map(|h| h.wrist_quat)).collect();
        shaped(py, v, &[self.clip.frames.len(), 2, 4])
    }
    fn __repr__(&self) -> String {
        format!("Clip({:?}, {} frames at {} fps)", self.clip.name, self.clip.frames.len(), self.clip.fps)
    }
}

/// Reads a motion file the way the CLI's `--input` does: a canonical clip, a BVH (through
/// `mapping`, else the mapping built from its joint names and tree, else a shipped mapping
/// in `rigs`), or an SMPL-family .npz (with `body_model`).
#[pyfunction]
#[pyo3(signature = (path, mapping=None, *, rigs=None, body_model=None, unit=None, up=None, forward=None, subject_height=None))]
#[allow(clippy::too_many_arguments)]
fn load_motion(
    py: Python<'_>,
    path: PathBuf,
    mapping: Option<PathBuf>,
    rigs: Option<PathBuf>,
    body_model: Option<PathBuf>,
    unit: Option<String>,
    up: Option<String>,
    forward: Option<String>,
    subject_height: Option<f64>,
) -> PyResult<PyClip> {
    let mut source = inputs::MotionSource { mapping, body_model, unit, up, forward, subject_height, ..Default::default() };
    if let Some(r) = rigs {
        source.rigs = r;
    }
    let clip = py.detach(|| source.load(&path)).map_err(|e| err_line(&e))?;
    Ok(PyClip { clip: Arc::new(clip) })
}

// ---------------------------------------------------------------------------------------
// Robot and calibration

/// A robot: MJCF + profile TOML, validated.
#[pyclass(name = "Robot", module = "bodyhand", frozen)]
pub struct PyRobot {
    pub(crate) robot: Arc<bodyhand_robot::Robot>,
}

#[pymethods]
impl PyRobot {
    #[new]
    fn new(profile: PathBuf) -> PyResult<PyRobot> {
        Ok(PyRobot { robot: Arc::new(to_py(bodyhand_robot::Robot::load(&profile))?) })
    }
    #[getter]
    fn name(&self) -> &str {
        &self.robot.name
    }
    #[getter]
    fn profile_path(&self) -> PathBuf {
        self.robot.profile_path.clone()
    }
    #[getter]
    fn nq(&self) -> usize {
        self.robot.nq()
    }
    #[getter]
    fn nv(&self) -> usize {
        self.robot.nv()
    }
    #[getter]
    fn body_joint_names(&self) -> Vec<String> {
        self.robot.body_joints.iter().map(|j| j.name.clone()).collect()
    }
    #[getter]
    fn hand_joint_names(&self) -> Vec<String> {
        self.robot.hand_joints.iter().map(|j| j.name.clone()).collect()
    }
    /// The sides of the profile's hands, in profile order.
    #[getter]
    fn hands(&self) -> Vec<String> {
        self.robot.hands.iter().map(|h| h.side.clone()).collect()
    }
    #[getter]
    fn default_qpos<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.robot.default_qpos.clone().into_pyarray(py)
    }
    fn __repr__(&self) -> String {
        format!("Robot({:?}, nq={})", self.robot.name, self.robot.nq())
    }
}

/// A morphology calibration (what `bodyhand calibrate` writes as JSON).
#[pyclass(name = "Calibration", module = "bodyhand", frozen)]
pub struct PyCalibration {
    pub(crate) cal: Arc<bodyhand_calibrate::Calibration>,
}

#[pymethods]
impl PyCalibration {
    /// Reads a calibration JSON file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PyCalibration> {
        let text = std::fs::read_to_string(&path).map_err(|e| msg_err(format!("{}: cannot read: {e}", path.display())))?;
        let cal: bodyhand_calibrate::Calibration =
            serde_json::from_str(&text).map_err(|e| msg_err(format!("{}: not a calibration file: {e}", path.display())))?;
        Ok(PyCalibration { cal: Arc::new(cal) })
    }
    /// Writes the calibration JSON (atomically), byte for byte what the CLI writes.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        bodyhand_fileio::write_json_atomic(&path, &*self.cal).map_err(|e| msg_err(format!("writing {}: {e}", path.display())))
    }
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string_pretty(&*self.cal).map_err(|e| msg_err(e.to_string()))
    }
    #[getter]
    fn robot(&self) -> &str {
        &self.cal.robot
    }
}

fn parse_mode(mode: &str) -> PyResult<bodyhand_calibrate::Mode> {
    match mode {
        "triaxial" => Ok(bodyhand_calibrate::Mode::Triaxial),
        "scalar" => Ok(bodyhand_calibrate::Mode::Scalar),
        other => Err(msg_err(format!("calibration mode {other:?}: expected triaxial or scalar"))),
    }
}

/// Fits a calibration from a paired-pose file (`assets/calibration/ao29_pairs.json`).
#[pyfunction]
#[pyo3(signature = (robot, pairs, mode="triaxial"))]
fn calibrate(py: Python<'_>, robot: &PyRobot, pairs: PathBuf, mode: &str) -> PyResult<PyCalibration> {
    let mode = parse_mode(mode)?;
    let robot = robot.robot.clone();
    let cal = py.detach(|| -> Result<_, AnyError> {
        let set = bodyhand_calibrate::PairSet::load(&pairs)?;
        Ok(bodyhand_calibrate::calibrate(&robot, &set, mode, &pairs)?)
    });
    Ok(PyCalibration { cal: Arc::new(cal.map_err(|e| err_line(&*e))?) })
}

// ---------------------------------------------------------------------------------------
// Body retargeting

/// One retargeted clip: robot `qpos` per frame and the post-IK errors per effector.
#[pyclass(name = "RetargetResult", module = "bodyhand", frozen)]
pub struct PyRetargetResult {
    out: bodyhand_retarget::RetargetedClip,
}

#[pymethods]
impl PyRetargetResult {
    /// (T, nq) at the clip's rate.
    #[getter]
    fn qpos<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        rows(py, &self.out.qpos, self.out.meta.nq)
    }
    /// (T50, nq) resampled to 50 Hz.
    #[getter]
    fn qpos_50hz<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        rows(py, &self.out.qpos_50hz, self.out.meta.nq)
    }
    /// (T, E) position error (m) of each effector after IK.
    #[getter]
    fn pos_err<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        rows(py, &self.out.pos_err, self.out.meta.effectors.len())
    }
    /// (T, E) orientation error (rad) of each effector after IK.
    #[getter]
    fn ori_err<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        rows(py, &self.out.ori_err, self.out.meta.effectors.len())
    }
    #[getter]
    fn effectors(&self) -> Vec<String> {
        self.out.meta.effectors.clone()
    }
    #[getter]
    fn fps(&self) -> f64 {
        self.out.meta.fps
    }
    /// The run's metadata (what the .npz `meta` entry holds) as a JSON string.
    fn meta_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.out.meta).map_err(|e| msg_err(e.to_string()))
    }
    /// Writes the retargeted clip as the CLI's `retarget` does (`<clip>.npz`).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.out.save(&path).map_err(|e| msg_err(format!("writing {}: {e}", path.display())))
    }
    fn __len__(&self) -> usize {
        self.out.frames()
    }
}

/// Body IK retargeting for one robot and calibration (default IK settings, as the CLI).
#[pyclass(name = "Retargeter", module = "bodyhand", frozen)]
pub struct PyRetargeter {
    robot: Arc<bodyhand_robot::Robot>,
    cal: Arc<bodyhand_calibrate::Calibration>,
}

#[pymethods]
impl PyRetargeter {
    #[new]
    fn new(robot: &PyRobot, calibration: &PyCalibration) -> PyResult<PyRetargeter> {
        bodyhand_retarget::Retargeter::new(&robot.robot, &calibration.cal, bodyhand_retarget::IkConfig::default())
            .map_err(|e| err_line(&e))?;
        Ok(PyRetargeter { robot: robot.robot.clone(), cal: calibration.cal.clone() })
    }
    /// Retargets a whole clip (the GIL is released while it runs).
    fn retarget(&self, py: Python<'_>, clip: &PyClip) -> PyResult<PyRetargetResult> {
        let (robot, cal, clip) = (self.robot.clone(), self.cal.clone(), clip.clip.clone());
        let out = py.detach(move || -> Result<_, bodyhand_retarget::SetupError> {
            let r = bodyhand_retarget::Retargeter::new(&robot, &cal, bodyhand_retarget::IkConfig::default())?;
            let mut ik = r.solver();
            Ok(r.retarget(&mut ik, &clip))
        });
        Ok(PyRetargetResult { out: out.map_err(|e| err_line(&e))? })
    }
    #[getter]
    fn effectors(&self) -> PyResult<Vec<String>> {
        let r =
            bodyhand_retarget::Retargeter::new(&self.robot, &self.cal, bodyhand_retarget::IkConfig::default()).map_err(|e| err_line(&e))?;
        Ok(r.effector_names().to_vec())
    }
}

// ---------------------------------------------------------------------------------------
// Hand retargeting

/// The DexPilot retargeter of one robot hand, called per frame like dex-retargeting's
/// `SeqRetargeting.retarget`: 21 MANO-order keypoints (world or any frame; the palm frame
/// is measured from them) in, the hand's joint targets (profile order, rad) out. State
/// (warm start, pinch hysteresis, output filter) carries from call to call; `reset()`
/// starts a new sequence.
#[pyclass(name = "HandRetargeter", module = "bodyhand")]
pub struct PyHandRetargeter {
    r: bodyhand_hands::HandRetargeter,
    joint_names: Vec<String>,
    frame: HandFrame,
    last_held: Option<String>,
}

#[pymethods]
impl PyHandRetargeter {
    /// `side`: "left" or "right" (one of the profile's hands); `config`: a hands TOML
    /// (default: the profile's `[hands] config`, else hands.toml next to the profile).
    #[new]
    #[pyo3(signature = (robot, side="right", config=None))]
    fn new(robot: &PyRobot, side: &str, config: Option<PathBuf>) -> PyResult<PyHandRetargeter> {
        let rb = &robot.robot;
        let index = rb
            .hands
            .iter()
            .position(|h| h.side == side)
            .ok_or_else(|| msg_err(format!("{}: the profile has no {side} hand", rb.profile_path.display())))?;
        let cfg = to_py(bodyhand_hands::HandsConfig::for_robot(rb, config.as_deref()))?;
        let r = to_py(bodyhand_hands::HandRetargeter::new(rb, index, &cfg))?;
        let joint_names = rb.hands[index].joints.clone().map(|k| rb.hand_joints[k].name.clone()).collect();
        Ok(PyHandRetargeter {
            r,
            joint_names,
            frame: HandFrame { keypoints: [[0.0; 3]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] },
            last_held: None,
        })
    }

    /// One frame `(21, 3)` -> `(n,)`, or a sequence `(T, 21, 3)` -> `(T, n)`, frame by frame.
    fn retarget<'py>(&mut self, py: Python<'py>, keypoints: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let a = f64_array(keypoints)?;
        let shape = a.shape().to_vec();
        let data = a.as_slice().map_err(|e| msg_err(e.to_string()))?;
        let n = self.r.kinematics().ndof();
        match shape.as_slice() {
            [21, 3] => {
                self.step(data);
                shaped(py, self.r.output().to_vec(), &[n])
            }
            [t, 21, 3] => {
                let mut out = Vec::with_capacity(t * n);
                for f in data.chunks_exact(63) {
                    self.step(f);
                    out.extend_from_slice(self.r.output());
                }
                shaped(py, out, &[*t, n])
            }
            _ => Err(msg_err(format!("keypoints of shape {shape:?}: expected (21, 3) or (T, 21, 3)"))),
        }
    }

    /// Sets β from the subject's hand over a sequence `(T, 21, 3)` (median measured hand
    /// length, as `bodyhand hands` does over a clip; "subject" scaling mode only); returns β.
    fn calibrate_to_subject(&mut self, keypoints: &Bound<'_, PyAny>) -> PyResult<f64> {
        let a = f64_array(keypoints)?;
        let shape = a.shape().to_vec();
        if shape.len() != 3 || shape[1] != 21 || shape[2] != 3 {
            return Err(msg_err(format!("keypoints of shape {shape:?}: expected (T, 21, 3)")));
        }
        let data = a.as_slice().map_err(|e| msg_err(e.to_string()))?;
        let mut lengths: Vec<f64> = data.chunks_exact(63).filter_map(|f| bodyhand_hands::human_hand_length(&keypoints_of(f))).collect();
        if lengths.is_empty() {
            return Ok(self.r.beta());
        }
        lengths.sort_by(f64::total_cmp);
        Ok(self.r.calibrate_to_subject(lengths[lengths.len() / 2]))
    }

    fn reset(&mut self) {
        self.r.reset();
        self.last_held = None;
    }
    #[getter]
    fn beta(&self) -> f64 {
        self.r.beta()
    }
    #[getter]
    fn side(&self) -> String {
        self.r.side().to_string()
    }
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.joint_names.clone()
    }
    /// Why the last frame kept its previous targets (unusable keypoints), or None.
    #[getter]
    fn last_held(&self) -> Option<String> {
        self.last_held.clone()
    }
}

fn keypoints_of(f: &[f64]) -> [[f64; 3]; 21] {
    let mut k = [[0.0; 3]; 21];
    for (i, p) in k.iter_mut().enumerate() {
        p.copy_from_slice(&f[3 * i..3 * i + 3]);
    }
    k
}

impl PyHandRetargeter {
    fn step(&mut self, f: &[f64]) {
        self.frame.keypoints = keypoints_of(f);
        let report = self.r.step(&self.frame);
        self.last_held = report.held.map(|w| w.to_string());
    }
}

// ---------------------------------------------------------------------------------------
// Training environments

/// A batch of `num_envs` training environments of a task (`residual` or `tracker`) as
/// the Rust trainer steps them: flat float32 observations, self-resetting.
#[pyclass(name = "VecEnv", module = "bodyhand")]
pub struct PyVecEnv {
    env: Mutex<Box<dyn bodyhand_policy::Env>>,
    buffers: bodyhand_policy::StepBuffers,
    actions: Vec<f32>,
    spec: bodyhand_policy::EnvSpec,
}

#[pymethods]
impl PyVecEnv {
    /// `config`: a training TOML (its `[task]` table); `num_envs` and `corpus` override it.
    #[new]
    #[pyo3(signature = (config, num_envs=None, corpus=None))]
    fn new(py: Python<'_>, config: PathBuf, num_envs: Option<usize>, corpus: Option<PathBuf>) -> PyResult<PyVecEnv> {
        let env = py.detach(|| -> Result<Box<dyn bodyhand_policy::Env>, AnyError> {
            let mut cfg = bodyhand_policy::TrainConfig::load(&config)?;
            if let Some(n) = num_envs {
                cfg.task.num_envs = n;
            }
            if let Some(c) = corpus {
                cfg.task.params.insert("corpus".into(), toml::Value::String(c.display().to_string()));
            }
            Ok(bodyhand_tasks::make_env(&cfg.task)?)
        });
        let env = env.map_err(|e| err_line(&*e))?;
        let spec = env.spec().clone();
        Ok(PyVecEnv {
            buffers: bodyhand_policy::StepBuffers::new(&spec),
            actions: vec![0.0; spec.num_envs * spec.action_dim],
            spec,
            env: Mutex::new(env),
        })
    }

    /// Starts every environment from `seed`; returns (obs, critic_obs).
    #[pyo3(signature = (seed, random_episode_start=false))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
        random_episode_start: bool,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>)> {
        let env = self.env.get_mut().map_err(|_| msg_err("environment poisoned by an earlier panic"))?;
        let buffers = &mut self.buffers;
        py.detach(|| env.reset(seed, random_episode_start, buffers));
        self.observations(py)
    }

    /// Applies actions `(num_envs, action_dim)`; returns (obs, critic_obs, rewards, dones,
    /// timeouts). A finished environment's obs is already its next episode's first.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let a = f32_array(actions)?;
        let want = [self.spec.num_envs, self.spec.action_dim];
        if a.shape() != want {
            return Err(msg_err(format!("actions of shape {:?}: expected {want:?}", a.shape())));
        }
        self.actions.copy_from_slice(a.as_slice().map_err(|e| msg_err(e.to_string()))?);
        let env = self.env.get_mut().map_err(|_| msg_err("environment poisoned by an earlier panic"))?;
        let (buffers, actions) = (&mut self.buffers, &self.actions);
        py.detach(|| env.step(actions, buffers));
        let (obs, critic) = self.observations(py)?;
        let b = &self.buffers;
        Ok((obs, critic, b.rewards.clone().into_pyarray(py), b.dones.clone().into_pyarray(py), b.timeouts.clone().into_pyarray(py)))
    }

    /// The physics state, counters and RNG, to continue bit for bit later.
    fn save_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyBytes>> {
        let env = self.env.lock().map_err(|_| msg_err("environment poisoned by an earlier panic"))?;
        Ok(pyo3::types::PyBytes::new(py, &env.save_state()))
    }
    fn load_state(&mut self, state: &[u8]) -> PyResult<()> {
        let env = self.env.get_mut().map_err(|_| msg_err("environment poisoned by an earlier panic"))?;
        env.load_state(state).map_err(|e| err_line(&e))
    }

    #[getter]
    fn task(&self) -> &str {
        &self.spec.task
    }
    #[getter]
    fn num_envs(&self) -> usize {
        self.spec.num_envs
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.spec.obs_dim
    }
    #[getter]
    fn critic_obs_dim(&self) -> usize {
        self.spec.critic_obs_dim
    }
    #[getter]
    fn action_dim(&self) -> usize {
        self.spec.action_dim
    }
    #[getter]
    fn action_names(&self) -> Vec<String> {
        self.spec.action_names.clone()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.spec.dt
    }
    #[getter]
    fn max_episode_steps(&self) -> usize {
        self.spec.max_episode_steps
    }
    /// The environment spec (layouts, action scale and default) as JSON.
    fn spec_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.spec).map_err(|e| msg_err(e.to_string()))
    }
}

impl PyVecEnv {
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>)> {
        let n = self.spec.num_envs;
        let obs = self.buffers.obs.clone().into_pyarray(py).reshape([n, self.spec.obs_dim])?;
        let critic = self.buffers.critic_obs.clone().into_pyarray(py).reshape([n, self.spec.critic_obs_dim])?;
        Ok((obs, critic))
    }
}

// ---------------------------------------------------------------------------------------
// Teleop

/// Streams canonical frames to a live `bodyhand teleop live` runtime as XR packets over
/// UDP (one datagram per frame, signed when a link key is given), the way
/// `bodyhand teleop replay` does.
#[pyclass(name = "Sender", module = "bodyhand.teleop")]
pub struct PySender {
    socket: std::net::UdpSocket,
    to: std::net::SocketAddr,
    key: Option<bodyhand_teleop::LinkKey>,
    conv: bodyhand_teleop::CanonicalToXr,
    packet: bodyhand_teleop::XrPacket,
    frame: bodyhand_motion::canonical::HumanFrame,
    buf: Vec<u8>,
    started: std::time::Instant,
}

fn parse_mode_name(mode: &str) -> PyResult<bodyhand_teleop::OperatorMode> {
    use bodyhand_teleop::OperatorMode as M;
    [M::Disengaged, M::Engaged, M::EStop]
        .into_iter()
        .find(|m| m.name() == mode)
        .ok_or_else(|| msg_err(format!("operator mode {mode:?}: expected disengaged, engaged or estop")))
}

#[pymethods]
impl PySender {
    /// `address`: "host:port" of the runtime's XR input; `key`: the link key file
    /// (`teleop keygen`); `stream_id`: default the current time's stream id, as a fresh
    /// sender uses.
    #[new]
    #[pyo3(signature = (address, key=None, stream_id=None, mode="engaged"))]
    fn new(address: &str, key: Option<PathBuf>, stream_id: Option<u32>, mode: &str) -> PyResult<PySender> {
        use std::net::ToSocketAddrs;
        let to = address
            .to_socket_addrs()
            .ok()
            .and_then(|mut a| a.next())
            .ok_or_else(|| msg_err(format!("{address:?}: not a host:port address")))?;
        let bind = if to.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
        let socket = std::net::UdpSocket::bind(bind).map_err(|e| msg_err(format!("binding a UDP socket: {e}")))?;
        let key = match key {
            Some(p) => Some(bodyhand_teleop::LinkKey::load(&p).map_err(|e| msg_err(e.to_string()))?),
            None => None,
        };
        let packet = bodyhand_teleop::XrPacket {
            stream_id: stream_id.unwrap_or_else(bodyhand_teleop::auth::stream_id_now),
            mode: parse_mode_name(mode)?,
            ..Default::default()
        };
        let frame = bodyhand_motion::canonical::HumanFrame {
            body_pos: [[0.0; 3]; 22],
            body_quat: [[1.0, 0.0, 0.0, 0.0]; 22],
            hands: [HandFrame { keypoints: [[0.0; 3]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] }; 2],
        };
        Ok(PySender {
            socket,
            to,
            key,
            conv: bodyhand_teleop::CanonicalToXr::new(),
            packet,
            frame,
            buf: vec![0; bodyhand_teleop::protocol::MAX_PACKET_BYTES],
            started: std::time::Instant::now(),
        })
    }

    /// Sends one frame: body_pos (22, 3), body_quat (22, 4), hand_keypoints (2, 21, 3),
    /// wrist_quat (2, 4), canonical frame (Z up). `time` (s) defaults to the time since the
    /// sender was made. Returns the sequence number sent.
    #[pyo3(signature = (body_pos, body_quat, hand_keypoints, wrist_quat, time=None))]
    fn send(
        &mut self,
        body_pos: &Bound<'_, PyAny>,
        body_quat: &Bound<'_, PyAny>,
        hand_keypoints: &Bound<'_, PyAny>,
        wrist_quat: &Bound<'_, PyAny>,
        time: Option<f64>,
    ) -> PyResult<u32> {
        let parts: [(&Bound<'_, PyAny>, &[usize], &str); 4] = [
            (body_pos, &[22, 3], "body_pos"),
            (body_quat, &[22, 4], "body_quat"),
            (hand_keypoints, &[2, 21, 3], "hand_keypoints"),
            (wrist_quat, &[2, 4], "wrist_quat"),
        ];
        let mut arrays = Vec::with_capacity(4);
        for (obj, shape, name) in parts {
            let a = f64_array(obj)?;
            if a.shape() != shape {
                return Err(msg_err(format!("{name} of shape {:?}: expected {shape:?}", a.shape())));
            }
            arrays.push(a);
        }
        let s = |i: usize| arrays[i].as_slice().map_err(|e| msg_err(e.to_string()));
        let (bp, bq, hk, wq) = (s(0)?, s(1)?, s(2)?, s(3)?);
        for j in 0..22 {
            self.frame.body_pos[j].copy_from_slice(&bp[3 * j..3 * j + 3]);
            self.frame.body_quat[j].copy_from_slice(&bq[4 * j..4 * j + 4]);
        }
        for h in 0..2 {
            self.frame.hands[h].keypoints = keypoints_of(&hk[63 * h..63 * h + 63]);
            self.frame.hands[h].wrist_quat.copy_from_slice(&wq[4 * h..4 * h + 4]);
        }
        self.transmit(time)
    }

    /// Sends frame `index` of a clip.
    #[pyo3(signature = (clip, index, time=None))]
    fn send_clip_frame(&mut self, clip: &PyClip, index: usize, time: Option<f64>) -> PyResult<u32> {
        let f = clip
            .clip
            .frames
            .get(index)
            .ok_or_else(|| msg_err(format!("clip {:?} has {} frames, no frame {index}", clip.clip.name, clip.clip.frames.len())))?;
        self.frame = f.clone();
        self.transmit(time)
    }

    /// Sets the operator mode later packets carry ("disengaged", "engaged", "estop").
    fn set_mode(&mut self, mode: &str) -> PyResult<()> {
        self.packet.mode = parse_mode_name(mode)?;
        Ok(())
    }
    #[getter]
    fn stream_id(&self) -> u32 {
        self.packet.stream_id
    }
    /// The sequence number the next packet gets.
    #[getter]
    fn next_seq(&self) -> u32 {
        self.packet.seq
    }
}

impl PySender {
    fn transmit(&mut self, time: Option<f64>) -> PyResult<u32> {
        let seq = self.packet.seq;
        let t = time.unwrap_or_else(|| self.started.elapsed().as_secs_f64());
        self.conv.convert(&self.frame, seq, t, &mut self.packet);
        let n = bodyhand_teleop::protocol::encode_into(&self.packet, self.key.as_ref(), &mut self.buf);
        self.socket.send_to(&self.buf[..n], self.to).map_err(|e| msg_err(format!("sending to {}: {e}", self.to)))?;
        self.packet.seq = seq.wrapping_add(1);
        Ok(seq)
    }
}

/// Decodes an XR datagram as the runtime does and converts it back to a canonical frame:
/// a dict of seq, time, stream_id, mode, body_pos (22, 3), hand_keypoints (2, 21, 3)
/// (the receiver's view, for checking a sender).
#[pyfunction]
fn decode_packet<'py>(py: Python<'py>, datagram: &[u8]) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let p = bodyhand_teleop::decode(datagram).map_err(|e| msg_err(format!("XR packet: {e}")))?;
    let mut frame = bodyhand_motion::canonical::HumanFrame {
        body_pos: [[0.0; 3]; 22],
        body_quat: [[1.0, 0.0, 0.0, 0.0]; 22],
        hands: [HandFrame { keypoints: [[0.0; 3]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] }; 2],
    };
    bodyhand_teleop::XrToCanonical::new().convert(&p, &mut frame);
    let d = pyo3::types::PyDict::new(py);
    d.set_item("seq", p.seq)?;
    d.set_item("time", p.time)?;
    d.set_item("stream_id", p.stream_id)?;
    d.set_item("mode", p.mode.name())?;
    d.set_item("tagged", p.tagged())?;
    d.set_item("body_pos", shaped(py, frame.body_pos.iter().flatten().copied().collect(), &[22, 3])?)?;
    d.set_item(
        "hand_keypoints",
        shaped(py, frame.hands.iter().flat_map(|h| h.keypoints.iter().flatten().copied()).collect(), &[2, 21, 3])?,
    )?;
    Ok(d)
}

#[pymodule]
fn _bodyhand(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("BodyhandError", m.py().get_type::<BodyhandError>())?;
    m.add_class::<PyClip>()?;
    m.add_class::<PyRobot>()?;
    m.add_class::<PyCalibration>()?;
    m.add_class::<PyRetargeter>()?;
    m.add_class::<PyRetargetResult>()?;
    m.add_class::<PyHandRetargeter>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PySender>()?;
    m.add_function(wrap_pyfunction!(load_motion, m)?)?;
    m.add_function(wrap_pyfunction!(calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(decode_packet, m)?)?;
    corpus::register(m)?;
    policy::register(m)?;

    Ok(())
}
