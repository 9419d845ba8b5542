//! Helpers shared by the inference tests: small ONNX graphs built from the prost types
//! in `bodyhand_policy::onnx`, and the evaluator run row by row. (ONNX Runtime, the
//! reference implementation, checks the evaluator from Python: python/tests/test_onnx.py.)
#![allow(dead_code)]

use bodyhand_policy::onnx::*;

pub enum Dim {
    Param(&'static str),
    Value(i64),
}

pub fn value_info(name: &str, dims: &[Dim]) -> ValueInfoProto {
    let dim = dims
        .iter()
        .map(|d| Dimension {
            value: Some(match d {
                Dim::Param(p) => DimValue::DimParam((*p).into()),
                Dim::Value(v) => DimValue::DimValue(*v),
            }),
        })
        .collect();
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto { tensor_type: Some(TensorTypeProto { elem_type: 1, shape: Some(TensorShapeProto { dim }) }) }),
    }
}

/// A float32 tensor stored in `raw_data` (little-endian bytes).
pub fn raw_tensor(name: &str, dims: &[i64], values: &[f32]) -> TensorProto {
    TensorProto {
        dims: dims.to_vec(),
        data_type: 1,
        name: name.into(),
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    }
}

/// A float32 tensor stored in `float_data`.
pub fn float_tensor(name: &str, dims: &[i64], values: &[f32]) -> TensorProto {
    TensorProto { dims: dims.to_vec(), data_type: 1, name: name.into(), float_data: values.to_vec(), ..Default::default() }
}

pub fn attr_f(name: &str, f: f32) -> AttributeProto {
    AttributeProto { name: name.into(), f, r#type: 1, ..Default::default() }
}

pub fn attr_i(name: &str, i: i64) -> AttributeProto {
    AttributeProto { name: name.into(), i, r#type: 2, ..Default::default() }
}

pub fn attr_t(name: &str, t: TensorProto) -> AttributeProto {
    AttributeProto { name: name.into(), t: Some(t), r#type: 4, ..Default::default() }
}

pub fn node(op: &str, name: &str, inputs: &[&str], outputs: &[&str], attribute: Vec<AttributeProto>) -> NodeProto {
    NodeProto {
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: outputs.iter().map(|s| s.to_string()).collect(),
        name: name.into(),
        op_type: op.into(),
        attribute,
        ..Default::default()
    }
}

pub fn model(
    nodes: Vec<NodeProto>,
    initializer: Vec<TensorProto>,
    input: Vec<ValueInfoProto>,
    output: Vec<ValueInfoProto>,
    props: &[(&str, &str)],
) -> Vec<u8> {
    use prost::Message;
    ModelProto {
        ir_version: 8,
        producer_name: "bodyhand-learn tests".into(),
        graph: Some(GraphProto { node: nodes, name: "test".into(), initializer, input, output }),
        opset_import: vec![OperatorSetIdProto { domain: String::new(), version: 17 }],
        metadata_props: props.iter().map(|(k, v)| StringStringEntryProto { key: (*k).into(), value: (*v).into() }).collect(),
        ..Default::default()
    }
    .encode_to_vec()
}

/// Every row of `obs` through the deployment evaluator, one call per row.
pub fn deployed_run(actor: &bodyhand_policy::inference::DeployedActor, obs: &[f32]) -> Vec<f32> {
    let mut scratch = actor.scratch();
    let mut out = vec![0.0; actor.action_dim];
    let mut all = Vec::new();
    for row in obs.chunks_exact(actor.obs_dim) {
        actor.forward(row, &mut scratch, &mut out);
        all.extend_from_slice(&out);
    }
    all
}

pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}
