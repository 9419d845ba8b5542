//! Deployment inference (`DeployedActor`) against the training model: the
//! residual policy's two-head actor with a non-trivial normalizer, and small graphs of the
//! shapes other ONNX writers produce (Gemm attributes, MatMul + Add, explicit
//! normalization, activations, Concat, Constant nodes, several outputs), each checked
//! against a hand computation; unsupported graphs fail with a message naming the node.
//! (python/tests/test_onnx.py runs the same kinds of graph through ONNX Runtime.)

use crate::common;

use bodyhand_learn::actor_critic::{tensor_f32, to_vec, ActorCritic};
use bodyhand_learn::export::export_actor;
use bodyhand_learn::normalizer::Normalizer;
use bodyhand_policy::config::{HeadConfig, PolicyConfig};
use bodyhand_policy::env::{layout, EnvSpec};
use bodyhand_policy::inference::DeployedActor;
use bodyhand_policy::onnx::AttributeProto;
use burn::module::Param;
use burn::tensor::{DType, Device};
use common::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

// ---------------------------------------------------------------- the residual actor

const OD: usize = 40;
const BODY: usize = 29;
const HAND: usize = 32;

fn spec() -> EnvSpec {
    EnvSpec {
        task: "two_head_test".into(),
        num_envs: 1,
        obs_dim: OD,
        critic_obs_dim: 10,
        action_dim: BODY + HAND,
        obs_layout: layout(&[("obs", OD)]),
        critic_obs_layout: layout(&[("critic_obs", 10)]),
        action_names: (0..BODY + HAND).map(|i| format!("a{i}")).collect(),
        action_scale: vec![1.0; BODY + HAND],
        default_action: vec![0.0; BODY + HAND],
        dt: 0.02,
        max_episode_steps: 100,
    }
}

/// The action means of `net` for raw observations, the way training computes them:
/// normalize with the running statistics, then the burn forward pass.
fn training_actions(net: &ActorCritic, norm: &Normalizer, raw: &[f32], device: &Device) -> Vec<f32> {
    let mut normed = vec![0.0; raw.len()];
    norm.apply(raw, &mut normed);
    to_vec(net.action_mean(tensor_f32(normed, [raw.len() / OD, OD], device))).into_iter().map(|v| v as f32).collect()
}

/// Replaces the last layer of `head` by U(-scale, scale) weights and biases.
fn randomize_last_layer(net: &mut ActorCritic, head: usize, scale: f32, rng: &mut ChaCha8Rng, device: &Device) {
    let layer = net.actor_heads[head].layers.last_mut().unwrap();
    let [din, dout] = layer.weight.val().dims();
    let mut u = |n: usize| (0..n).map(|_| rng.gen_range(-scale..scale)).collect::<Vec<f32>>();
    layer.weight = Param::from_tensor(tensor_f32(u(din * dout), [din, dout], device));
    layer.bias = Some(Param::from_tensor(tensor_f32(u(dout), [dout], device)));
}

fn zero_last_layer(net: &mut ActorCritic, head: usize, device: &Device) {
    let layer = net.actor_heads[head].layers.last_mut().unwrap();
    let [din, dout] = layer.weight.val().dims();
    layer.weight = Param::from_tensor(tensor_f32(vec![0.0; din * dout], [din, dout], device));
    layer.bias = Some(Param::from_tensor(tensor_f32(vec![0.0; dout], [dout], device)));
}

