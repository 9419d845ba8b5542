"""bodyhand's ONNX deployment evaluator (`bodyhand.Policy`, the code the 50 Hz loop and
`eval` run) against ONNX Runtime, the reference implementation, on: a two-head residual
policy that `bodyhand train` exports, the committed BeyondMimic-style tracker fixtures,
and graphs written with the `onnx` package's helpers covering the operators the evaluator
accepts. A graph it does not accept is refused naming the node."""

import pathlib

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

import bodyhand
from conftest import REPO, run_cli

FIXTURES = REPO / "crates/plant/tests/data"


def reference(model, obs, output="actions"):
    """ONNX Runtime on `model` (a path or serialized bytes), single-threaded."""
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    src = str(model) if isinstance(model, pathlib.Path) else model
    sess = ort.InferenceSession(src, opts, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    return sess.run([output], {name: obs})[0]


def observations(dim, rows=100, seed=0, scale=2.0):
    return np.random.default_rng(seed).uniform(-scale, scale, size=(rows, dim)).astype(np.float32)


def assert_agree(policy, model, obs, output="actions", tol=1e-5):
    ours = policy.act(obs)
    ref = reference(model, obs, output)
    assert ours.shape == ref.shape
    worst = float(np.max(np.abs(ours - ref)))
    assert worst <= tol, f"bodyhand and ONNX Runtime differ by {worst:e}"
    # Not vacuous: the outputs vary with the input and are not all near zero.
    assert float(np.max(np.abs(ref))) > 1e-3 and float(np.std(ref)) > 1e-4
    # One observation gives the same row as the batch.
    np.testing.assert_array_equal(policy.act(obs[3]), ours[3])
    return worst


def test_trained_two_head_residual_policy_matches_onnxruntime(corpus, tmp_path):
    # One PPO iteration of the residual task: the exported actor has the shared trunk,
    # the body and hand heads and the observation normalizer folded in.
    text = (REPO / "configs/residual.toml").read_text()
    text = text.replace("num_envs = 128", "num_envs = 4").replace('corpus = "runs/train_corpus"', f'corpus = "{corpus}"')
    text = text.replace("max_iterations = 1000", "max_iterations = 1").replace("num_steps_per_env = 24", "num_steps_per_env = 8")
    cfg = tmp_path / "residual.toml"
    cfg.write_text(text)
    run = tmp_path / "run"
    run_cli("train", "--config", cfg, "--out", run)
    path = run / "policy.onnx"
    policy = bodyhand.Policy(path)
    assert (policy.action_dim, policy.input_name, policy.output_name) == (61, "obs", "actions")
    assert policy.metadata is not None and '"residual"' in policy.metadata
    # The heads start at zero and one update moves them only a little, so the actions are
    # small: an absolute tolerance would pass any evaluator. They are compared relative to
    # their own size instead, and must vary with the observation.
    obs = observations(policy.obs_dim, seed=1, scale=1.0)
    ours, ref = policy.act(obs), reference(path, obs)
    assert ours.shape == ref.shape == (100, 61)
    size = float(np.max(np.abs(ref)))
    assert size > 0.0 and float(np.std(ref)) > 0.01 * size, "one update moved the heads off zero"
    worst = float(np.max(np.abs(ours - ref)))
    assert worst <= 1e-4 * size, f"bodyhand and ONNX Runtime differ by {worst:e} on actions of size {size:e}"
    # The same model from bytes.
    np.testing.assert_array_equal(bodyhand.Policy.from_bytes(path.read_bytes()).act(obs), ours)


@pytest.mark.parametrize("name", ["tracker_ao29.onnx", "tracker_other_robot.onnx"])
def test_tracker_fixtures_match_onnxruntime(name):
    path = FIXTURES / name
    policy = bodyhand.Policy(path)
    assert policy.metadata is None  # not a bodyhand export
    assert "joint_names" in policy.metadata_props
    assert_agree(policy, path, observations(policy.obs_dim, seed=29), tol=1e-5)


def tensor(name, values, raw=True):
    t = numpy_helper.from_array(np.asarray(values, dtype=np.float32), name)
    if not raw:
        t = helper.make_tensor(name, TensorProto.FLOAT, t.dims, np.asarray(values, dtype=np.float32).ravel().tolist())
    return t


def build(nodes, inits, din, outputs, batch="batch"):
    graph = helper.make_graph(
        nodes,
        "bodyhand_test",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [batch, din])],
        [helper.make_tensor_value_info(n, TensorProto.FLOAT, [batch, d]) for n, d in outputs],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="onnx.helper")
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model.SerializeToString()


