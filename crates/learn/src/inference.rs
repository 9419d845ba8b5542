//! Deployment-time inference of an exported actor (`policy.onnx` as written by
//! [`crate::onnx::export_actor`]): the graph's Gemm / Elu / Concat nodes run in plain
//! Rust on one observation at a time, with every intermediate buffer allocated once
//! (one [`ActorScratch`] per thread), so the teleop loop and evaluation workers can call
//! it per tick without allocating. Other ONNX graphs are refused with a clear error
//! (tract is the general-purpose path).

use crate::onnx::ModelProto;
use anyhow::{anyhow, bail, Context, Result};
use prost::Message;
use std::collections::HashMap;
use std::path::Path;

enum Op {
    /// y = x W + b, W row-major in × out.
    Gemm { x: usize, y: usize, w: Vec<f32>, b: Vec<f32>, din: usize, dout: usize },
    Elu { x: usize, y: usize },
    Concat { xs: Vec<usize>, y: usize },
}

pub struct DeployedActor {
    ops: Vec<Op>,
    sizes: Vec<usize>,
    input: usize,
    output: usize,
    pub obs_dim: usize,
    pub action_dim: usize,
    /// The exporter's metadata JSON (layouts, action names, scales).
    pub metadata: serde_json::Value,
}

/// Per-thread buffers for [`DeployedActor::forward`].
pub struct ActorScratch {
    values: Vec<Vec<f32>>,
}

