//! BVH reader/writer: round trip, forward kinematics, and one test per kind of malformed
//! input (a clear error with line and column, never a panic).

use bodyhand_motion::bvh::generate::soma_test_clip;
use bodyhand_motion::bvh::{Bvh, BvhJoint, Channel, Fk};
use nalgebra::Vector3;

fn max_position_error(a: &Bvh, b: &Bvh) -> f64 {
    assert_eq!(a.joints.len(), b.joints.len());
    assert_eq!(a.num_frames(), b.num_frames());
    let (mut fa, mut fb) = (Fk::new(a), Fk::new(b));
    let mut worst = 0.0f64;
    for f in 0..a.num_frames() {
        fa.frame(f);
        fb.frame(f);
        for j in 0..a.joints.len() {
            worst = worst.max((fa.frames.pos[j] - fb.frames.pos[j]).norm());
            if let (Some(x), Some(y)) = (fa.end_site(j), fb.end_site(j)) {
                worst = worst.max((x - y).norm());
            }
        }
    }
    worst
}

#[test]
fn write_read_round_trip_keeps_world_positions_within_a_tenth_of_a_millimetre() {
    let bvh = soma_test_clip(77, 600, 120.0, 7);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip.bvh");
    bvh.save(&path).unwrap();
    let back = Bvh::load(&path).unwrap();
    assert_eq!(back.joints.iter().map(|j| &j.name).collect::<Vec<_>>(), bvh.joints.iter().map(|j| &j.name).collect::<Vec<_>>());
    assert_eq!(back.frame_time, bvh.frame_time);
    let err_cm = max_position_error(&bvh, &back);
    assert!(err_cm * 10.0 < 0.1, "max error {} mm", err_cm * 10.0);
}