#[test]
fn two_head_actor_training_model_and_deployed_export_agree() {
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(2017);
    // The residual policy's structure (configs/residual.toml), narrower: a shared trunk
    // with ELU after its last layer, a body head and a hand head, zero-initialized output
    // layers that are then given random weights (a trained policy's heads are not zero).
    let cfg = PolicyConfig {
        actor_hidden_dims: vec![48, 48],
        critic_hidden_dims: vec![16],
        zero_init_actor_output: true,
        actor_heads: vec![
            HeadConfig { name: "body".into(), size: BODY, hidden_dims: vec![24] },
            HeadConfig { name: "hand".into(), size: HAND, hidden_dims: vec![24] },
        ],
        ..Default::default()
    };
    let mut net = ActorCritic::new(OD, 10, BODY + HAND, &cfg, &mut rng, &device, DType::F32);
    randomize_last_layer(&mut net, 0, 0.5, &mut rng, &device);
    randomize_last_layer(&mut net, 1, 0.5, &mut rng, &device);

    // Observations with per-component means in [-3, 3] and standard deviations in
    // [0.2, 5], seen by the normalizer in several batches as in training.
    let mean: Vec<f32> = (0..OD).map(|_| rng.gen_range(-3.0..3.0)).collect();
    let std: Vec<f32> = (0..OD).map(|_| rng.gen_range(0.2..5.0)).collect();
    let draw = |rows: usize, rng: &mut ChaCha8Rng| -> Vec<f32> {
        (0..rows * OD).map(|k| mean[k % OD] + std[k % OD] * <StandardNormal as Distribution<f32>>::sample(&StandardNormal, rng)).collect()
    };
    let mut norm = Normalizer::new(OD, true);
    for _ in 0..8 {
        norm.update(&draw(256, &mut rng));
    }
    let worst_stat = (0..OD).map(|i| (norm.mean[i].abs()).max((norm.var[i].sqrt() - 1.0).abs())).fold(0.0, f64::max);
    assert!(worst_stat > 1.0, "normalizer statistics are close to the identity ({worst_stat})");

    let rows = 100;
    let obs = draw(rows, &mut rng);
    let trained = training_actions(&net, &norm, &obs, &device);
    let bytes = export_actor(&net, &norm, &spec(), "{\"task\": \"two_head_test\"}", &[]);
    let actor = DeployedActor::from_bytes(&bytes).unwrap();
    assert_eq!((actor.obs_dim, actor.action_dim), (OD, BODY + HAND));
    assert_eq!(actor.metadata["task"], "two_head_test");
    let deployed = deployed_run(&actor, &obs);

    let d_deployed = max_abs_diff(&trained, &deployed);
    eprintln!("two-head actor, {rows} observations: |training - deployed| {d_deployed:.2e}");
    assert!(d_deployed <= 1e-5, "difference {d_deployed:e}");

    // The comparison is not vacuous: both heads produce actions of real size ...
    let head_peak =
        |lo: usize, hi: usize| trained.chunks_exact(BODY + HAND).flat_map(|r| r[lo..hi].iter()).fold(0.0f32, |m, a| m.max(a.abs()));
    let (body_peak, hand_peak) = (head_peak(0, BODY), head_peak(BODY, BODY + HAND));
    assert!(body_peak > 0.1 && hand_peak > 0.1, "head outputs too small: body {body_peak}, hand {hand_peak}");
    // ... the normalizer matters: without it the same network acts very differently,
    // so an export that failed to fold it in would be caught ...
    let unnormalized = DeployedActor::from_bytes(&export_actor(&net, &Normalizer::new(OD, false), &spec(), "{}", &[])).unwrap();
    let d_norm = max_abs_diff(&trained, &deployed_run(&unnormalized, &obs));
    assert!(d_norm > 1e-2, "dropping the normalizer changes the actions by only {d_norm:e}");
    // ... and so would an export that lost the hand head's contribution.
    let mut handless = net.clone();
    zero_last_layer(&mut handless, 1, &device);
    let d_head = max_abs_diff(
        &trained,
        &deployed_run(&DeployedActor::from_bytes(&export_actor(&handless, &norm, &spec(), "{}", &[])).unwrap(), &obs),
    );
    assert!(d_head > 1e-2, "zeroing the hand head changes the actions by only {d_head:e}");
    eprintln!(
        "sensitivity: without normalizer {d_norm:.3}, without hand head {d_head:.3} (body peak {body_peak:.3}, hand peak {hand_peak:.3})"
    );
}

// ---------------------------------------------------------------- generic graphs

fn uniform(rng: &mut ChaCha8Rng, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..n).map(|_| rng.gen_range(lo..hi)).collect()
}

fn elu(x: f64, alpha: f64) -> f64 {
    if x > 0.0 {
        x
    } else {
        alpha * x.exp_m1()
    }
}