impl DeployedActor {
    pub fn load(path: &Path) -> Result<DeployedActor> {
        let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
        Self::from_bytes(&bytes).with_context(|| format!("{}", path.display()))
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<DeployedActor> {
        let model = ModelProto::decode(bytes).map_err(|e| anyhow!("not an ONNX model: {e}"))?;
        let graph = model.graph.ok_or_else(|| anyhow!("ONNX model has no graph"))?;
        let metadata = model.metadata_props.iter().find(|p| p.key == "bodyhand").and_then(|p| serde_json::from_str(&p.value).ok()).unwrap_or(serde_json::Value::Null);
        let mut inits: HashMap<String, (Vec<i64>, Vec<f32>)> = HashMap::new();
        for t in &graph.initializer {
            if t.data_type != 1 || t.raw_data.len() % 4 != 0 {
                bail!("initializer '{}' is not raw float32", t.name);
            }
            let v = t.raw_data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            inits.insert(t.name.clone(), (t.dims.clone(), v));
        }
        let dim_of = |vi: &crate::onnx::ValueInfoProto| -> Result<usize> {
            let shape = vi.r#type.as_ref().and_then(|t| t.tensor_type.as_ref()).and_then(|t| t.shape.as_ref()).ok_or_else(|| anyhow!("value '{}' has no shape", vi.name))?;
            match shape.dim.last().and_then(|d| d.value.as_ref()) {
                Some(crate::onnx::DimValue::DimValue(n)) if *n > 0 => Ok(*n as usize),
                _ => bail!("value '{}' has no fixed feature dimension", vi.name),
            }
        };
        let input_vi = graph.input.first().ok_or_else(|| anyhow!("graph has no input"))?;
        let output_vi = graph.output.first().ok_or_else(|| anyhow!("graph has no output"))?;
        let (obs_dim, action_dim) = (dim_of(input_vi)?, dim_of(output_vi)?);
        let mut index: HashMap<String, usize> = HashMap::new();
        let mut sizes = vec![obs_dim];
        index.insert(input_vi.name.clone(), 0);
        let mut ops = Vec::new();
        for n in &graph.node {
            let get = |name: &str, index: &HashMap<String, usize>| index.get(name).copied().ok_or_else(|| anyhow!("node '{}' reads unknown value '{name}'", n.name));
            let out_name = n.output.first().ok_or_else(|| anyhow!("node '{}' has no output", n.name))?;
            let (op, size) = match n.op_type.as_str() {
                "Gemm" => {
                    if n.input.len() != 3 || !n.attribute.is_empty() {
                        bail!("node '{}': only Gemm(x, W, b) without attributes is supported", n.name);
                    }
                    let x = get(&n.input[0], &index)?;
                    let (wd, w) = inits.get(&n.input[1]).cloned().ok_or_else(|| anyhow!("node '{}': weight '{}' is not an initializer", n.name, n.input[1]))?;
                    let (_, b) = inits.get(&n.input[2]).cloned().ok_or_else(|| anyhow!("node '{}': bias '{}' is not an initializer", n.name, n.input[2]))?;
                    if wd.len() != 2 || wd[0] as usize != sizes[x] || b.len() != wd[1] as usize {
                        bail!("node '{}': weight shape {wd:?} does not fit input {} / bias {}", n.name, sizes[x], b.len());
                    }
                    let (din, dout) = (wd[0] as usize, wd[1] as usize);
                    (Op::Gemm { x, y: 0, w, b, din, dout }, dout)
                }
                "Elu" => {
                    let alpha = n.attribute.iter().find(|a| a.name == "alpha").map(|a| a.f).unwrap_or(1.0);
                    if (alpha - 1.0).abs() > 1e-6 {
                        bail!("node '{}': Elu alpha {alpha} is not supported", n.name);
                    }
                    let x = get(&n.input[0], &index)?;
                    (Op::Elu { x, y: 0 }, sizes[x])
                }
                "Concat" => {
                    let xs = n.input.iter().map(|i| get(i, &index)).collect::<Result<Vec<_>>>()?;
                    let size = xs.iter().map(|&x| sizes[x]).sum();
                    (Op::Concat { xs, y: 0 }, size)
                }
                other => bail!("node '{}': operator {other} is not supported by the deployment evaluator", n.name),
            };
            let y = sizes.len();
            sizes.push(size);
            index.insert(out_name.clone(), y);
            ops.push(match op {
                Op::Gemm { x, w, b, din, dout, .. } => Op::Gemm { x, y, w, b, din, dout },
                Op::Elu { x, .. } => Op::Elu { x, y },
                Op::Concat { xs, .. } => Op::Concat { xs, y },
            });
        }
        let output = *index.get(&output_vi.name).ok_or_else(|| anyhow!("graph output '{}' is never produced", output_vi.name))?;
        if sizes[output] != action_dim {
            bail!("graph output has {} values, declared {action_dim}", sizes[output]);
        }
        Ok(DeployedActor { ops, sizes, input: 0, output, obs_dim, action_dim, metadata })
    }

    pub fn scratch(&self) -> ActorScratch {
        ActorScratch { values: self.sizes.iter().map(|&n| vec![0.0; n]).collect() }
    }

    /// Deterministic actions for one raw observation (normalization is inside the graph).
    pub fn forward(&self, obs: &[f32], scratch: &mut ActorScratch, out: &mut [f32]) {
        let v = &mut scratch.values;
        v[self.input].copy_from_slice(&obs[..self.obs_dim]);
        for op in &self.ops {
            match op {
                Op::Gemm { x, y, w, b, din, dout } => {
                    let (src, dst) = two(v, *x, *y);
                    dst.copy_from_slice(b);
                    for i in 0..*din {
                        let xi = src[i];
                        if xi != 0.0 {
                            let row = &w[i * dout..(i + 1) * dout];
                            for (d, wij) in dst.iter_mut().zip(row) {
                                *d += xi * wij;
                            }
                        }
                    }
                }
                Op::Elu { x, y } => {
                    let (src, dst) = two(v, *x, *y);
                    for (d, s) in dst.iter_mut().zip(src.iter()) {
                        *d = if *s > 0.0 { *s } else { s.exp_m1() };
                    }
                }
                Op::Concat { xs, y } => {
                    let mut off = 0;
                    for &x in xs {
                        let (src, dst) = two(v, x, *y);
                        dst[off..off + src.len()].copy_from_slice(src);
                        off += src.len();
                    }
                }
            }
        }
        out[..self.action_dim].copy_from_slice(&v[self.output]);
    }
}

/// Disjoint borrows of two buffers (`a` read, `b` written; a ≠ b by construction).
fn two(v: &mut [Vec<f32>], a: usize, b: usize) -> (&[f32], &mut [f32]) {
    debug_assert_ne!(a, b);
    if a < b {
        let (l, r) = v.split_at_mut(b);
        (&l[a], &mut r[0])
    } else {
        let (l, r) = v.split_at_mut(a);
        (&r[0], &mut l[b])
    }
}
