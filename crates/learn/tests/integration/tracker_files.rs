//! The committed tracker fixtures (crates/plant/tests/data, written by
//! make_tracker_onnx.py with the PyPI onnx package, the way a PyTorch export looks):
//! they load in the deployment evaluator, their dimensions and BeyondMimic-style metadata
//! are consistent, ao29's metadata matches what bodyhand-robot reads from the robot's
//! assets, and their actions have the size each fixture was written for. (ONNX Runtime,
//! the reference implementation, checks the evaluator on them: python/tests/test_onnx.py.)

use crate::common;

use bodyhand_policy::inference::DeployedActor;
use common::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn data(name: &str) -> PathBuf {
    repo().join("crates/plant/tests/data").join(name)
}

const KEYS: [&str; 9] = [
    "joint_names",
    "default_joint_pos",
    "action_scale",
    "joint_stiffness",
    "joint_damping",
    "observation_names",
    "anchor_body_name",
    "action_offset",
    "future_offsets",
];

fn prop<'a>(actor: &'a DeployedActor, key: &str) -> &'a str {
    actor.metadata_props().iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str()).unwrap_or_else(|| panic!("no metadata '{key}'"))
}

fn floats(actor: &DeployedActor, key: &str) -> Vec<f64> {
    prop(actor, key).split(',').map(|v| v.trim().parse::<f64>().unwrap_or_else(|e| panic!("{key}: '{v}': {e}"))).collect()
}

/// Observation width from the metadata's term names (sizes as the tracker seam defines them).
fn observation_width(actor: &DeployedActor, n: usize) -> usize {
    let k = prop(actor, "future_offsets").split(',').count();
    prop(actor, "observation_names")
        .split(',')
        .map(|t| match t {
            "command" => 2 * n,
            "motion_anchor_pos_b" | "base_lin_vel" | "base_ang_vel" | "projected_gravity" => 3,
            "motion_anchor_ori_b" => 6,
            "joint_pos" | "joint_vel" | "actions" => n,
            "future_command" => k * (n + 9),
            other => panic!("unknown observation term {other}"),
        })
        .sum()
}

fn check_common(actor: &DeployedActor) -> Vec<String> {
    assert_eq!((actor.input_name(), actor.output_name()), ("obs", "actions"));
    let keys: Vec<&str> = actor.metadata_props().iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(keys, KEYS);
    assert!(actor.metadata.is_null(), "not a bodyhand export, so no 'bodyhand' JSON");
    let names: Vec<String> = prop(actor, "joint_names").split(',').map(str::to_string).collect();
    let n = names.len();
    assert_eq!(actor.action_dim, n);
    for key in ["default_joint_pos", "action_scale", "joint_stiffness", "joint_damping"] {
        assert_eq!(floats(actor, key).len(), n, "{key}");
    }
    assert_eq!(
        prop(actor, "observation_names"),
        "command,motion_anchor_pos_b,motion_anchor_ori_b,base_ang_vel,projected_gravity,joint_pos,joint_vel,actions,future_command"
    );
    assert_eq!(prop(actor, "future_offsets"), "3,6,9");
    assert_eq!((prop(actor, "anchor_body_name"), prop(actor, "action_offset")), ("pelvis", "reference"));
    assert_eq!(actor.obs_dim, observation_width(actor, n));
    names
}

/// The largest |action| over 100 seeded observations in [-2, 2].
fn action_peak(actor: &DeployedActor, seed: u64) -> f32 {
    let rows = 100;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let obs: Vec<f32> = (0..rows * actor.obs_dim).map(|_| rng.gen_range(-2.0f32..2.0)).collect();
    let deployed = deployed_run(actor, &obs);
    assert!(deployed.iter().all(|a| a.is_finite()), "non-finite actions");
    deployed.iter().fold(0.0f32, |m, a| m.max(a.abs()))
}

#[test]
fn ao29_tracker_fixture_loads_and_matches_the_robot() {
    let path = data("tracker_ao29.onnx");
    let actor = DeployedActor::load(&path).unwrap();
    assert_eq!((actor.obs_dim, actor.action_dim), (274, 29));
    let names = check_common(&actor);

    // The card the script read agrees with bodyhand-robot's reading of the assets.
    let robot = bodyhand_robot::Robot::load(repo().join("assets/robots/ao29/ao29.toml")).unwrap();
    let robot_names: Vec<&str> = robot.body_joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, robot_names, "joint_names must be ao29's body joints in profile order");
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    for (key, want) in [
        ("default_joint_pos", robot.body_joints.iter().map(|j| j.default_pos).collect::<Vec<_>>()),
        ("joint_stiffness", robot.body_joints.iter().map(|j| j.kp).collect()),
        ("joint_damping", robot.body_joints.iter().map(|j| j.kd).collect()),
        ("action_scale", robot.body_joints.iter().map(|j| j.action_scale).collect()),
    ] {
        let got = floats(&actor, key);
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(close(*g, *w), "{key}[{}] ({}) = {g}, bodyhand-robot reads {w}", i, names[i]);
        }
    }

    let peak = action_peak(&actor, 29);
    // Last layer scaled by 0.01: the untrained tracker stays near the reference, but
    // its actions are not zero.
    assert!(peak > 1e-3 && peak < 0.05, "ao29 tracker actions up to {peak}");
}

#[test]
fn other_robot_tracker_fixture_loads_and_names_no_ao29_joint() {
    let path = data("tracker_other_robot.onnx");
    let actor = DeployedActor::load(&path).unwrap();
    // Same dimensions as ao29's tracker: only the joint names tell them apart.
    assert_eq!((actor.obs_dim, actor.action_dim), (274, 29));
    let names = check_common(&actor);
    assert_eq!(names[0], "left_hip_pitch_joint");
    let robot = bodyhand_robot::Robot::load(repo().join("assets/robots/ao29/ao29.toml")).unwrap();
    let foreign: Vec<&String> = names.iter().filter(|n| !robot.body_joints.iter().any(|j| &j.name == *n)).collect();
    assert_eq!(foreign.len(), names.len(), "every joint name is foreign to ao29");
    let peak = action_peak(&actor, 1);
    assert!(peak > 0.1, "actions up to {peak}");
}