def test_gemm_attributes_normalization_and_activations_match_onnxruntime():
    rng = np.random.default_rng(3)
    d0, d1, d2 = 5, 6, 4
    mean, std = rng.uniform(-2, 2, d0), rng.uniform(0.3, 3, (1, d0))
    nodes = [
        helper.make_node("Sub", ["obs", "obs_mean"], ["centered"], name="norm_sub"),
        helper.make_node("Constant", [], ["obs_std"], name="std_const", value=tensor("", std)),
        helper.make_node("Div", ["centered", "obs_std"], ["normalized"], name="norm_div"),
        helper.make_node("Gemm", ["normalized", "w1", "b1"], ["h1"], name="fc1", transB=1, alpha=0.7, beta=1.3, transA=0),
        helper.make_node("Elu", ["h1"], ["e1"], name="act1", alpha=0.5),
        helper.make_node("Gemm", ["e1", "w2"], ["h2"], name="fc2", transB=0),
        helper.make_node("Tanh", ["h2"], ["actions"], name="squash"),
    ]
    inits = [
        tensor("obs_mean", mean, raw=False),
        tensor("w1", rng.uniform(-1, 1, (d1, d0))),
        tensor("b1", rng.uniform(-1, 1, d1), raw=False),
        tensor("w2", rng.uniform(-1, 1, (d1, d2))),
    ]
    model = build(nodes, inits, d0, [("actions", d2)])
    policy = bodyhand.Policy.from_bytes(model)
    assert (policy.obs_dim, policy.action_dim) == (d0, d2)
    assert_agree(policy, model, observations(d0, rows=50, seed=5, scale=4.0))


def test_matmul_elementwise_concat_and_several_outputs_match_onnxruntime():
    rng = np.random.default_rng(4)
    d0, d1 = 4, 6
    nodes = [
        helper.make_node("Constant", [], ["g"], name="gain", value_float=2.5),
        helper.make_node("Mul", ["obs", "g"], ["xs"], name="scale"),
        helper.make_node("MatMul", ["xs", "w"], ["xw"], name="mm"),
        helper.make_node("Add", ["b", "xw"], ["pre"], name="bias"),
        helper.make_node("Relu", ["pre"], ["r"], name="relu"),
        helper.make_node("Sigmoid", ["r"], ["s"], name="sig"),
        helper.make_node("Sub", ["c", "r"], ["u"], name="flip"),
        helper.make_node("Mul", ["s", "u"], ["m"], name="gate"),
        helper.make_node("Div", ["m", "k"], ["q"], name="rescale"),
        helper.make_node("Concat", ["s", "q"], ["joined"], name="join", axis=-1),
        helper.make_node("Identity", ["joined"], ["actions"]),
        helper.make_node("MatMul", ["r", "wv"], ["value"], name="value_head"),
        helper.make_node("Softmax", ["r"], ["debug"], name="debug_softmax", axis=-1),
    ]
    inits = [
        tensor("w", rng.uniform(-1, 1, (d0, d1)), raw=False),
        tensor("b", rng.uniform(-0.5, 0.5, d1)),
        tensor("c", rng.uniform(-1, 1, (1, d1))),
        tensor("k", rng.uniform(0.5, 2, d1), raw=False),
        tensor("wv", rng.uniform(-1, 1, (d1, 1))),
    ]
    model = build(nodes, inits, d0, [("value", 1), ("actions", 2 * d1), ("debug", d1)])
    policy = bodyhand.Policy.from_bytes(model)
    # The output named "actions" is chosen; the Softmax feeds only "debug", so it does
    # not matter that the evaluator lacks it.
    assert (policy.output_name, policy.action_dim) == ("actions", 2 * d1)
    assert_agree(policy, model, observations(d0, rows=50, seed=6, scale=1.5))


def test_unsupported_operator_is_refused_naming_the_node():
    nodes = [
        helper.make_node("MatMul", ["obs", "w"], ["y"], name="mm"),
        helper.make_node("Softmax", ["y"], ["actions"], name="policy_softmax", axis=-1),
    ]
    model = build(nodes, [tensor("w", np.ones((3, 2)))], 3, [("actions", 2)])
    # ONNX Runtime runs it ...
    assert reference(model, observations(3, rows=2)).shape == (2, 2)
    # ... bodyhand refuses it in one line.
    with pytest.raises(bodyhand.BodyhandError, match="policy_softmax"):
        bodyhand.Policy.from_bytes(model)