#[test]
fn six_channel_joint_mid_chain_and_any_channel_order() {
    // Root with channels in an unusual order, a 6-channel joint in the middle of a chain,
    // and XYZ / YXZ rotation orders.
    let text = "HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 6 Zrotation Xposition Yposition Zposition Yrotation Xrotation\n JOINT B\n {\n  OFFSET 1 0 0\n  CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation\n  JOINT C\n  {\n   OFFSET 1 0 0\n   CHANNELS 3 Yrotation Xrotation Zrotation\n   End Site\n   {\n    OFFSET 0 2 0\n   }\n  }\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.01\n90 5 0 0 0 0   0 3 0 0 0 0   0 0 90\n";
    let bvh = Bvh::parse(text.as_bytes()).unwrap();
    assert_eq!(bvh.num_channels(), 15);
    assert_eq!(bvh.joints[1].first_channel, 6);
    let mut fk = Fk::new(&bvh);
    fk.frame(0);
    // A at (5,0,0) turned +90 about Z; B's local translation is the channel value (0,3,0)
    // (position channels replace the offset) -> world (5,0,0) + Rz90 (0,3,0) = (2,0,0).
    let b = fk.frames.pos[1];
    assert!((b - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-12, "{b:?}");
    // C: B + Rz90 (1,0,0) = (2,1,0); its End Site: Rz90 * Rz90 (0,2,0) = (0,-2,0).
    assert!((fk.frames.pos[2] - Vector3::new(2.0, 1.0, 0.0)).norm() < 1e-12);
    assert!((fk.end_site(2).unwrap() - Vector3::new(2.0, -1.0, 0.0)).norm() < 1e-12);
}

#[test]
fn intrinsic_euler_composition_follows_channel_order() {
    let make = |order: [Channel; 3], vals: [f64; 3]| {
        let j = vec![
            BvhJoint::new("R", None, [0.0; 3], order.to_vec()),
            BvhJoint::new("T", Some(0), [1.0, 0.0, 0.0], vec![]).with_end_site([0.0; 3]),
        ];
        Bvh::new(j, 0.1, vals.to_vec()).unwrap()
    };
    // Z then X: Rz(90) * Rx(90) applied to (1,0,0): Rx keeps x, Rz turns it to +y.
    let zx = make([Channel::Zrotation, Channel::Xrotation, Channel::Yrotation], [90.0, 90.0, 0.0]);
    let mut fk = Fk::new(&zx);
    fk.frame(0);
    assert!((fk.frames.pos[1] - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    // X then Z: Rx(90) * Rz(90) (1,0,0) = Rx(90) (0,1,0) = (0,0,1).
    let xz = make([Channel::Xrotation, Channel::Zrotation, Channel::Yrotation], [90.0, 90.0, 0.0]);
    let mut fk = Fk::new(&xz);
    fk.frame(0);
    assert!((fk.frames.pos[1] - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
}

const GOOD: &str = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\tJOINT Leg\n\t{\n\t\tOFFSET 0 -1 0\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 -1 0\n\t\t}\n\t}\n}\nMOTION\nFrames: 2\nFrame Time: 0.0083333\n0 1 0 0 0 0 0 0 0\n0 1 0 0 0 0 10 0 0\n";

fn parse_err(text: &str) -> String {
    let e = Bvh::parse(text.as_bytes()).expect_err("malformed input must be rejected");
    e.to_string()
}

#[test]
fn the_good_fixture_parses() {
    let b = Bvh::parse(GOOD.as_bytes()).unwrap();
    assert_eq!(b.num_frames(), 2);
    assert_eq!(b.joints[1].end_site, Some([0.0, -1.0, 0.0]));
}

#[test]
fn truncated_motion() {
    let text = GOOD.replace("Frames: 2", "Frames: 5");
    let e = parse_err(&text);
    assert!(e.contains("truncated MOTION") && e.contains("only 2 frame lines"), "{e}");
    // Cut in the middle of the hierarchy, too.
    let e = parse_err(&GOOD[..60]);
    assert!(e.starts_with("line "), "{e}");
}

#[test]
fn channel_count_mismatch() {
    let e = parse_err(&GOOD.replace("0 1 0 0 0 0 10 0 0", "0 1 0 0 0 0 10 0"));
    assert!(e.contains("line 20") && e.contains("8 values") && e.contains("9 channels"), "{e}");
    let e = parse_err(&GOOD.replace("0 1 0 0 0 0 10 0 0", "0 1 0 0 0 0 10 0 0 4"));
    assert!(e.contains("line 20") && e.contains("10 values"), "{e}");
}

#[test]
fn non_numeric_value() {
    let e = parse_err(&GOOD.replace("0 1 0 0 0 0 10 0 0", "0 1 0 0 abc 0 10 0 0"));
    assert_eq!(e, "line 20, column 9: \"abc\" is not a finite number");
    let e = parse_err(&GOOD.replace("OFFSET 0 -1 0\n\t\tCHANNELS", "OFFSET 0 x1 0\n\t\tCHANNELS"));
    assert!(e.contains("line 8") && e.contains("OFFSET value"), "{e}");
}

#[test]
fn nan_and_infinity() {
    for bad in ["nan", "NaN", "inf", "-inf", "1e400"] {
        let e = parse_err(&GOOD.replace("0 1 0 0 0 0 10 0 0", &format!("0 1 0 0 0 0 {bad} 0 0")));
        assert!(e.contains("line 20, column 13") && e.contains("not a finite number"), "{bad}: {e}");
    }
}

#[test]
fn missing_root() {
    let e = parse_err(&GOOD.replace("ROOT Hips", "JOINT Hips"));
    assert!(e.contains("line 2, column 1") && e.contains("missing ROOT"), "{e}");
    let e = parse_err("HIERARCHY\n");
    assert!(e.contains("expected ROOT"), "{e}");
}

#[test]
fn absurdly_deep_hierarchy() {
    let mut t = String::from("HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n");
    for k in 1..10_000 {
        t.push_str(&format!("JOINT J{k}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"));
    }
    let e = parse_err(&t);
    assert!(e.contains("deeper than 256"), "{e}");
}

#[test]
fn zero_frames() {
    let text = GOOD.replace("Frames: 2", "Frames: 0");
    let e = parse_err(&text[..text.find("Frame Time").unwrap()]);
    assert!(e.contains("zero frames"), "{e}");
}

#[test]
fn structural_errors_are_named() {
    for (bad, needle) in [
        (GOOD.replace("CHANNELS 3 Zrotation", "CHANNELS 3 Wrotation"), "unknown channel \"Wrotation\""),
        (GOOD.replace("JOINT Leg", "JOINT Hips"), "appears twice"),
        (GOOD.replace("Frame Time: 0.0083333", "Frame Time: -1"), "must be positive"),
        (GOOD.replace("MOTION\n", ""), "expected MOTION"),
        (GOOD.replace("\t}\n}\nMOTION", "\t}\nMOTION"), "before the hierarchy is closed"),
        (GOOD.replace("0 1 0 0 0 0 10 0 0\n", "0 1 0 0 0 0 10 0 0\n1 1 1 1 1 1 1 1 1\n"), "more frame lines"),
    ] {
        let e = parse_err(&bad);
        assert!(e.contains(needle) && e.starts_with("line "), "{needle}: {e}");
    }
}

#[test]
fn load_error_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.bvh");
    std::fs::write(&p, GOOD.replace("Frames: 2", "Frames: 3")).unwrap();
    let e = Bvh::load(&p).unwrap_err().to_string();
    assert!(e.starts_with(&p.display().to_string()) && e.contains("truncated"), "{e}");
}

#[test]
fn cut_or_corrupted_files_never_panic() {
    let text = soma_test_clip(60, 3, 120.0, 1).to_bvh_string();
    let bytes = text.as_bytes();
    for cut in (0..bytes.len()).step_by(97) {
        let _ = Bvh::parse(&bytes[..cut]);
    }
    let mut state = 0x9E3779B97F4A7C15u64;
    for _ in 0..300 {
        let mut b = bytes.to_vec();
        for _ in 0..4 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let i = (state % b.len() as u64) as usize;
            b[i] = (state >> 32) as u8;
        }
        let _ = Bvh::parse(&b);
    }
}
