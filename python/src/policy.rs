//! `bodyhand.Policy`: an ONNX actor (a bodyhand `policy.onnx`, or an MLP graph another tool
//! wrote, such as a BeyondMimic-style tracker export) run by the same deployment evaluator
//! the 50 Hz loop and `eval` use. In: the model file or bytes and float32 observations,
//! one `(obs_dim,)` or a batch `(N, obs_dim)`. Out: float32 actions of the same leading
//! shape, and the model's metadata.

use crate::{f32_array, msg_err, shaped, to_py};
use bodyhand_policy::inference::DeployedActor;
use numpy::{PyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

#[pyclass(name = "Policy", module = "bodyhand", frozen)]
pub struct PyPolicy {
    actor: DeployedActor,
}

#[pymethods]
impl PyPolicy {
    /// Loads an `.onnx` file; an unsupported graph is a `BodyhandError` naming the node.
    #[new]
    fn new(path: PathBuf) -> PyResult<PyPolicy> {
        Ok(PyPolicy { actor: to_py(DeployedActor::load(&path))? })
    }

    /// The same from the serialized model.
    #[staticmethod]
    fn from_bytes(model: &[u8]) -> PyResult<PyPolicy> {
        Ok(PyPolicy { actor: to_py(DeployedActor::from_bytes(model))? })
    }

    /// Deterministic actions: `(obs_dim,)` -> `(action_dim,)`, `(N, obs_dim)` -> `(N, action_dim)`.
    fn act<'py>(&self, py: Python<'py>, obs: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let a = f32_array(obs)?;
        let shape = a.shape().to_vec();
        let (od, ad) = (self.actor.obs_dim, self.actor.action_dim);
        let (rows, out_shape) = match shape.as_slice() {
            [d] if *d == od => (1, vec![ad]),
            [n, d] if *d == od => (*n, vec![*n, ad]),
            _ => return Err(msg_err(format!("observations of shape {shape:?}: expected ({od},) or (N, {od})"))),
        };
        let data = a.as_slice().map_err(|e| msg_err(e.to_string()))?;
        let mut scratch = self.actor.scratch();
        let mut out = vec![0.0f32; rows * ad];
        for (row, act) in data.chunks_exact(od).zip(out.chunks_exact_mut(ad)) {
            self.actor.forward(row, &mut scratch, act);
        }
        shaped(py, out, &out_shape)
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.actor.obs_dim
    }
    #[getter]
    fn action_dim(&self) -> usize {
        self.actor.action_dim
    }
    #[getter]
    fn input_name(&self) -> String {
        self.actor.input_name().to_string()
    }
    #[getter]
    fn output_name(&self) -> String {
        self.actor.output_name().to_string()
    }
    /// The model's `metadata_props` as a dict (file order).
    #[getter]
    fn metadata_props<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in self.actor.metadata_props() {
            d.set_item(k, v)?;
        }
        Ok(d)
    }
    /// The bodyhand exporter's metadata (JSON text), or None for other tools' models.
    #[getter]
    fn metadata(&self) -> Option<String> {
        (!self.actor.metadata.is_null()).then(|| self.actor.metadata.to_string())
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPolicy>()
}
