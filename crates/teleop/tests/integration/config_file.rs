//! The shipped configs/teleop.toml parses, matches the built-in defaults outside the
//! robot-specific rate table, and fits the bundled robot; bad values are one-line errors.

use bodyhand_robot::Robot;
use bodyhand_teleop::config::TeleopConfig;
use bodyhand_teleop::safety::SafetyFilter;
use bodyhand_teleop::CONTROL_DT;
use std::path::Path;

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

#[test]
fn shipped_config_is_the_default_plus_ao29_rates() {
    let cfg = TeleopConfig::load(&Path::new(ROOT).join("configs/teleop.toml")).unwrap();
    let mut d = TeleopConfig::default();
    d.safety.group_rate_rad_per_s = cfg.safety.group_rate_rad_per_s.clone();
    assert_eq!(cfg, d);
    let robot = Robot::load(Path::new(ROOT).join("assets/robots/ao29/ao29.toml")).unwrap();
    let f = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    assert!((f.max_step()[0] - 10.0 * CONTROL_DT).abs() < 1e-15);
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
