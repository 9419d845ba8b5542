//! Ordinary MJCF conventions through the profile alone: effort limits on the joint
//! (`actuatorfrcrange`), keyframes in a scene file, a default pose in the profile,
//! out-of-range home poses, gain policies and body+offset frames.

use bodyhand_robot::Robot;
use std::path::{Path, PathBuf};

const MINI_MJCF: &str = include_str!("../mini.xml");
const MINI_PROFILE: &str = include_str!("../mini.toml");

fn write(dir: &Path, xml: &str, profile: &str) -> PathBuf {
    std::fs::write(dir.join("mini.xml"), xml).unwrap();
    let p = dir.join("mini.toml");
    std::fs::write(&p, profile).unwrap();
    p
}

fn load(xml: &str, profile: &str) -> Result<Robot, String> {
    let dir = tempfile::tempdir().unwrap();
    Robot::load(write(dir.path(), xml, profile)).map_err(|e| e.to_string())
}

fn one_line(e: String) -> String {
    assert!(!e.contains('\n'), "error must be one line: {e}");
    assert!(e.contains("mini.toml"), "error must name the profile: {e}");
    e
}

/// mini.xml with effort limits on the joints (actuatorfrcrange) instead of the actuators.
fn frcrange_only_xml() -> String {
    let mut xml = MINI_MJCF.to_string();
    for (j, f) in [("hip", 60), ("knee", 60), ("ankle", 30), ("shoulder", 10), ("shoulder_roll", 10), ("elbow", 10)] {
        for s in ["l", "r"] {
            xml = xml.replace(&format!("<joint name=\"{s}{j}\" "), &format!("<joint name=\"{s}{j}\" actuatorfrcrange=\"-{f} {f}\" "));
        }
    }
    xml.replace(" forcerange=\"-60 60\"", "").replace(" forcerange=\"-30 30\"", "").replace(" forcerange=\"-10 10\"", "")
}

#[test]
fn actuatorfrcrange_only_effort_limits_load() {
    let xml = frcrange_only_xml();
    assert!(!xml.contains(" forcerange"));
    let r = load(&xml, MINI_PROFILE).unwrap();
    let hip = r.body_joints.iter().find(|j| j.name == "lhip").unwrap();
    assert_eq!(hip.effort_limit, 60.0);
    assert!((hip.action_scale - 0.25 * 60.0 / 50.0).abs() < 1e-12);
    let ankle = r.body_joints.iter().find(|j| j.name == "rankle").unwrap();
    assert_eq!(ankle.effort_limit, 30.0);
}

#[test]
fn a_joint_without_any_effort_limit_is_named() {
    let xml = MINI_MJCF.replacen(
        "<position joint=\"lknee\" kp=\"50\" kv=\"2\" forcerange=\"-60 60\"/>",
        "<position joint=\"lknee\" kp=\"50\" kv=\"2\"/>",
        1,
    );
    let e = one_line(load(&xml, MINI_PROFILE).unwrap_err());
    assert!(e.contains("'lknee'") && e.contains("actuatorfrcrange"), "{e}");
}

#[test]
fn out_of_range_keyframe_is_refused_with_one_line_naming_the_joint() {
    // the keyframe bends the left elbow to +0.3, its range is [-2.5, 0]
    let xml = MINI_MJCF.replace("0 0.1 -0.3  0 -0.1 -0.3\"", "0 0.1 0.3  0 -0.1 -0.3\"");
    let e = one_line(load(&xml, MINI_PROFILE).unwrap_err());
    assert!(e.contains("'lelbow'") && e.contains("outside its range") && e.contains("keyframe 'stand'"), "{e}");
    // a default pose in the profile repairs it without touching the MJCF
    let fixed =
        MINI_PROFILE.replace("default_keyframe = \"stand\"\n", "default_keyframe = \"stand\"\n\n[robot.default_pose]\nlelbow = -0.3\n");
    let r = load(&xml, &fixed).unwrap();
    let elbow = r.body_joints.iter().find(|j| j.name == "lelbow").unwrap();
    assert_eq!(elbow.default_pos, -0.3);
    // with the pose overridden, make_data commands the default pose itself
    assert!(r.default_keyframe.is_none());
    let d = r.make_data();
    assert_eq!(d.ctrl()[elbow.actuator_id], -0.3);
    assert_eq!(d.qpos()[elbow.qpos_adr], -0.3);
}

