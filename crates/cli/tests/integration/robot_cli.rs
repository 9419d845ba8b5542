//! `bodyhand robot info|check` as a user runs them: exit codes, JSON, one-line errors.

use crate::common;
use common::bodyhand;

#[test]
fn robot_info_json_reports_ao29_layout() {
    let out = bodyhand().args(["robot", "info", "--robot", "assets/robots/ao29/ao29.toml", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["body_dofs"], 29);
    assert_eq!(v["hand_dofs"], 32);
    assert_eq!(v["nu"], 61);
    assert!(v["mj_step_1000_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn robot_info_on_a_second_robot_needs_no_code_change() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("mini.xml"), include_str!("../../../robot/tests/mini.xml")).unwrap();
    std::fs::write(dir.path().join("mini.toml"), include_str!("../../../robot/tests/mini.toml")).unwrap();
    let p = dir.path().join("mini.toml");
    let out = bodyhand().args(["robot", "info", "--robot", p.to_str().unwrap(), "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["body_dofs"], 12);
    assert_eq!(v["hand_dofs"], 0);
    assert_eq!(v["groups"]["legs"], 6);
}

#[test]
fn bad_profile_fails_with_one_line_naming_joint_and_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("mini.xml"), include_str!("../../../robot/tests/mini.xml")).unwrap();
    let bad = include_str!("../../../robot/tests/mini.toml").replace("\"lknee\"", "\"l_kneee\"");
    std::fs::write(dir.path().join("mini.toml"), bad).unwrap();
    let p = dir.path().join("mini.toml");
    let out = bodyhand().args(["robot", "info", "--robot", p.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<_> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains("l_kneee") && lines[0].contains("mini.toml"), "{err}");
    assert!(out.stdout.is_empty());
}

#[test]
fn robot_check_stays_standing() {
    let out = bodyhand().args(["robot", "check", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["stayed_standing"], true);
    assert!(v["pelvis_drift_m"].as_f64().unwrap() < 0.05);
}
