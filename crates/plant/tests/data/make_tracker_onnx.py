#!/usr/bin/env python3
"""Writes the untrained whole-body tracker ONNX files the BodyTracker tests load.

The files stand in for a tracker trained elsewhere (BeyondMimic / Isaac Lab style) and
exported by PyTorch: an MLP obs -> 64 -> ELU -> 64 -> ELU -> actions with random
(seeded) weights, graph input "obs" with a dynamic batch dimension, output "actions",
Gemm nodes with transB = 1 (torch.onnx stores Linear weights as out x in), and the
observation normalization as explicit Sub / Div nodes in front. metadata_props carry the
deployment facts the way BeyondMimic's exporter writes them (comma-separated values):
joint_names, default_joint_pos, action_scale, joint_stiffness, joint_damping,
observation_names, anchor_body_name, action_offset, future_offsets.

Observation terms (n = number of policy joints, k = len(future_offsets)), in the order
of observation_names: command 2n (reference joint positions, absolute, then reference
joint velocities), motion_anchor_pos_b 3, motion_anchor_ori_b 6, base_ang_vel 3,
projected_gravity 3, joint_pos n, joint_vel n, actions n, future_command k*(n+9).
(base_lin_vel, 3, is a known term that these trackers do not observe.)

Outputs, next to this script:
  tracker_ao29.onnx         ao29's 29 body joints; last layer scaled by 0.01 so the
                            untrained tracker stays close to the reference.
  tracker_other_robot.onnx  the same architecture for a robot with Unitree-G1-style
                            joint names (left_hip_pitch_joint, ...), which an ao29
                            deployment must refuse by joint name. Its gains and default
                            pose are illustrative G1-like numbers, not read from a model.

ao29's facts come from ao29_card.json, made by `--card` from the repository's robot
assets (stdlib only): the body joints in the order of the body groups of
assets/robots/ao29/ao29.toml, each joint's default position from the MJCF keyframe
named by the profile (robot.default_keyframe, "home") in assets/robots/ao29/ao29.xml,
Kp / Kd from the joint's <position> actuator (kp, kv) and the effort limit from its
forcerange (the smaller magnitude of the two bounds, as bodyhand-robot reads it). This
script derives action_scale = 0.25 * effort_limit / Kp per joint from the card.

Usage (needs the PyPI packages numpy and onnx; CI does not run this, the outputs are
committed):
  python3 make_tracker_onnx.py --card   # refresh ao29_card.json from the assets
  python3 make_tracker_onnx.py          # write both .onnx files
"""

import argparse
import json
import pathlib
import sys

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parents[3]
CARD = HERE / "ao29_card.json"

HIDDEN = [64, 64]
FUTURE_OFFSETS = [3, 6, 9]
OBSERVATION_NAMES = [
    "command",
    "motion_anchor_pos_b",
    "motion_anchor_ori_b",
    "base_ang_vel",
    "projected_gravity",
    "joint_pos",
    "joint_vel",
    "actions",
    "future_command",
]


def term_sizes(n, k):
    return {
        "command": 2 * n,
        "motion_anchor_pos_b": 3,
        "motion_anchor_ori_b": 6,
        "base_lin_vel": 3,
        "base_ang_vel": 3,
        "projected_gravity": 3,
        "joint_pos": n,
        "joint_vel": n,
        "actions": n,
        "future_command": k * (n + 9),
    }