#[test]
fn keyframe_in_a_scene_file_is_found_through_keyframe_file_or_the_scene() {
    let dir = tempfile::tempdir().unwrap();
    // the robot file has no keyframe; the scene that includes it has one
    let (robot_xml, key) = MINI_MJCF.split_once("  <keyframe>").unwrap();
    let robot_xml = format!("{robot_xml}</mujoco>\n");
    let key = key.split_once("</keyframe>").unwrap().0.replace("0 0.1 -0.3  0 -0.1 -0.3", "0 0.2 -0.4  0 -0.2 -0.4");
    let scene = format!("<mujoco model=\"mini scene\">\n  <include file=\"mini.xml\"/>\n  <keyframe>{key}</keyframe>\n</mujoco>\n");
    std::fs::write(dir.path().join("scene.xml"), &scene).unwrap();
    let p = write(dir.path(), &robot_xml, MINI_PROFILE);
    let e = one_line(Robot::load(&p).unwrap_err().to_string());
    assert!(e.contains("keyframe 'stand' does not exist") && e.contains("keyframe_file"), "{e}");
    // keyframe_file names the scene: its keyframe is mapped by joint name
    let with_file = MINI_PROFILE.replace("default_keyframe = \"stand\"\n", "default_keyframe = \"stand\"\nkeyframe_file = \"scene.xml\"\n");
    std::fs::write(&p, &with_file).unwrap();
    let r = Robot::load(&p).unwrap();
    let elbow = r.body_joints.iter().find(|j| j.name == "lelbow").unwrap();
    assert_eq!(elbow.default_pos, -0.4);
    // or the profile points at the scene itself
    std::fs::write(&p, MINI_PROFILE.replace("mjcf = \"mini.xml\"", "mjcf = \"scene.xml\"")).unwrap();
    let r = Robot::load(&p).unwrap();
    assert_eq!(r.body_joints.iter().find(|j| j.name == "lshoulder_roll").unwrap().default_pos, 0.2);
}

#[test]
fn gain_policies_check_apply_and_keep() {
    let pd = |body: &str| MINI_PROFILE.replacen("\n[[group]]", &format!("\n[pd]\n{body}\n\n[[group]]"), 1);
    // check (the default policy of a [pd] with a rule) refuses mini's gains
    let e = one_line(load(MINI_MJCF, &pd("natural_frequency_hz = 10.0\ndamping_ratio = 2.0")).unwrap_err());
    assert!(e.contains("[pd] rule gives") && e.contains("policy"), "{e}");
    // apply rewrites them; the action scale follows the new Kp
    let r = load(MINI_MJCF, &pd("natural_frequency_hz = 10.0\ndamping_ratio = 2.0\npolicy = \"apply\"")).unwrap();
    let w = 2.0 * std::f64::consts::PI * 10.0;
    let hip = &r.body_joints[0];
    assert!((hip.kp - 0.05 * w * w).abs() < 1e-9);
    assert!((hip.action_scale - 0.25 * 60.0 / hip.kp).abs() < 1e-12);
    // keep uses the MJCF's gains and needs no rule
    let r = load(MINI_MJCF, &pd("policy = \"keep\"")).unwrap();
    assert_eq!(r.body_joints[0].kp, 50.0);
    assert!((r.body_joints[0].action_scale - 0.25 * 60.0 / 50.0).abs() < 1e-12);
    // check without a rule is a one-line error
    let e = one_line(load(MINI_MJCF, &pd("policy = \"check\"")).unwrap_err());
    assert!(e.contains("natural_frequency_hz"), "{e}");
}

#[test]
fn body_plus_offset_effectors_become_sites_at_that_point() {
    let profile = MINI_PROFILE
        .replace("site = \"lhand_site\"", "site = { body = \"lfore\", offset = [0.0, 0.0, -0.2] }")
        .replace("site = \"base_site\"", "site = { body = \"base\" }");
    let r = load(MINI_MJCF, &profile).unwrap();
    let reference = load(MINI_MJCF, MINI_PROFILE).unwrap();
    let (d, dref) = (r.make_data(), reference.make_data());
    for name in ["left_wrist", "root"] {
        let (e, eref) = (r.effector(name).unwrap(), reference.effector(name).unwrap());
        assert_eq!(e.body_id, eref.body_id, "{name}");
        let (p, pref) = (d.site_xpos()[e.site_id], dref.site_xpos()[eref.site_id]);
        for k in 0..3 {
            assert!((p[k] - pref[k]).abs() < 1e-12, "{name}: {p:?} vs {pref:?}");
        }
    }
    // a frame on a body that does not exist is named
    let e = one_line(
        load(MINI_MJCF, &MINI_PROFILE.replace("site = \"lhand_site\"", "site = { body = \"lpaw\", offset = [0.0, 0.0, -0.2] }"))
            .unwrap_err(),
    );
    assert!(e.contains("body 'lpaw'"), "{e}");
}

#[test]
fn profile_self_collision_settings_resolve_body_names() {
    let profile = format!("{MINI_PROFILE}\n[contacts]\nself_collision_depth_m = 0.02\nexclude_pairs = [[\"lfore\", \"lleg\"]]\n");
    let r = load(MINI_MJCF, &profile).unwrap();
    assert_eq!(r.contacts.self_collision_depth_m, Some(0.02));
    let (a, b) = r.contacts.excluded_body_pairs[0];
    assert!(r.contacts.excludes(b, a));
    let e = one_line(load(MINI_MJCF, &profile.replace("\"lleg\"]]", "\"lthigh\"]]")).unwrap_err());
    assert!(e.contains("'lthigh'"), "{e}");
}
