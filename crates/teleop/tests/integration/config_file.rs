//! The shipped configs/teleop.toml parses, is the built-in default (the rate limits per
//! joint group live in the robot profile, which a config's table overrides), and fits the
//! bundled robot; bad values are one-line errors.

use bodyhand_robot::Robot;
use bodyhand_teleop::config::TeleopConfig;
use bodyhand_teleop::safety::{SafetyConfig, SafetyFilter};
use bodyhand_teleop::CONTROL_DT;
use std::path::Path;

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

#[test]
fn shipped_config_is_the_default_and_rates_come_from_the_profile() {
    let cfg = TeleopConfig::load(&Path::new(ROOT).join("configs/teleop.toml")).unwrap();
    assert_eq!(cfg, TeleopConfig::default());
    let robot = Robot::load(Path::new(ROOT).join("assets/robots/ao29/ao29.toml")).unwrap();
    let f = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    let nb = robot.body_joints.len();
    for g in &robot.groups {
        let offset = if g.kind == bodyhand_robot::GroupKind::Body { 0 } else { nb };
        let rate = g.max_rate_rad_per_s.expect("ao29's profile gives every group a rate");
        for i in g.range.clone() {
            assert!((f.max_step()[offset + i] - rate * CONTROL_DT).abs() < 1e-15, "group {}", g.name);
        }
    }
    // A config's table wins for the groups it names; the others keep the profile's rate.
    let mut over = SafetyConfig::default();
    over.group_rate_rad_per_s.insert("legs".into(), 2.0);
    let f = SafetyFilter::from_robot(&robot, CONTROL_DT, &over).unwrap();
    let legs = robot.group("legs").unwrap().range.clone();
    let arms = robot.group("arms").unwrap().range.clone();
    assert!((f.max_step()[legs.start] - 2.0 * CONTROL_DT).abs() < 1e-15);
    assert!((f.max_step()[arms.start] - 10.0 * CONTROL_DT).abs() < 1e-15);
    // Without a profile rate, a group moves at the config's default rate.
    let mut bare = Robot::load(Path::new(ROOT).join("assets/robots/ao29/ao29.toml")).unwrap();
    bare.groups.iter_mut().for_each(|g| g.max_rate_rad_per_s = None);
    let f = SafetyFilter::from_robot(&bare, CONTROL_DT, &SafetyConfig::default()).unwrap();
    assert!(f.max_step().iter().all(|s| (s - SafetyConfig::default().default_rate_rad_per_s * CONTROL_DT).abs() < 1e-15));
}

#[test]
fn bad_configs_are_rejected_with_one_line() {
    for (text, needle) in [
        ("[link]\nlost_after_s = 0.05\n", "lost_after_s"),
        ("[buffer]\nlag_s = -1.0\n", "lag_s"),
        ("[safety]\nhold_blend_s = 0.0\n", "hold_blend_s"),
        ("[link]\nstale_afer_s = 0.2\n", "stale_afer_s"),
    ] {
        let e = TeleopConfig::parse(text).unwrap_err().to_string();
        assert!(e.contains(needle) && !e.contains('\n'), "{e}");
    }
    let robot = Robot::load(Path::new(ROOT).join("assets/robots/ao29/ao29.toml")).unwrap();
    let cfg = TeleopConfig::parse("[safety.group_rate_rad_per_s]\ntail = 1.0\n").unwrap();
    let e = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap_err();
    assert!(matches!(&e, bodyhand_teleop::SafetyError::UnknownGroup { group, .. } if group == "tail"), "{e}");
}
