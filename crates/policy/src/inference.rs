//! Deployment-time inference of an MLP policy stored as ONNX: the project's own
//! `policy.onnx` (`bodyhand_learn::export::export_actor`) and the MLP graphs other tools write
//! (PyTorch's exporter, onnx.helper scripts: BeyondMimic-style trackers). In: the model
//! bytes. Out: a compiled evaluator that maps one observation to one action vector in
//! plain Rust, with every intermediate value in one buffer allocated once
//! ([`ActorScratch`], one per thread), so the 50 Hz loop and evaluation workers call it
//! per tick without allocating.
//!
//! Supported, on the path from the observation input to the chosen output:
//! Gemm (transA = 0, any transB / alpha / beta, constant B and C), MatMul with a
//! constant right operand, Add / Sub / Mul / Div (either operand constant, broadcast over
//! the feature axis, or both computed), Relu, Elu (any alpha), Tanh, Sigmoid, Identity,
//! Concat on the feature axis, and Constant nodes holding float tensors. Values are
//! `[batch, features]` (the batch dimension may be symbolic, -1 or 1) or `[features]`.
//! Initializers may be float32 or float64 (converted), in `raw_data` or the typed fields.
//! The output is the graph output named `actions`, else the first one; nodes that it does
//! not depend on (extra outputs such as a motion library's reference states) are not
//! compiled, so their operators do not matter. Anything else is refused with one error
//! naming the node and operator. ONNX Runtime is the reference it is tested against
//! (python/tests/test_onnx.py).

use crate::onnx::{DimValue, ModelProto, NodeProto, TensorProto, ValueInfoProto};
use std::path::PathBuf;

/// Why an ONNX graph cannot be deployed: one line naming the node and the problem.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct OnnxError(pub String);

/// Why [`DeployedActor::load`] refused a file: the file and the problem, on one line.
#[derive(Debug, thiserror::Error)]
pub enum ActorLoadError {
    #[error("{}: cannot read: {error}", file.display())]
    Read { file: PathBuf, error: std::io::Error },
    #[error("{}: {problem}", file.display())]
    Invalid { file: PathBuf, problem: OnnxError },
}

type Result<T, E = OnnxError> = std::result::Result<T, E>;

macro_rules! invalid {
    ($($arg:tt)*) => { OnnxError(format!($($arg)*)) };
}
macro_rules! bail {
    ($($arg:tt)*) => { return Err(invalid!($($arg)*)) };
}
use prost::Message;
use std::collections::{HashMap, HashSet};
use std::path::Path;

const FLOAT: i32 = 1;
const DOUBLE: i32 = 11;
const EXTERNAL: i32 = 1;

#[derive(Clone, Copy, Debug)]
enum Unary {
    Relu,
    Elu(f32),
    Tanh,
    Sigmoid,
}

