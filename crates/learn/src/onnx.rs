//! ONNX export of the deterministic actor, the way BeyondMimic and SONIC ship policies
//! for onnxruntime on the robot: input `obs` (raw, un-normalized, `batch x obs_dim`),
//! output `actions` (the Gaussian mean, `batch x action_dim`). The empirical
//! normalization is folded into the first layer, so the graph is Gemm/Elu only.
//! The protobuf messages are the subset of onnx.proto (field numbers as in the standard)
//! that such a graph needs, plus the fields other exporters use for MLP graphs
//! (`float_data`, Constant tensors, operator domains) so [`crate::inference`] can read them.

use crate::actor_critic::ActorCritic;
use crate::env::EnvSpec;
use crate::normalizer::Normalizer;
use prost::Message;

pub const OPSET: i64 = 17;
const IR_VERSION: i64 = 8;
const FLOAT: i32 = 1;
const ATTR_FLOAT: i32 = 1;
const ATTR_INT: i32 = 2;

#[derive(Clone, PartialEq, Message)]
pub struct ModelProto {
    #[prost(int64, tag = "1")]
    pub ir_version: i64,
    #[prost(string, tag = "2")]
    pub producer_name: String,
    #[prost(string, tag = "3")]
    pub producer_version: String,
    #[prost(string, tag = "6")]
    pub doc_string: String,
    #[prost(message, optional, tag = "7")]
    pub graph: Option<GraphProto>,
    #[prost(message, repeated, tag = "8")]
    pub opset_import: Vec<OperatorSetIdProto>,
    #[prost(message, repeated, tag = "14")]
    pub metadata_props: Vec<StringStringEntryProto>,
}

#[derive(Clone, PartialEq, Message)]
pub struct OperatorSetIdProto {
    #[prost(string, tag = "1")]
    pub domain: String,
    #[prost(int64, tag = "2")]
    pub version: i64,
}

#[derive(Clone, PartialEq, Message)]
pub struct StringStringEntryProto {
    #[prost(string, tag = "1")]
    pub key: String,
    #[prost(string, tag = "2")]
    pub value: String,
}

#[derive(Clone, PartialEq, Message)]
pub struct GraphProto {
    #[prost(message, repeated, tag = "1")]
    pub node: Vec<NodeProto>,
    #[prost(string, tag = "2")]
    pub name: String,
    #[prost(message, repeated, tag = "5")]
    pub initializer: Vec<TensorProto>,
    #[prost(message, repeated, tag = "11")]
    pub input: Vec<ValueInfoProto>,
    #[prost(message, repeated, tag = "12")]
    pub output: Vec<ValueInfoProto>,
}

#[derive(Clone, PartialEq, Message)]
pub struct NodeProto {
    #[prost(string, repeated, tag = "1")]
    pub input: Vec<String>,
    #[prost(string, repeated, tag = "2")]
    pub output: Vec<String>,
    #[prost(string, tag = "3")]
    pub name: String,
    #[prost(string, tag = "4")]
    pub op_type: String,
    #[prost(message, repeated, tag = "5")]
    pub attribute: Vec<AttributeProto>,
    /// Empty for the default (ai.onnx) operator set.
    #[prost(string, tag = "7")]
    pub domain: String,
}

#[derive(Clone, PartialEq, Message)]
pub struct AttributeProto {
    #[prost(string, tag = "1")]
    pub name: String,
    #[prost(float, tag = "2")]
    pub f: f32,
    #[prost(int64, tag = "3")]
    pub i: i64,
    #[prost(message, optional, tag = "5")]
    pub t: Option<TensorProto>,
    #[prost(float, repeated, tag = "7")]
    pub floats: Vec<f32>,
    #[prost(int64, repeated, tag = "8")]
    pub ints: Vec<i64>,
    #[prost(int32, tag = "20")]
    pub r#type: i32,
}

#[derive(Clone, PartialEq, Message)]
pub struct TensorProto {
    #[prost(int64, repeated, tag = "1")]
    pub dims: Vec<i64>,
    #[prost(int32, tag = "2")]
    pub data_type: i32,
    #[prost(float, repeated, tag = "4")]
    pub float_data: Vec<f32>,
    #[prost(string, tag = "8")]
    pub name: String,
    #[prost(bytes = "vec", tag = "9")]
    pub raw_data: Vec<u8>,
    #[prost(double, repeated, tag = "10")]
    pub double_data: Vec<f64>,
    /// 1 = EXTERNAL (the values live in another file).
    #[prost(int32, tag = "14")]
    pub data_location: i32,
}

#[derive(Clone, PartialEq, Message)]
pub struct ValueInfoProto {
    #[prost(string, tag = "1")]
    pub name: String,
    #[prost(message, optional, tag = "2")]
    pub r#type: Option<TypeProto>,
}

#[derive(Clone, PartialEq, Message)]
pub struct TypeProto {
    #[prost(message, optional, tag = "1")]
    pub tensor_type: Option<TensorTypeProto>,
}

#[derive(Clone, PartialEq, Message)]
pub struct TensorTypeProto {
    #[prost(int32, tag = "1")]
    pub elem_type: i32,
    #[prost(message, optional, tag = "2")]
    pub shape: Option<TensorShapeProto>,
}

#[derive(Clone, PartialEq, Message)]
pub struct TensorShapeProto {
    #[prost(message, repeated, tag = "1")]
    pub dim: Vec<Dimension>,
}