def make_card():
    """ao29's body-joint facts from its profile and MJCF, in profile order."""
    import tomllib
    import xml.etree.ElementTree as ET

    profile_path = REPO / "assets/robots/ao29/ao29.toml"
    with open(profile_path, "rb") as f:
        profile = tomllib.load(f)
    mjcf_path = profile_path.parent / profile["robot"]["mjcf"]
    root = ET.parse(mjcf_path).getroot()
    if root.find("default//joint") is not None:
        sys.exit(f"{mjcf_path}: joint defaults are not handled by this card maker")
    # qpos addresses follow the joints' document order (MuJoCo's depth-first body order).
    width = {"free": 7, "ball": 4, "hinge": 1, "slide": 1}
    qpos_adr, adr = {}, 0
    for el in root.find("worldbody").iter():
        if el.tag == "freejoint":
            qpos_adr[el.get("name")] = adr
            adr += 7
        elif el.tag == "joint":
            qpos_adr[el.get("name")] = adr
            adr += width[el.get("type", "hinge")]
    keyframe = profile["robot"]["default_keyframe"]
    key = root.find(f"keyframe/key[@name='{keyframe}']")
    if key is None:
        sys.exit(f"{mjcf_path}: no keyframe '{keyframe}'")
    qpos = [float(v) for v in key.get("qpos").split()]
    if len(qpos) != adr:
        sys.exit(f"{mjcf_path}: keyframe '{keyframe}' has {len(qpos)} qpos values, the joints need {adr}")
    actuators = {a.get("joint"): a for a in root.find("actuator").iter("position")}
    joints = []
    for group in profile["group"]:
        if group["kind"] != "body":
            continue
        for name in group["joints"]:
            act = actuators.get(name)
            if act is None or act.get("kp") is None or act.get("kv") is None or act.get("forcerange") is None:
                sys.exit(f"{mjcf_path}: joint '{name}' needs a <position> actuator with kp, kv and forcerange")
            lo, hi = (float(v) for v in act.get("forcerange").split())
            joints.append({
                "name": name,
                "default_pos": qpos[qpos_adr[name]],
                "kp": float(act.get("kp")),
                "kd": float(act.get("kv")),
                "effort_limit": min(abs(lo), abs(hi)),
            })
    card = {
        "robot": profile["robot"]["name"],
        "made_from": ["assets/robots/ao29/ao29.toml", "assets/robots/ao29/ao29.xml"],
        "keyframe": keyframe,
        "anchor_body": profile["robot"]["root_body"],
        "body_joints": joints,
    }
    CARD.write_text(json.dumps(card, indent=1) + "\n")
    print(f"wrote {CARD} ({len(joints)} body joints)")


G1_JOINTS = [
    # name, default position (rad), Kp, Kd, effort limit (N m)
    ("left_hip_pitch_joint", -0.312, 40.2, 2.56, 88.0),
    ("left_hip_roll_joint", 0.0, 99.1, 6.31, 139.0),
    ("left_hip_yaw_joint", 0.0, 40.2, 2.56, 88.0),
    ("left_knee_joint", 0.669, 99.1, 6.31, 139.0),
    ("left_ankle_pitch_joint", -0.363, 28.5, 1.81, 50.0),
    ("left_ankle_roll_joint", 0.0, 28.5, 1.81, 50.0),
    ("right_hip_pitch_joint", -0.312, 40.2, 2.56, 88.0),
    ("right_hip_roll_joint", 0.0, 99.1, 6.31, 139.0),
    ("right_hip_yaw_joint", 0.0, 40.2, 2.56, 88.0),
    ("right_knee_joint", 0.669, 99.1, 6.31, 139.0),
    ("right_ankle_pitch_joint", -0.363, 28.5, 1.81, 50.0),
    ("right_ankle_roll_joint", 0.0, 28.5, 1.81, 50.0),
    ("waist_yaw_joint", 0.0, 40.2, 2.56, 88.0),
    ("waist_roll_joint", 0.0, 28.5, 1.81, 50.0),
    ("waist_pitch_joint", 0.0, 28.5, 1.81, 50.0),
    ("left_shoulder_pitch_joint", 0.2, 14.3, 0.91, 25.0),
    ("left_shoulder_roll_joint", 0.2, 14.3, 0.91, 25.0),
    ("left_shoulder_yaw_joint", 0.0, 14.3, 0.91, 25.0),
    ("left_elbow_joint", 0.6, 14.3, 0.91, 25.0),
    ("left_wrist_roll_joint", 0.0, 14.3, 0.91, 25.0),
    ("left_wrist_pitch_joint", 0.0, 16.8, 1.07, 5.0),
    ("left_wrist_yaw_joint", 0.0, 16.8, 1.07, 5.0),
    ("right_shoulder_pitch_joint", 0.2, 14.3, 0.91, 25.0),
    ("right_shoulder_roll_joint", -0.2, 14.3, 0.91, 25.0),
    ("right_shoulder_yaw_joint", 0.0, 14.3, 0.91, 25.0),
    ("right_elbow_joint", 0.6, 14.3, 0.91, 25.0),
    ("right_wrist_roll_joint", 0.0, 14.3, 0.91, 25.0),
    ("right_wrist_pitch_joint", 0.0, 16.8, 1.07, 5.0),
    ("right_wrist_yaw_joint", 0.0, 16.8, 1.07, 5.0),
]


