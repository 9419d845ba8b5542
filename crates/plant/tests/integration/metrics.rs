//! Each metric of design.md §12.4-12.5 against a hand-computed case.

use bodyhand_plant::geometry::{geodesic, FingerSet, Mat3};
use bodyhand_plant::metrics::*;
use nalgebra::{Rotation3, Vector3};

fn rot(axis: Vector3<f64>, deg: f64) -> Mat3 {
    *Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), deg.to_radians()).matrix()
}

#[test]
fn root_errors() {
    assert!((root_xy_error([1.0, 2.0, 0.9], [1.3, 2.4, 0.5]) - 0.5).abs() < 1e-12);
    let e = root_orientation_error_deg(&rot(Vector3::z(), 10.0), &rot(Vector3::z(), -20.0));
    assert!((e - 30.0).abs() < 1e-9);
}

#[test]
fn inter_wrist_rotation_offset_of_30_degrees_reads_30() {
    // Both wrists turned by a common rotation; the robot's right wrist has an extra 30°
    // about its own X axis relative to the reference.
    let common = rot(Vector3::new(0.3, -1.0, 0.2), 47.0);
    let ref_rot = [common, common * rot(Vector3::y(), 15.0)];
    let robot_rot = [common, common * rot(Vector3::y(), 15.0) * rot(Vector3::x(), 30.0)];
    let p = [[0.1, 0.2, 1.0], [0.1, -0.2, 1.0]];
    let (d, r) = inter_wrist_errors(&p, &robot_rot, &p, &ref_rot);
    assert!(d < 1e-12);
    assert!((r - 30.0).abs() < 1e-9, "{r}");
}

#[test]
fn inter_wrist_position_is_measured_in_the_left_wrist_frame() {
    // Moving the whole pair rigidly changes nothing; moving the right wrist 3 cm does.
    let rl = rot(Vector3::z(), 90.0);
    let rr = rl;
    let (d0, _) = inter_wrist_errors(&[[1.0, 1.0, 1.0], [1.0, 1.3, 1.0]], &[rl, rr], &[[0.0, 0.0, 1.0], [0.0, 0.3, 1.0]], &[rl, rr]);
    assert!(d0 < 1e-12);
    let (d1, _) = inter_wrist_errors(&[[0.0, 0.0, 1.0], [0.0, 0.3, 1.03]], &[rl, rr], &[[0.0, 0.0, 1.0], [0.0, 0.3, 1.0]], &[rl, rr]);
    assert!((d1 - 0.03).abs() < 1e-12);
}

#[test]
fn fingertip_distance_errors() {
    let mut robot = [[[0.0; 3]; 5]; 2];
    let mut human = [[[0.0; 3]; 5]; 2];
    for f in 0..5 {
        robot[0][f] = [0.0, 0.05, 0.0];
        robot[1][f] = [0.0, -0.05, 0.0]; // 10 cm apart
        human[0][f] = [0.0, 0.01, 0.0];
        human[1][f] = [0.0, -0.01, 0.0]; // 2 cm apart
    }
    let all = FingerSet { has: [[true; 5]; 2] };
    assert!((interhand_tip_error(&robot, &human, &all).unwrap() - 0.08).abs() < 1e-12);
    // Thumb-to-finger: the robot's thumb is 3 cm from every fingertip, the human's 1 cm.
    let mut r = [[[0.0; 3]; 5]; 2];
    for h in 0..2 {
        for f in 1..5 {
            r[h][f] = [0.03, 0.0, 0.0];
        }
    }
    assert!((thumb_tip_error(&r, &[[0.01; 4]; 2], &all).unwrap() - 0.02).abs() < 1e-12);

    // Three fingers a hand (thumb, index, middle): the means run over those fingers only,
    // so a ring or little finger that is not there cannot move them.
    let three = FingerSet { has: [[true, true, true, false, false]; 2] };
    let (mut robot3, mut r3) = (robot, r);
    for h in 0..2 {
        for f in 3..5 {
            robot3[h][f] = [9.0, 9.0, 9.0];
            r3[h][f] = [9.0, 9.0, 9.0];
        }
    }
    assert!((interhand_tip_error(&robot3, &human, &three).unwrap() - 0.08).abs() < 1e-12);
    assert!((thumb_tip_error(&r3, &[[0.01; 4]; 2], &three).unwrap() - 0.02).abs() < 1e-12);
    assert_eq!(three.shared().collect::<Vec<_>>(), [0, 1, 2]);
    assert_eq!(three.thumb_pairs().count(), 4);
    // A left hand with no thumb: no thumb pair on that side; the hands share the index and middle only.
    let odd = FingerSet { has: [[false, true, true, false, false], [true, true, true, true, true]] };
    assert_eq!(odd.shared().collect::<Vec<_>>(), [1, 2]);
    assert_eq!(odd.thumb_pairs().collect::<Vec<_>>(), [(1, 1), (1, 2), (1, 3), (1, 4)]);
    // No hands: N/A, never a 0.
    let none = FingerSet::default();
    assert!(none.is_empty());
    assert_eq!(interhand_tip_error(&robot, &human, &none), None);
    assert_eq!(thumb_tip_error(&r, &[[0.01; 4]; 2], &none), None);
}

