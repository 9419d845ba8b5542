//! The profile loader against its MJCF: the bundled robot, a second differently shaped
//! robot written here, and one clear error per kind of mistake.

use bodyhand_robot::{hold_pose_check, standing_height, Robot};
use std::path::{Path, PathBuf};

fn ao29() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/ao29/ao29.toml")
}

/// A small humanoid without hands: 2 legs × 3 joints and 2 arms × 2 joints.
const MINI_MJCF: &str = include_str!("../mini.xml");

fn mini_profile(legs: &str) -> String {
    include_str!("../mini.toml").replace(MINI_LEGS, legs)
}
const MINI_LEGS: &str = r#""lhip", "lknee", "lankle", "rhip", "rknee", "rankle""#;

fn write_mini(dir: &Path, profile: &str) -> PathBuf {
    std::fs::write(dir.join("mini.xml"), MINI_MJCF).unwrap();
    let p = dir.join("mini.toml");
    std::fs::write(&p, profile).unwrap();
    p
}

#[test]
fn ao29_has_29_body_and_32_hand_dofs() {
    let r = Robot::load(ao29()).unwrap();
    assert_eq!(r.body_joints.len(), 29);
    assert_eq!(r.hand_joints.len(), 32);
    assert_eq!(r.hands.len(), 2);
    let sizes: Vec<_> = r.groups.iter().map(|g| (g.name.as_str(), g.range.len())).collect();
    assert_eq!(sizes, [("legs", 12), ("waist", 1), ("head", 2), ("arms", 14), ("left_hand", 16), ("right_hand", 16)]);
    // Kp = armature·ω², ω = 2π·10 Hz; action scale = 0.25·effort/Kp.
    let knee = r.body_joints.iter().find(|j| j.name == "l_knee").unwrap();
    let w = 2.0 * std::f64::consts::PI * 10.0;
    let arm = r.model.dof_armature()[knee.dof_adr];
    assert!((knee.kp - arm * w * w).abs() < 1e-3, "kp {}", knee.kp);
    assert!((knee.kd - 4.0 * arm * w).abs() < 1e-3, "kd {}", knee.kd);
    assert!((knee.action_scale - 0.25 * knee.effort_limit / knee.kp).abs() < 1e-12);
    let mass = r.total_mass();
    assert!((45.0..55.0).contains(&mass), "mass {mass}");
    let h = standing_height(&r);
    assert!((1.5..1.7).contains(&h), "height {h}");
}

#[test]
fn ao29_stands_on_pd_alone_for_5_seconds() {
    let r = Robot::load(ao29()).unwrap();
    let c = hold_pose_check(&r, 5.0);
    assert!(c.stayed_standing && c.pelvis_drift_m < 0.05, "{c:?}");
}

#[test]
fn second_robot_without_hands_loads_through_its_profile() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_mini(dir.path(), &mini_profile(MINI_LEGS));
    let r = Robot::load(&p).unwrap();
    assert_eq!(r.body_joints.len(), 12);
    assert_eq!(r.hand_joints.len(), 0);
    assert!(r.hands.is_empty());
    assert_eq!(r.effectors.len(), 3);
    let elbow = r.body_joints.iter().find(|j| j.name == "lelbow").unwrap();
    assert_eq!(elbow.default_pos, -0.3);
    assert_eq!(elbow.kp, 20.0);
    assert_eq!(elbow.range, [-2.5, 0.0]);
}

fn load_err(profile: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = write_mini(dir.path(), profile);
    let e = Robot::load(&p).unwrap_err().to_string();
    assert!(!e.contains('\n'), "error must be one line: {e}");
    assert!(e.contains("mini.toml"), "error must name the file: {e}");
    e
}

#[test]
fn unknown_joint_is_named() {
    let e = load_err(&mini_profile(r#""lhip", "lknee", "l_toe", "rhip", "rknee", "rankle""#));
    assert!(e.contains("joint 'l_toe' does not exist"), "{e}");
}

#[test]
fn overlapping_groups_are_named() {
    let e = load_err(&mini_profile(r#""lhip", "lknee", "lankle", "rhip", "rknee", "rankle", "lelbow""#));
    assert!(e.contains("'lelbow' is in two groups"), "{e}");
}

#[test]
fn unknown_site_keyframe_and_bad_toml_are_named() {
    let e = load_err(&mini_profile(MINI_LEGS).replace("lhand_site", "no_such_site"));
    assert!(e.contains("'no_such_site' does not exist"), "{e}");
    let e = load_err(&mini_profile(MINI_LEGS).replace("\"stand\"", "\"crouch\""));
    assert!(e.contains("keyframe 'crouch'"), "{e}");
    let e = load_err(&mini_profile(MINI_LEGS).replace("kind = \"body\"\nresidual_bound = 0.2", "kind = \"torso\"\nresidual_bound = 0.2"));
    assert!(e.contains("invalid profile TOML"), "{e}");
    let e = load_err(&mini_profile(MINI_LEGS).replace("mjcf = \"mini.xml\"", "mjcf = \"gone.xml\""));
    assert!(e.contains("gone.xml") && e.contains("not found"), "{e}");
}

#[test]
fn pd_rule_mismatch_is_reported_and_apply_rewrites_gains() {
    // mini's gains do not follow armature·ω²; a [pd] section must catch that...
    let pd = "\n[pd]\nnatural_frequency_hz = 10.0\ndamping_ratio = 2.0\n";
    let with_pd = mini_profile(MINI_LEGS).replacen("\n[[group]]", &format!("{pd}\n[[group]]"), 1);
    let e = load_err(&with_pd);
    assert!(e.contains("[pd] rule gives"), "{e}");
    // ...and `apply = true` rewrites them from the rule.
    let dir = tempfile::tempdir().unwrap();
    let p = write_mini(dir.path(), &with_pd.replace("damping_ratio = 2.0\n", "damping_ratio = 2.0\napply = true\n"));
    let r = Robot::load(&p).unwrap();
    let w = 2.0 * std::f64::consts::PI * 10.0;
    let hip = &r.body_joints[0];
    assert!((hip.kp - 0.05 * w * w).abs() < 1e-9);
    assert!((r.model.actuator_gainprm()[hip.actuator_id][0] - hip.kp).abs() < 1e-9);
}