def csv(values):
    # Shortest round-trip repr, so readers recover the exact float64 the card holds.
    return ",".join(v if isinstance(v, str) else repr(float(v)) for v in values)


def write_tracker(path, joints, anchor_body, seed, last_layer_scale):
    """joints: list of (name, default_pos, kp, kd, effort_limit)."""
    import numpy as np
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    n, k = len(joints), len(FUTURE_OFFSETS)
    sizes = term_sizes(n, k)
    obs_dim = sum(sizes[t] for t in OBSERVATION_NAMES)
    rng = np.random.default_rng(seed)

    # Normalizer statistics as training would leave them: nonzero means, spread-out stds.
    # Stored in float_data (not raw_data) so both tensor encodings are exercised.
    mean = rng.normal(0.0, 0.2, obs_dim).astype(np.float32)
    std = rng.uniform(0.3, 2.0, obs_dim).astype(np.float32)
    inits = [
        helper.make_tensor("obs_mean", TensorProto.FLOAT, [obs_dim], mean.tolist()),
        helper.make_tensor("obs_std", TensorProto.FLOAT, [obs_dim], std.tolist()),
    ]
    nodes = [
        helper.make_node("Sub", ["obs", "obs_mean"], ["obs_centered"], name="normalizer_sub"),
        helper.make_node("Div", ["obs_centered", "obs_std"], ["obs_normalized"], name="normalizer_div"),
    ]
    dims = [obs_dim] + HIDDEN + [n]
    x = "obs_normalized"
    for layer, (din, dout) in enumerate(zip(dims[:-1], dims[1:])):
        bound = 1.0 / np.sqrt(din)
        w = rng.uniform(-bound, bound, (dout, din)).astype(np.float32)
        b = rng.uniform(-bound, bound, dout).astype(np.float32)
        last = layer == len(dims) - 2
        if last:
            w *= last_layer_scale
            b *= last_layer_scale
        inits.append(numpy_helper.from_array(w, f"actor.{2 * layer}.weight"))
        inits.append(numpy_helper.from_array(b, f"actor.{2 * layer}.bias"))
        y = "actions" if last else f"/actor/{2 * layer}/Gemm_output_0"
        nodes.append(helper.make_node("Gemm", [x, f"actor.{2 * layer}.weight", f"actor.{2 * layer}.bias"], [y],
                                      name=f"/actor/{2 * layer}/Gemm", alpha=1.0, beta=1.0, transB=1))
        if not last:
            z = f"/actor/{2 * layer + 1}/Elu_output_0"
            nodes.append(helper.make_node("Elu", [y], [z], name=f"/actor/{2 * layer + 1}/Elu", alpha=1.0))
            y = z
        x = y

    graph = helper.make_graph(
        nodes,
        "tracker",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", obs_dim])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["batch", n])],
        inits,
    )
    model = helper.make_model(graph, producer_name="bodyhand make_tracker_onnx.py", opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    names = [j[0] for j in joints]
    props = [
        ("joint_names", csv(names)),
        ("default_joint_pos", csv(j[1] for j in joints)),
        ("action_scale", csv(0.25 * j[4] / j[2] for j in joints)),
        ("joint_stiffness", csv(j[2] for j in joints)),
        ("joint_damping", csv(j[3] for j in joints)),
        ("observation_names", ",".join(OBSERVATION_NAMES)),
        ("anchor_body_name", anchor_body),
        ("action_offset", "reference"),
        ("future_offsets", csv(str(o) for o in FUTURE_OFFSETS)),
    ]
    for key, value in props:
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model, full_check=True)
    path.write_bytes(model.SerializeToString())
    print(f"wrote {path}: obs {obs_dim}, actions {n}, seed {seed}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--card", action="store_true", help="refresh ao29_card.json from the robot assets")
    args = parser.parse_args()
    if args.card:
        make_card()
        return
    card = json.loads(CARD.read_text())
    ao29 = [(j["name"], j["default_pos"], j["kp"], j["kd"], j["effort_limit"]) for j in card["body_joints"]]
    write_tracker(HERE / "tracker_ao29.onnx", ao29, card["anchor_body"], seed=29, last_layer_scale=0.01)
    write_tracker(HERE / "tracker_other_robot.onnx", G1_JOINTS, "pelvis", seed=1, last_layer_scale=1.0)


if __name__ == "__main__":
    main()