#[test]
fn raw_saturation_counts_active_channels_only() {
    let u = [5.0f32, -5.0, 0.1, 9.0];
    assert_eq!(saturated_channels(&u, &[true, true, true, false]), 2);
}

#[test]
fn geodesic_is_symmetric_and_bounded() {
    let a = rot(Vector3::x(), 170.0);
    let b = rot(Vector3::x(), -170.0);
    assert!((geodesic(&a, &b).to_degrees() - 20.0).abs() < 1e-9);
}

#[test]
fn aggregation_is_motion_equal() {
    let ep = |x: f64, s: bool| EpisodeMetrics { root_xy_m: x, success: s, ..Default::default() };
    let motion_a = mean_aggregates(&[ep(1.0, true).to_aggregate(), ep(3.0, false).to_aggregate()]);
    let motion_b = mean_aggregates(&[ep(10.0, true).to_aggregate()]);
    let all = mean_aggregates(&[motion_a.clone(), motion_b]);
    assert!((motion_a.root_xy_m - 2.0).abs() < 1e-12);
    assert!((all.root_xy_m - 6.0).abs() < 1e-12);
    assert!((all.success_rate - 0.75).abs() < 1e-12);
    assert_eq!(all.episodes, 3);
}

/// A standing pose 1.6 m tall: the root at 0.9 m, head, wrists and ankles around it.
fn posture(root: [f64; 3]) -> (bodyhand_plant::geometry::RobotGeometry, bodyhand_plant::reference::FrameGeometry) {
    let at = |dx: f64, dy: f64, z: f64| [root[0] + dx, root[1] + dy, z];
    let distal = [at(0.0, 0.0, root[2] + 0.6), at(0.2, 0.25, root[2]), at(0.2, -0.25, root[2]), at(0.0, 0.1, 0.05), at(0.0, -0.1, 0.05)];
    let eye = Mat3::identity();
    let robot = bodyhand_plant::geometry::RobotGeometry {
        root_pos: root,
        root_rot: eye,
        wrist_pos: [distal[1], distal[2]],
        wrist_rot: [eye; 2],
        tips: [[[0.0; 3]; 5]; 2],
        fingers: FingerSet::default(),
        distal,
    };
    let reference = bodyhand_plant::reference::FrameGeometry {
        root_pos: root,
        root_rot: eye,
        wrist_pos: robot.wrist_pos,
        wrist_rot: [eye; 2],
        tip_targets: [[[0.0; 3]; 5]; 2],
        ref_distal: distal,
    };
    (robot, reference)
}