/// torch-style graph: (x - mean) / std (std from a Constant node), Gemm with transB = 1,
/// alpha, beta, Elu(alpha 0.5), Gemm with transB = 0 and no bias, Tanh.
#[test]
fn gemm_attributes_normalization_and_activations_match_hand_computation() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (d0, d1, d2) = (5usize, 6usize, 4usize);
    let mean = uniform(&mut rng, d0, -2.0, 2.0);
    let std = uniform(&mut rng, d0, 0.3, 3.0);
    let w1 = uniform(&mut rng, d1 * d0, -1.0, 1.0); // out x in (transB = 1)
    let b1 = uniform(&mut rng, d1, -1.0, 1.0);
    let w2 = uniform(&mut rng, d1 * d2, -1.0, 1.0); // in x out
    let (alpha, beta, elu_alpha) = (0.7f32, 1.3f32, 0.5f32);
    let nodes = vec![
        node("Sub", "norm_sub", &["obs", "obs_mean"], &["centered"], vec![]),
        node("Constant", "std_const", &[], &["obs_std"], vec![attr_t("value", raw_tensor("", &[1, d0 as i64], &std))]),
        node("Div", "norm_div", &["centered", "obs_std"], &["normalized"], vec![]),
        node(
            "Gemm",
            "fc1",
            &["normalized", "w1", "b1"],
            &["h1"],
            vec![attr_i("transB", 1), attr_f("alpha", alpha), attr_f("beta", beta), attr_i("transA", 0)],
        ),
        node("Elu", "act1", &["h1"], &["e1"], vec![attr_f("alpha", elu_alpha)]),
        node("Gemm", "fc2", &["e1", "w2"], &["h2"], vec![attr_i("transB", 0)]),
        node("Tanh", "squash", &["h2"], &["actions"], vec![]),
    ];
    let inits = vec![
        float_tensor("obs_mean", &[d0 as i64], &mean),
        raw_tensor("w1", &[d1 as i64, d0 as i64], &w1),
        float_tensor("b1", &[d1 as i64], &b1),
        raw_tensor("w2", &[d1 as i64, d2 as i64], &w2),
    ];
    let bytes = model(
        nodes,
        inits,
        vec![value_info("obs", &[Dim::Param("batch"), Dim::Value(d0 as i64)])],
        vec![value_info("actions", &[Dim::Param("batch"), Dim::Value(d2 as i64)])],
        &[],
    );
    let actor = DeployedActor::from_bytes(&bytes).unwrap();
    assert_eq!((actor.obs_dim, actor.action_dim, actor.input_name(), actor.output_name()), (d0, d2, "obs", "actions"));

    let rows = 50;
    let obs = uniform(&mut rng, rows * d0, -4.0, 4.0);
    let w2 = &w2;
    let hand: Vec<f32> = obs
        .chunks_exact(d0)
        .flat_map(|x| {
            let n: Vec<f64> = (0..d0).map(|i| (x[i] as f64 - mean[i] as f64) / std[i] as f64).collect();
            let e1: Vec<f64> = (0..d1)
                .map(|j| {
                    elu(
                        alpha as f64 * (0..d0).map(|i| n[i] * w1[j * d0 + i] as f64).sum::<f64>() + beta as f64 * b1[j] as f64,
                        elu_alpha as f64,
                    )
                })
                .collect();
            (0..d2).map(move |k| (0..d1).map(|j| e1[j] * w2[j * d2 + k] as f64).sum::<f64>().tanh() as f32).collect::<Vec<_>>()
        })
        .collect();
    let deployed = deployed_run(&actor, &obs);
    let dh = max_abs_diff(&hand, &deployed);
    eprintln!("gemm graph: |hand - deployed| {dh:.2e}");
    assert!(dh <= 1e-5, "{dh:e}");
    assert!(hand.iter().any(|&a| a > 0.3) && hand.iter().any(|&a| a < -0.3), "outputs are all near 0");
}

