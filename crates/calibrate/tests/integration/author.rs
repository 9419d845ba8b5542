//! `calibrate author`: the pairs fitted by limb directions for ao29 calibrate like the
//! bundled, hand-authored ones.

use bodyhand_calibrate::{author_pairs, calibrate, Mode, PairSet};
use bodyhand_robot::Robot;
use std::path::Path;

#[test]
fn authored_ao29_pairs_calibrate_within_5_percent_of_the_bundled_ones() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let robot = Robot::load(root.join("assets/robots/ao29/ao29.toml")).unwrap();
    let bundled_path = root.join("assets/calibration/ao29_pairs.json");
    let bundled = calibrate(&robot, &PairSet::load(&bundled_path).unwrap(), Mode::Triaxial, &bundled_path).unwrap();
    let (pairs, fits) = author_pairs(&robot).unwrap();
    assert_eq!(pairs.poses.len(), 7);
    let names: Vec<&str> = pairs.poses.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["t-pose", "a-pose", "arms-forward", "arms-up", "squat", "hands-together", "side-reach"]);
    // every robot pose is within limits and stands on its soles
    for (p, f) in pairs.poses.iter().zip(&fits) {
        p.robot.qpos(&robot).unwrap_or_else(|e| panic!("{}: {e}", p.name));
        assert!(f.root_height_m > 0.3, "{}: {f:?}", p.name);
        eprintln!("{f:?}");
    }
    let authored = calibrate(&robot, &pairs, Mode::Triaxial, Path::new("authored")).unwrap();
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    assert!(
        rel(authored.root.height_ratio, bundled.root.height_ratio) < 0.05,
        "{} vs {}",
        authored.root.height_ratio,
        bundled.root.height_ratio
    );
    for (a, b) in authored.effectors.iter().zip(&bundled.effectors) {
        assert_eq!(a.name, b.name);
        eprintln!("{} authored {:?} bundled {:?}", a.name, a.scale, b.scale);
        for k in 0..3 {
            // 5% of the scale; a scale near zero (the head's lateral one: ao29 cannot lean
            // sideways, so it is barely identified) is held to 5% of a unit scale
            let err = if b.scale[k].abs() >= 0.1 { rel(a.scale[k], b.scale[k]) } else { (a.scale[k] - b.scale[k]).abs() };
            assert!(err < 0.05, "{} scale[{k}]: authored {:.4} vs bundled {:.4}", a.name, a.scale[k], b.scale[k]);
        }
    }
}