/// Limits are 0.15 x 1.6 m = 0.24 m; each ending is named by the first condition it
/// meets: root height, then distal height, then root position.
#[test]
fn terminations_are_named_by_their_cause() {
    use bodyhand_plant::config::{TerminationCause, TerminationConfig};
    let cfg = TerminationConfig::default();
    let h = 1.6;
    let (robot, reference) = posture([0.0, 0.0, 0.9]);
    assert_eq!(cfg.cause(&robot, &reference, h), None);
    assert!(!cfg.failed(&robot, &reference, h));

    // Pushed 0.3 m sideways, upright: the root position alone.
    let (pushed, _) = posture([0.3, 0.0, 0.9]);
    assert_eq!(cfg.cause(&pushed, &reference, h), Some(TerminationCause::RootPosition));
    // 0.2 m sideways is inside the limit, but a wrist 0.3 m low is not.
    let (mut stumbling, _) = posture([0.2, 0.0, 0.9]);
    stumbling.distal[1][2] -= 0.3;
    assert_eq!(cfg.cause(&stumbling, &reference, h), Some(TerminationCause::DistalHeight));
    // Down: the root 0.5 m low (with every distal site with it) is a root-height ending.
    let (down, _) = posture([0.0, 0.0, 0.4]);
    assert_eq!(cfg.cause(&down, &reference, h), Some(TerminationCause::RootHeight));
    assert!(cfg.failed(&down, &reference, h) && cfg.failed(&pushed, &reference, h) && cfg.failed(&stumbling, &reference, h));
    // A NaN error is no termination, as the failure test always read it.
    let (mut nan, _) = posture([0.0, 0.0, 0.9]);
    nan.root_pos[0] = f64::NAN;
    assert_eq!(cfg.cause(&nan, &reference, h), None);

    // The tracker task's training margin: 0.1 x 1.6 m = 0.16 m ends the 0.2 m drift that
    // the evaluation's limit lets through, and changes nothing else.
    let training = bodyhand_plant::tracker_task::env::TrackerTerminations { root_error_per_height: Some(0.1), ..Default::default() };
    let tests = training.plant_tests(&cfg);
    let (drifted, _) = posture([0.2, 0.0, 0.9]);
    assert_eq!(cfg.cause(&drifted, &reference, h), None);
    assert_eq!(tests.cause(&drifted, &reference, h), Some(TerminationCause::RootPosition));
    assert_eq!(tests.distal_height_error_per_height, cfg.distal_height_error_per_height);
    assert_eq!(bodyhand_plant::tracker_task::env::TrackerTerminations::default().plant_tests(&cfg), cfg);
    assert!(bodyhand_plant::tracker_task::env::TrackerTerminations { root_error_per_height: Some(0.0), ..Default::default() }
        .validate()
        .is_err());
}

#[test]
fn termination_counts_sum_over_episodes_and_serialize_by_name() {
    use bodyhand_plant::config::TerminationCause;
    let ep = |c: Option<TerminationCause>| {
        EpisodeMetrics { success: c.is_none(), fell: c.is_some(), termination: c, frames: 50, ..Default::default() }.to_aggregate()
    };
    let motion_a = mean_aggregates(&[ep(Some(TerminationCause::RootPosition)), ep(None)]);
    let motion_b = mean_aggregates(&[ep(Some(TerminationCause::RootPosition)), ep(Some(TerminationCause::RootHeight))]);
    let all = mean_aggregates(&[motion_a, motion_b]);
    assert_eq!(all.falls, 3);
    assert_eq!((all.terminations.root_position, all.terminations.root_height, all.terminations.distal_height), (2, 1, 0));
    let json = serde_json::to_value(&all).unwrap();
    assert_eq!(json["terminations"]["root_position"], 2);
    assert_eq!(json["terminations"]["root_height"], 1);
    let n: usize = TerminationCause::ALL.iter().map(|c| all.terminations.get(*c)).sum();
    assert_eq!(n, all.falls);
}