/// onnx.helper-style graph with a -1 batch: scalar Mul from a Constant value_float,
/// MatMul + Add (constant first), Relu, Sigmoid, constant-minus-value Sub, a Mul of two
/// computed values, Div by a constant vector, Concat on axis -1, Identity; outputs
/// "value", "actions" and "debug" (the last through an operator the evaluator lacks).
#[test]
fn matmul_elementwise_concat_and_multiple_outputs_match_hand_computation() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (d0, d1) = (4usize, 6usize);
    let w = uniform(&mut rng, d0 * d1, -1.0, 1.0);
    let b = uniform(&mut rng, d1, -0.5, 0.5);
    let c = uniform(&mut rng, d1, -1.0, 1.0);
    let k = uniform(&mut rng, d1, 0.5, 2.0);
    let wv = uniform(&mut rng, d1, -1.0, 1.0);
    let gain = 2.5f32;
    let nodes = vec![
        node("Constant", "gain", &[], &["g"], vec![attr_f("value_float", gain)]),
        node("Mul", "scale", &["obs", "g"], &["xs"], vec![]),
        node("MatMul", "mm", &["xs", "w"], &["xw"], vec![]),
        node("Add", "bias", &["b", "xw"], &["pre"], vec![]),
        node("Relu", "relu", &["pre"], &["r"], vec![]),
        node("Sigmoid", "sig", &["r"], &["s"], vec![]),
        node("Sub", "flip", &["c", "r"], &["u"], vec![]),
        node("Mul", "gate", &["s", "u"], &["m"], vec![]),
        node("Div", "rescale", &["m", "k"], &["q"], vec![]),
        node("Concat", "join", &["s", "q"], &["joined"], vec![attr_i("axis", -1)]),
        node("Identity", "", &["joined"], &["actions"], vec![]),
        node("MatMul", "value_head", &["r", "wv"], &["value"], vec![]),
        node("Softmax", "debug_softmax", &["r"], &["debug"], vec![attr_i("axis", -1)]),
    ];
    let inits = vec![
        float_tensor("w", &[d0 as i64, d1 as i64], &w),
        raw_tensor("b", &[d1 as i64], &b),
        raw_tensor("c", &[1, d1 as i64], &c),
        float_tensor("k", &[d1 as i64], &k),
        raw_tensor("wv", &[d1 as i64, 1], &wv),
    ];
    let batch = || Dim::Value(-1);
    let outputs = vec![
        value_info("value", &[batch(), Dim::Value(1)]),
        value_info("actions", &[batch(), Dim::Value(2 * d1 as i64)]),
        value_info("debug", &[batch(), Dim::Value(d1 as i64)]),
    ];
    let bytes = model(nodes, inits, vec![value_info("obs", &[batch(), Dim::Value(d0 as i64)])], outputs, &[]);
    let actor = DeployedActor::from_bytes(&bytes).unwrap();
    assert_eq!((actor.obs_dim, actor.action_dim, actor.output_name()), (d0, 2 * d1, "actions"));

    let rows = 50;
    let obs = uniform(&mut rng, rows * d0, -1.5, 1.5);
    let hand: Vec<f32> = obs
        .chunks_exact(d0)
        .flat_map(|x| {
            let r: Vec<f64> = (0..d1)
                .map(|j| (b[j] as f64 + (0..d0).map(|i| gain as f64 * x[i] as f64 * w[i * d1 + j] as f64).sum::<f64>()).max(0.0))
                .collect();
            let s: Vec<f64> = r.iter().map(|v| 1.0 / (1.0 + (-v).exp())).collect();
            let q: Vec<f64> = (0..d1).map(|j| s[j] * (c[j] as f64 - r[j]) / k[j] as f64).collect();
            s.into_iter().chain(q).map(|v| v as f32).collect::<Vec<_>>()
        })
        .collect();
    let deployed = deployed_run(&actor, &obs);
    let dh = max_abs_diff(&hand, &deployed);
    eprintln!("matmul graph: |hand - deployed| {dh:.2e}");
    assert!(dh <= 1e-5, "{dh:e}");
    // Relu clipped some units and passed others.
    assert!(
        hand.chunks_exact(2 * d1).any(|r| r[..d1].contains(&0.5)) && hand.chunks_exact(2 * d1).any(|r| r[..d1].iter().any(|&s| s > 0.6))
    );

    // Without an "actions" output the first output is used.
    let nodes = vec![node("MatMul", "mm", &["obs", "w"], &["y"], vec![]), node("Tanh", "t", &["y"], &["policy_out"], vec![])];
    let bytes = model(
        nodes,
        vec![float_tensor("w", &[d0 as i64, d1 as i64], &w)],
        vec![value_info("obs", &[Dim::Param("N"), Dim::Value(d0 as i64)])],
        vec![
            value_info("policy_out", &[Dim::Param("N"), Dim::Value(d1 as i64)]),
            value_info("y", &[Dim::Param("N"), Dim::Value(d1 as i64)]),
        ],
        &[],
    );
    let actor = DeployedActor::from_bytes(&bytes).unwrap();
    assert_eq!(actor.output_name(), "policy_out");
    let deployed = deployed_run(&actor, &obs);
    let w = &w;
    let hand: Vec<f32> =
        obs.chunks_exact(d0).flat_map(|x| (0..d1).map(move |j| ((0..d0).map(|i| x[i] * w[i * d1 + j]).sum::<f32>()).tanh())).collect();
    assert!(max_abs_diff(&hand, &deployed) <= 1e-5);
}