impl Unary {
    fn apply(self, x: f32) -> f32 {
        match self {
            Unary::Relu => x.max(0.0),
            Unary::Elu(alpha) => {
                if x > 0.0 {
                    x
                } else {
                    alpha * x.exp_m1()
                }
            }
            Unary::Tanh => x.tanh(),
            Unary::Sigmoid => 1.0 / (1.0 + (-x).exp()),
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Binary {
    Add,
    Sub,
    Mul,
    Div,
}

impl Binary {
    fn apply(self, a: f32, b: f32) -> f32 {
        match self {
            Binary::Add => a + b,
            Binary::Sub => a - b,
            Binary::Mul => a * b,
            Binary::Div => a / b,
        }
    }
}

/// An operand of an elementwise op: a computed value (offset and length in the scratch
/// buffer) or a constant. Length 1 broadcasts.
enum Operand {
    Slot { at: usize, len: usize },
    Const(Vec<f32>),
}

enum Op {
    /// y = x W + b, W row-major din x dout (transB, alpha and beta applied at load).
    Dense {
        x: usize,
        y: usize,
        w: Vec<f32>,
        b: Vec<f32>,
        din: usize,
        dout: usize,
    },
    Unary {
        f: Unary,
        x: usize,
        y: usize,
        len: usize,
    },
    Binary {
        f: Binary,
        a: Operand,
        b: Operand,
        y: usize,
        len: usize,
    },
    /// Feature-axis concatenation of computed values (offset, length) into y.
    Concat {
        parts: Vec<(usize, usize)>,
        y: usize,
    },
}

/// A named value while compiling: computed per forward call, or known at load time.
enum Value {
    Slot {
        at: usize,
        len: usize,
    },
    Const {
        dims: Vec<i64>,
        data: Vec<f32>,
    },
    /// A tensor the evaluator cannot use (why), reported only if a compiled node reads it.
    Unusable(String),
}

pub struct DeployedActor {
    ops: Vec<Op>,
    scratch_len: usize,
    output_at: usize,
    input_name: String,
    output_name: String,
    pub obs_dim: usize,
    pub action_dim: usize,
    /// The bodyhand exporter's metadata JSON (layouts, action names, scales), from the
    /// metadata_props key "bodyhand"; `Null` for models written by other tools.
    pub metadata: serde_json::Value,
    metadata_props: Vec<(String, String)>,
}

/// Per-thread buffers for [`DeployedActor::forward`].
pub struct ActorScratch {
    values: Vec<f32>,
}

/// Why a tensor's values cannot be read.
#[derive(Debug, thiserror::Error)]
enum TensorProblem {
    #[error("its data is stored in an external file")]
    External,
    #[error("{kind} raw_data of {bytes} bytes")]
    RawLength { kind: &'static str, bytes: usize },
    #[error("it holds data type {0}, not float32/float64")]
    DataType(i32),
    #[error("negative dimension in {0:?}")]
    NegativeDim(Vec<i64>),
    #[error("dims {dims:?} need {need} values, it has {has}")]
    Count { dims: Vec<i64>, need: i64, has: usize },
}

fn tensor_values(t: &TensorProto) -> std::result::Result<Vec<f32>, TensorProblem> {
    if t.data_location == EXTERNAL {
        return Err(TensorProblem::External);
    }
    let values: Vec<f32> = match t.data_type {
        FLOAT if !t.raw_data.is_empty() => {
            if !t.raw_data.len().is_multiple_of(4) {
                return Err(TensorProblem::RawLength { kind: "float32", bytes: t.raw_data.len() });
            }
            t.raw_data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
        }
        FLOAT => t.float_data.clone(),
        DOUBLE if !t.raw_data.is_empty() => {
            if !t.raw_data.len().is_multiple_of(8) {
                return Err(TensorProblem::RawLength { kind: "float64", bytes: t.raw_data.len() });
            }
            t.raw_data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap()) as f32).collect()
        }
        DOUBLE => t.double_data.iter().map(|&v| v as f32).collect(),
        other => return Err(TensorProblem::DataType(other)),
    };
    if t.dims.iter().any(|&d| d < 0) {
        return Err(TensorProblem::NegativeDim(t.dims.clone()));
    }
    let numel: i64 = t.dims.iter().product();
    if numel as usize != values.len() {
        return Err(TensorProblem::Count { dims: t.dims.clone(), need: numel, has: values.len() });
    }
    Ok(values)
}

/// How a node is named in errors: its name, else its position and first output.
fn node_label(k: usize, n: &NodeProto) -> String {
    let op = if n.domain.is_empty() || n.domain == "ai.onnx" { n.op_type.clone() } else { format!("{}.{}", n.domain, n.op_type) };
    if n.name.is_empty() {
        format!("node #{k} ({op}, output '{}')", n.output.first().map(String::as_str).unwrap_or(""))
    } else {
        format!("node '{}' ({op})", n.name)
    }
}

/// The feature width of a `[batch, features]` or `[features]` value; the batch dimension
/// may be symbolic, -1, unset or 1.
fn feature_width(vi: &ValueInfoProto) -> Result<Option<usize>> {
    let Some(tt) = vi.r#type.as_ref().and_then(|t| t.tensor_type.as_ref()) else { return Ok(None) };
    if tt.elem_type != 0 && tt.elem_type != FLOAT {
        bail!("'{}' has element type {}, not float32", vi.name, tt.elem_type);
    }
    let Some(shape) = tt.shape.as_ref() else { return Ok(None) };
    let fixed = |d: &crate::onnx::Dimension| match d.value {
        Some(DimValue::DimValue(n)) if n > 0 => Some(n as usize),
        _ => None,
    };
    match shape.dim.as_slice() {
        [f] => Ok(fixed(f)),
        [b, f] => {
            if matches!(fixed(b), Some(n) if n != 1) {
                bail!(
                    "'{}' has a fixed batch dimension {}; one observation per call needs a dynamic (or 1) batch",
                    vi.name,
                    fixed(b).unwrap()
                );
            }
            Ok(fixed(f))
        }
        dims => bail!("'{}' has rank {}; only [batch, features] or [features] values are supported", vi.name, dims.len()),
    }
}

/// A constant as a vector over the feature axis: a scalar, or a tensor whose dims are
/// all 1 except possibly the last (rank at most 2, so broadcasting keeps the value's rank).
fn feature_vector(dims: &[i64]) -> bool {
    dims.len() <= 2 && dims.iter().rev().skip(1).all(|&d| d == 1)
}

/// Length of an elementwise result: equal lengths, or one side of length 1.
fn broadcast_len(a: usize, b: usize) -> Option<usize> {
    (a == b || a == 1 || b == 1).then_some(a.max(b))
}

impl DeployedActor {
    pub fn load(path: &Path) -> Result<DeployedActor, ActorLoadError> {
        let bytes = std::fs::read(path).map_err(|error| ActorLoadError::Read { file: path.to_path_buf(), error })?;
        Self::from_bytes(&bytes).map_err(|problem| ActorLoadError::Invalid { file: path.to_path_buf(), problem })
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<DeployedActor> {
        let model = ModelProto::decode(bytes).map_err(|e| invalid!("not an ONNX model: {e}"))?;
        let graph = model.graph.ok_or_else(|| invalid!("ONNX model has no graph"))?;
        let metadata_props: Vec<(String, String)> = model.metadata_props.iter().map(|p| (p.key.clone(), p.value.clone())).collect();
        let metadata = metadata_props
            .iter()
            .find(|p| p.0 == "bodyhand")
            .and_then(|p| serde_json::from_str(&p.1).ok())
            .unwrap_or(serde_json::Value::Null);

        let mut values: HashMap<String, Value> = HashMap::new();
        for t in &graph.initializer {
            let v = match tensor_values(t) {
                Ok(data) => Value::Const { dims: t.dims.clone(), data },
                Err(why) => Value::Unusable(format!("initializer '{}': {why}", t.name)),
            };
            values.insert(t.name.clone(), v);
        }
        // Older exporters list initializers among the graph inputs too.
        let real_inputs: Vec<&ValueInfoProto> = graph.input.iter().filter(|vi| !values.contains_key(&vi.name)).collect();
        let input_vi = real_inputs
            .iter()
            .find(|vi| vi.name == "obs")
            .or_else(|| real_inputs.first())
            .copied()
            .ok_or_else(|| invalid!("graph has no input"))?;
        let output_vi = graph
            .output
            .iter()
            .find(|vi| vi.name == "actions")
            .or_else(|| graph.output.first())
            .ok_or_else(|| invalid!("graph has no output"))?;
        let obs_dim = feature_width(input_vi)?.ok_or_else(|| invalid!("input '{}' has no fixed feature dimension", input_vi.name))?;
        let declared_actions = feature_width(output_vi)?;
        let input_rank =
            input_vi.r#type.as_ref().and_then(|t| t.tensor_type.as_ref()).and_then(|t| t.shape.as_ref()).map(|s| s.dim.len()).unwrap_or(2)
                as i64;
        let other_inputs: HashSet<&str> = real_inputs.iter().filter(|vi| vi.name != input_vi.name).map(|vi| vi.name.as_str()).collect();

        // Only the nodes the chosen output depends on (nodes are topologically sorted).
        let mut needed: HashSet<&str> = HashSet::from([output_vi.name.as_str()]);
        let mut compile = vec![false; graph.node.len()];
        for (k, n) in graph.node.iter().enumerate().rev() {
            if n.output.iter().any(|o| needed.contains(o.as_str())) {
                compile[k] = true;
                needed.extend(n.input.iter().filter(|i| !i.is_empty()).map(String::as_str));
            }
        }

        values.insert(input_vi.name.clone(), Value::Slot { at: 0, len: obs_dim });
        let mut scratch_len = obs_dim;
        let mut ops = Vec::new();
        for (k, n) in graph.node.iter().enumerate().filter(|(k, _)| compile[*k]) {
            let label = node_label(k, n);
            let out_name = n.output.first().filter(|o| !o.is_empty()).ok_or_else(|| invalid!("{label} has no output"))?;
            let arg = |i: usize| -> Result<&Value> {
                let name = n.input.get(i).filter(|s| !s.is_empty()).ok_or_else(|| invalid!("{label} lacks input {i}"))?;
                match values.get(name) {
                    Some(Value::Unusable(why)) => bail!("{label} reads {why}"),
                    Some(v) => Ok(v),
                    None if other_inputs.contains(name.as_str()) => {
                        bail!("{label} reads graph input '{name}'; only one observation input ('{}') is supported", input_vi.name)
                    }
                    None => bail!("{label} reads '{name}', which no earlier node, initializer or graph input produces"),
                }
            };
            let attr_f = |name: &str, default: f32| n.attribute.iter().find(|a| a.name == name).map(|a| a.f).unwrap_or(default);
            let attr_i = |name: &str, default: i64| n.attribute.iter().find(|a| a.name == name).map(|a| a.i).unwrap_or(default);
            let only_attrs = |allowed: &[&str]| -> Result<()> {
                match n.attribute.iter().find(|a| !allowed.contains(&a.name.as_str())) {
                    Some(a) => bail!("{label}: attribute '{}' is not supported", a.name),
                    None => Ok(()),
                }
            };
            let mut alloc = |len: usize| {
                let at = scratch_len;
                scratch_len += len;
                at
            };
            if !(n.domain.is_empty() || n.domain == "ai.onnx") {
                bail!("{label}: operator domain '{}' is not supported by the deployment evaluator", n.domain);
            }
            let result: Value = match n.op_type.as_str() {
                "Gemm" | "MatMul" => {
                    let gemm = n.op_type == "Gemm";
                    if gemm {
                        only_attrs(&["alpha", "beta", "transA", "transB", "broadcast"])?;
                        if attr_i("transA", 0) != 0 {
                            bail!("{label}: transA = 1 is not supported (it would transpose the batch)");
                        }
                    } else {
                        only_attrs(&[])?;
                    }
                    let &Value::Slot { at: x, len } = arg(0)? else { bail!("{label}: the left operand must be computed from the observation and the right one constant") };
                    let Value::Const { dims, data } = arg(1)? else { bail!("{label}: the right operand (weight) must be a constant") };
                    if dims.len() != 2 {
                        bail!("{label}: weight has dims {dims:?}, expected a matrix");
                    }
                    let trans_b = gemm && attr_i("transB", 0) != 0;
                    let (din, dout) = if trans_b { (dims[1] as usize, dims[0] as usize) } else { (dims[0] as usize, dims[1] as usize) };
                    if din != len {
                        bail!("{label}: weight dims {dims:?}{} do not fit an input of {len} features", if trans_b { " (transB)" } else { "" });
                    }
                    let alpha = if gemm { attr_f("alpha", 1.0) } else { 1.0 };
                    let mut w = vec![0.0f32; din * dout];
                    for i in 0..din {
                        for j in 0..dout {
                            w[i * dout + j] = alpha * if trans_b { data[j * din + i] } else { data[i * dout + j] };
                        }
                    }
                    let mut b = vec![0.0f32; dout];
                    if gemm && n.input.get(2).is_some_and(|s| !s.is_empty()) {
                        let Value::Const { dims: cd, data: c } = arg(2)? else { bail!("{label}: the bias C must be a constant") };
                        if !feature_vector(cd) || !(c.len() == 1 || c.len() == dout) {
                            bail!("{label}: bias dims {cd:?} do not broadcast to {dout} outputs");
                        }
                        let beta = attr_f("beta", 1.0);
                        for (j, bj) in b.iter_mut().enumerate() {
                            *bj = beta * c[if c.len() == 1 { 0 } else { j }];
                        }
                    }
                    let y = alloc(dout);
                    ops.push(Op::Dense { x, y, w, b, din, dout });
                    Value::Slot { at: y, len: dout }
                }
                "Add" | "Sub" | "Mul" | "Div" => {
                    only_attrs(&[])?;
                    let f = match n.op_type.as_str() {
                        "Add" => Binary::Add,
                        "Sub" => Binary::Sub,
                        "Mul" => Binary::Mul,
                        _ => Binary::Div,
                    };
                    let (a, b) = (arg(0)?, arg(1)?);
                    match (a, b) {
                        (Value::Const { dims: da, data: xa }, Value::Const { dims: db, data: xb }) => {
                            let same = xa.len() == xb.len() && (da == db || feature_vector(da) && feature_vector(db));
                            if !(same || xa.len() == 1 || xb.len() == 1) {
                                bail!("{label}: constant dims {da:?} and {db:?} do not broadcast");
                            }
                            let len = xa.len().max(xb.len());
                            let data = (0..len).map(|i| f.apply(xa[if xa.len() == 1 { 0 } else { i }], xb[if xb.len() == 1 { 0 } else { i }])).collect();
                            Value::Const { dims: if xa.len() >= xb.len() { da.clone() } else { db.clone() }, data }
                        }
                        _ => {
                            let operand = |v: &Value| -> Result<Operand> {
                                match v {
                                    &Value::Slot { at, len } => Ok(Operand::Slot { at, len }),
                                    Value::Const { dims, data } if feature_vector(dims) => Ok(Operand::Const(data.clone())),
                                    Value::Const { dims, .. } => bail!("{label}: constant dims {dims:?} do not broadcast over the feature axis"),
                                    Value::Unusable(why) => bail!("{label} reads {why}"),
                                }
                            };
                            let (oa, ob) = (operand(a)?, operand(b)?);
                            let width = |o: &Operand| match o {
                                Operand::Slot { len, .. } => *len,
                                Operand::Const(v) => v.len(),
                            };
                            let len = broadcast_len(width(&oa), width(&ob)).ok_or_else(|| invalid!("{label}: operands of {} and {} features do not broadcast", width(&oa), width(&ob)))?;
                            let y = alloc(len);
                            ops.push(Op::Binary { f, a: oa, b: ob, y, len });
                            Value::Slot { at: y, len }
                        }
                    }
                }
                "Relu" | "Elu" | "Tanh" | "Sigmoid" | "Identity" => {
                    let f = match n.op_type.as_str() {
                        "Relu" => Some(Unary::Relu),
                        "Elu" => Some(Unary::Elu(attr_f("alpha", 1.0))),
                        "Tanh" => Some(Unary::Tanh),
                        "Sigmoid" => Some(Unary::Sigmoid),
                        _ => None,
                    };
                    let allowed: &[&str] = if n.op_type == "Elu" { &["alpha"] } else { &[] };
                    only_attrs(allowed)?;
                    match (arg(0)?, f) {
                        (&Value::Slot { at, len }, None) => Value::Slot { at, len },
                        (Value::Const { dims, data }, None) => Value::Const { dims: dims.clone(), data: data.clone() },
                        (&Value::Slot { at: x, len }, Some(f)) => {
                            let y = alloc(len);
                            ops.push(Op::Unary { f, x, y, len });
                            Value::Slot { at: y, len }
                        }
                        (Value::Const { dims, data }, Some(f)) => Value::Const { dims: dims.clone(), data: data.iter().map(|&v| f.apply(v)).collect() },
                        (Value::Unusable(why), _) => bail!("{label} reads {why}"),
                    }
                }
                "Concat" => {
                    only_attrs(&["axis"])?;
                    let axis = n.attribute.iter().find(|a| a.name == "axis").map(|a| a.i).ok_or_else(|| invalid!("{label}: no axis attribute"))?;
                    if axis != -1 && axis != input_rank - 1 {
                        bail!("{label}: axis {axis} is not the feature axis");
                    }
                    let mut parts = Vec::new();
                    for i in 0..n.input.len() {
                        match arg(i)? {
                            &Value::Slot { at, len } => parts.push((at, len)),
                            _ => bail!("{label}: input {i} is a constant; only computed values can be concatenated"),
                        }
                    }
                    let len = parts.iter().map(|p| p.1).sum();
                    let y = alloc(len);
                    ops.push(Op::Concat { parts, y });
                    Value::Slot { at: y, len }
                }
                "Constant" => {
                    let a = n.attribute.first().filter(|_| n.attribute.len() == 1).ok_or_else(|| invalid!("{label}: expected exactly one value attribute"))?;
                    match a.name.as_str() {
                        "value" => {
                            let t = a.t.as_ref().ok_or_else(|| invalid!("{label}: 'value' holds no tensor"))?;
                            match tensor_values(t) {
                                Ok(data) => Value::Const { dims: t.dims.clone(), data },
                                Err(why) => Value::Unusable(format!("Constant {label}: {why}")),
                            }
                        }
                        "value_float" => Value::Const { dims: vec![], data: vec![a.f] },
                        "value_floats" => Value::Const { dims: vec![a.floats.len() as i64], data: a.floats.clone() },
                        other => Value::Unusable(format!("Constant {label}: attribute '{other}' is not a float tensor")),
                    }
                }
                other => bail!("{label}: operator {other} is not supported by the deployment evaluator (it runs Gemm, MatMul, Add, Sub, Mul, Div, Relu, Elu, Tanh, Sigmoid, Identity, Concat, Constant)"),
            };
            values.insert(out_name.clone(), result);
        }

        let (output_at, action_dim) = match values.get(&output_vi.name) {
            Some(&Value::Slot { at, len }) => (at, len),
            Some(_) => bail!("graph output '{}' does not depend on the observation '{}'", output_vi.name, input_vi.name),
            None => bail!("graph output '{}' is never produced", output_vi.name),
        };
        if let Some(declared) = declared_actions.filter(|&d| d != action_dim) {
            bail!("graph output '{}' has {action_dim} values, declared {declared}", output_vi.name);
        }
        Ok(DeployedActor {
            ops,
            scratch_len,
            output_at,
            input_name: input_vi.name.clone(),
            output_name: output_vi.name.clone(),
            obs_dim,
            action_dim,
            metadata,
            metadata_props,
        })
    }

    /// Every metadata_props entry (key, value), in file order.
    pub fn metadata_props(&self) -> &[(String, String)] {
        &self.metadata_props
    }

    /// Name of the graph input the observation is fed to.
    pub fn input_name(&self) -> &str {
        &self.input_name
    }

    /// Name of the graph output the actions are read from.
    pub fn output_name(&self) -> &str {
        &self.output_name
    }

    pub fn scratch(&self) -> ActorScratch {
        ActorScratch { values: vec![0.0; self.scratch_len] }
    }

    /// Deterministic actions for one raw observation (normalization is inside the graph).
    pub fn forward(&self, obs: &[f32], scratch: &mut ActorScratch, out: &mut [f32]) {
        let v = &mut scratch.values;
        v[..self.obs_dim].copy_from_slice(&obs[..self.obs_dim]);
        for op in &self.ops {
            match op {
                Op::Dense { x, y, w, b, din, dout } => {
                    // Every value's inputs were allocated before it, so they lie below y.
                    let (read, write) = v.split_at_mut(*y);
                    let (src, dst) = (&read[*x..*x + *din], &mut write[..*dout]);
                    dst.copy_from_slice(b);
                    for (i, &xi) in src.iter().enumerate() {
                        if xi != 0.0 {
                            let row = &w[i * dout..(i + 1) * dout];
                            for (d, wij) in dst.iter_mut().zip(row) {
                                *d += xi * wij;
                            }
                        }
                    }
                }
                Op::Unary { f, x, y, len } => {
                    let (read, write) = v.split_at_mut(*y);
                    for (d, s) in write[..*len].iter_mut().zip(&read[*x..*x + *len]) {
                        *d = f.apply(*s);
                    }
                }
                Op::Binary { f, a, b, y, len } => {
                    let (read, write) = v.split_at_mut(*y);
                    let (sa, sb) = (operand_values(a, read), operand_values(b, read));
                    let (step_a, step_b) = (usize::from(sa.len() != 1), usize::from(sb.len() != 1));
                    for (i, d) in write[..*len].iter_mut().enumerate() {
                        *d = f.apply(sa[i * step_a], sb[i * step_b]);
                    }
                }
                Op::Concat { parts, y } => {
                    let (read, write) = v.split_at_mut(*y);
                    let mut off = 0;
                    for &(at, len) in parts {
                        write[off..off + len].copy_from_slice(&read[at..at + len]);
                        off += len;
                    }
                }
            }
        }
        out[..self.action_dim].copy_from_slice(&v[self.output_at..self.output_at + self.action_dim]);
    }
}

fn operand_values<'a>(o: &'a Operand, computed: &'a [f32]) -> &'a [f32] {
    match o {
        Operand::Slot { at, len } => &computed[*at..*at + *len],
        Operand::Const(c) => c,
    }
}