#[derive(Clone, PartialEq, Message)]
pub struct Dimension {
    #[prost(oneof = "DimValue", tags = "1, 2")]
    pub value: Option<DimValue>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
pub enum DimValue {
    #[prost(int64, tag = "1")]
    DimValue(i64),
    #[prost(string, tag = "2")]
    DimParam(String),
}

fn value_info(name: &str, width: usize) -> ValueInfoProto {
    let dim =
        vec![Dimension { value: Some(DimValue::DimParam("batch".into())) }, Dimension { value: Some(DimValue::DimValue(width as i64)) }];
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto { tensor_type: Some(TensorTypeProto { elem_type: FLOAT, shape: Some(TensorShapeProto { dim }) }) }),
    }
}

fn initializer(name: &str, dims: &[usize], values: &[f64]) -> TensorProto {
    let mut raw = Vec::with_capacity(values.len() * 4);
    for &v in values {
        raw.extend_from_slice(&(v as f32).to_le_bytes());
    }
    TensorProto { dims: dims.iter().map(|&d| d as i64).collect(), data_type: FLOAT, name: name.into(), raw_data: raw, ..Default::default() }
}

/// The actor's layers with the observation normalization folded into the first one:
/// W1' = diag(scale) W1, b1' = b1 - offset^T W1'. Each item: (in, out, W row-major in x out, b).
pub fn folded_layers(net: &ActorCritic, obs_norm: &Normalizer) -> Vec<(usize, usize, Vec<f64>, Vec<f64>)> {
    let mut layers = net.actor.weights();
    let (scale, offset) = obs_norm.affine();
    let (din, dout, w, b) = &mut layers[0];
    for i in 0..*din {
        for j in 0..*dout {
            w[i * *dout + j] *= scale[i];
        }
    }
    for j in 0..*dout {
        let shift: f64 = (0..*din).map(|i| offset[i] * w[i * *dout + j]).sum();
        b[j] -= shift;
    }
    layers
}

/// Appends Gemm (+ Elu between layers, and after the last with `elu_last`) nodes for a
/// layer chain reading `input`; returns the name of its output.
fn chain(
    prefix: &str,
    layers: &[(usize, usize, Vec<f64>, Vec<f64>)],
    input: &str,
    output: Option<&str>,
    elu_last: bool,
    nodes: &mut Vec<NodeProto>,
    inits: &mut Vec<TensorProto>,
) -> String {
    let mut x = input.to_string();
    let last = layers.len() - 1;
    for (k, (din, dout, w, b)) in layers.iter().enumerate() {
        let (wn, bn) = (format!("{prefix}.{k}.weight"), format!("{prefix}.{k}.bias"));
        inits.push(initializer(&wn, &[*din, *dout], w));
        inits.push(initializer(&bn, &[*dout], b));
        let y = match output {
            Some(o) if k == last && !elu_last => o.to_string(),
            _ => format!("{prefix}.{k}.linear"),
        };
        nodes.push(NodeProto {
            input: vec![x.clone(), wn, bn],
            output: vec![y.clone()],
            name: format!("{prefix}_gemm_{k}"),
            op_type: "Gemm".into(),
            ..Default::default()
        });
        x = y;
        if k != last || elu_last {
            let z = format!("{prefix}.{k}.elu");
            nodes.push(NodeProto {
                input: vec![x.clone()],
                output: vec![z.clone()],
                name: format!("{prefix}_elu_{k}"),
                op_type: "Elu".into(),
                attribute: vec![AttributeProto { name: "alpha".into(), f: 1.0, r#type: ATTR_FLOAT, ..Default::default() }],
                ..Default::default()
            });
            x = z;
        }
    }
    x
}

/// Serialized ONNX model of the deterministic actor (a single chain, or a trunk whose
/// heads are concatenated into `actions`).
pub fn export_actor(
    net: &ActorCritic,
    obs_norm: &Normalizer,
    spec: &EnvSpec,
    metadata_json: &str,
    extra_props: &[(String, String)],
) -> Vec<u8> {
    let layers = folded_layers(net, obs_norm);
    let mut nodes = Vec::new();
    let mut inits = Vec::new();
    if net.actor_heads.is_empty() {
        chain("actor", &layers, "obs", Some("actions"), false, &mut nodes, &mut inits);
    } else {
        let trunk = chain("trunk", &layers, "obs", None, true, &mut nodes, &mut inits);
        let outs: Vec<String> = net
            .actor_heads
            .iter()
            .enumerate()
            .map(|(h, head)| chain(&format!("head{h}"), &head.weights(), &trunk, None, false, &mut nodes, &mut inits))
            .collect();
        nodes.push(NodeProto {
            input: outs,
            output: vec!["actions".into()],
            name: "concat_heads".into(),
            op_type: "Concat".into(),
            attribute: vec![AttributeProto { name: "axis".into(), i: 1, r#type: ATTR_INT, ..Default::default() }],
            ..Default::default()
        });
    }
    let graph = GraphProto {
        node: nodes,
        name: format!("{}_actor", spec.task),
        initializer: inits,
        input: vec![value_info("obs", spec.obs_dim)],
        output: vec![value_info("actions", spec.action_dim)],
    };
    let model = ModelProto {
        ir_version: IR_VERSION,
        producer_name: "bodyhand-learn".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        doc_string: "Deterministic PPO actor; observation normalization folded into the first layer".into(),
        graph: Some(graph),
        opset_import: vec![OperatorSetIdProto { domain: String::new(), version: OPSET }],
        metadata_props: std::iter::once(StringStringEntryProto { key: "bodyhand".into(), value: metadata_json.into() })
            .chain(extra_props.iter().map(|(k, v)| StringStringEntryProto { key: k.clone(), value: v.clone() }))
            .collect(),
    };
    model.encode_to_vec()
}