/// A graph without a batch dimension ([features] values, Concat on axis 0), with a
/// second graph input the actions do not depend on.
#[test]
fn unbatched_graph_and_unused_extra_input_are_accepted() {
    let w = [1.0f32, -2.0, 0.5, 3.0, -1.0, 0.25];
    let nodes = vec![
        node("MatMul", "mm", &["obs", "w"], &["y"], vec![]),
        node("Concat", "cat", &["y", "obs"], &["actions"], vec![attr_i("axis", 0)]),
        node("Add", "clock", &["time_step", "one"], &["next_step"], vec![]),
    ];
    let inputs = vec![value_info("obs", &[Dim::Value(3)]), value_info("time_step", &[Dim::Value(1)])];
    let outputs = vec![value_info("actions", &[Dim::Value(5)]), value_info("next_step", &[Dim::Value(1)])];
    let bytes = model(nodes, vec![raw_tensor("w", &[3, 2], &w), raw_tensor("one", &[1], &[1.0])], inputs, outputs, &[]);
    let actor = DeployedActor::from_bytes(&bytes).unwrap();
    let mut out = [0.0f32; 5];
    actor.forward(&[1.0, 2.0, -1.0], &mut actor.scratch(), &mut out);
    // y_j = sum_i x_i w[i][j], then obs itself.
    assert_eq!(out, [1.0 * 1.0 + 2.0 * 0.5 + -1.0 * -1.0, 1.0 * -2.0 + 2.0 * 3.0 + -0.25, 1.0, 2.0, -1.0]);
}

#[test]
fn metadata_props_and_names_are_kept_in_file_order() {
    let nodes = vec![node("Relu", "r", &["state"], &["act"], vec![])];
    let props = [("joint_names", "b_joint,a_joint"), ("bodyhand", "{\"obs_dim\": 2}"), ("action_scale", "0.5,0.25")];
    let bytes = model(
        nodes,
        vec![],
        vec![value_info("state", &[Dim::Param("b"), Dim::Value(2)])],
        vec![value_info("act", &[Dim::Param("b"), Dim::Value(2)])],
        &props,
    );
    let actor = DeployedActor::from_bytes(&bytes).unwrap();
    let got: Vec<(&str, &str)> = actor.metadata_props().iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    assert_eq!(got, props);
    assert_eq!(actor.metadata["obs_dim"], 2);
    assert_eq!((actor.input_name(), actor.output_name()), ("state", "act"));
    let mut out = [0.0f32; 2];
    actor.forward(&[-1.0, 3.0], &mut actor.scratch(), &mut out);
    assert_eq!(out, [0.0, 3.0]);
}

// ---------------------------------------------------------------- refusals

fn one_node_error(
    n: bodyhand_policy::onnx::NodeProto,
    inits: Vec<bodyhand_policy::onnx::TensorProto>,
    inputs: Vec<bodyhand_policy::onnx::ValueInfoProto>,
) -> String {
    let bytes = model(vec![n], inits, inputs, vec![value_info("actions", &[Dim::Param("b"), Dim::Value(2)])], &[]);
    format!("{:#}", DeployedActor::from_bytes(&bytes).err().expect("the graph must be refused"))
}

