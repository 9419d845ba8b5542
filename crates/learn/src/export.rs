//! ONNX export of the deterministic actor, the way BeyondMimic and SONIC ship policies
//! for onnxruntime on the robot: input `obs` (raw, un-normalized, `batch x obs_dim`),
//! output `actions` (the Gaussian mean, `batch x action_dim`). The empirical
//! normalization is folded into the first layer, so the graph is Gemm/Elu only. The
//! messages are `bodyhand_policy::onnx`'s; `bodyhand_policy::inference` reads the file
//! back for deployment.

use crate::actor_critic::ActorCritic;
use crate::normalizer::Normalizer;
use bodyhand_policy::env::EnvSpec;
use bodyhand_policy::onnx::*;
use prost::Message;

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