fn obs2() -> Vec<bodyhand_policy::onnx::ValueInfoProto> {
    vec![value_info("obs", &[Dim::Param("b"), Dim::Value(2)])]
}

#[test]
fn unsupported_graphs_are_refused_naming_node_and_operator() {
    let e = one_node_error(node("LeakyRelu", "act0", &["obs"], &["actions"], vec![attr_f("alpha", 0.1)]), vec![], obs2());
    assert!(e.contains("'act0'") && e.contains("LeakyRelu") && e.contains("not supported"), "{e}");
    assert_eq!(e.lines().count(), 1, "{e}");

    let mut unnamed = node("Softmax", "", &["obs"], &["actions"], vec![]);
    unnamed.attribute.push(attr_i("axis", -1));
    let e = one_node_error(unnamed, vec![], obs2());
    assert!(e.contains("node #0 (Softmax, output 'actions')"), "{e}");

    let mut custom = node("Relu", "fused", &["obs"], &["actions"], vec![]);
    custom.domain = "com.microsoft".into();
    let e = one_node_error(custom, vec![], obs2());
    assert!(e.contains("'fused'") && e.contains("com.microsoft"), "{e}");

    let w = raw_tensor("w", &[2, 2], &[1.0, 2.0, 3.0, 4.0]);
    let e = one_node_error(node("Gemm", "fc", &["obs", "w"], &["actions"], vec![attr_i("transA", 1)]), vec![w.clone()], obs2());
    assert!(e.contains("'fc' (Gemm)") && e.contains("transA"), "{e}");

    let e = one_node_error(
        node("Gemm", "fc", &["obs", "w"], &["actions"], vec![AttributeProto { name: "gamma".into(), ..Default::default() }]),
        vec![w.clone()],
        obs2(),
    );
    assert!(e.contains("'fc' (Gemm)") && e.contains("'gamma'"), "{e}");

    let e = one_node_error(node("MatMul", "mm", &["w", "obs"], &["actions"], vec![]), vec![w.clone()], obs2());
    assert!(e.contains("'mm' (MatMul)") && e.contains("constant"), "{e}");

    let e = one_node_error(node("MatMul", "mm", &["obs", "w"], &["actions"], vec![]), vec![raw_tensor("w", &[3, 2], &[0.0; 6])], obs2());
    assert!(e.contains("'mm' (MatMul)") && e.contains("[3, 2]"), "{e}");

    let ints = bodyhand_policy::onnx::TensorProto {
        dims: vec![2],
        data_type: 7,
        name: "offset".into(),
        raw_data: vec![0; 16],
        ..Default::default()
    };
    let e = one_node_error(node("Add", "shift", &["obs", "offset"], &["actions"], vec![]), vec![ints], obs2());
    assert!(e.contains("'shift' (Add)") && e.contains("'offset'") && e.contains("data type 7"), "{e}");

    let e =
        one_node_error(node("Add", "shift", &["obs", "bias3"], &["actions"], vec![]), vec![raw_tensor("bias3", &[3], &[1.0; 3])], obs2());
    assert!(e.contains("'shift' (Add)") && e.contains("broadcast"), "{e}");

    let e = one_node_error(node("Concat", "cat", &["obs"], &["actions"], vec![attr_i("axis", 0)]), vec![], obs2());
    assert!(e.contains("'cat' (Concat)") && e.contains("axis 0"), "{e}");

    let inputs = vec![value_info("obs", &[Dim::Param("b"), Dim::Value(2)]), value_info("time_step", &[Dim::Param("b"), Dim::Value(2)])];
    let e = one_node_error(node("Add", "phase", &["obs", "time_step"], &["actions"], vec![]), vec![], inputs);
    assert!(e.contains("'phase' (Add)") && e.contains("'time_step'"), "{e}");

    let e =
        one_node_error(node("Relu", "r", &["obs"], &["actions"], vec![]), vec![], vec![value_info("obs", &[Dim::Value(8), Dim::Value(2)])]);
    assert!(e.contains("fixed batch dimension 8"), "{e}");

    let e = format!("{:#}", DeployedActor::from_bytes(b"definitely not protobuf").err().unwrap());
    assert!(e.contains("not an ONNX model"), "{e}");
}
