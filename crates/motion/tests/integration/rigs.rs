//! The shipped rig mappings on small hand-written fixtures: wrist and fingertip positions
//! worked out by hand from the fixture offsets (see the comments).

use bodyhand_motion::bvh::Bvh;
use bodyhand_motion::canonical::HumanClip;
use bodyhand_motion::rig::{convert, detect_rig, load_rig_dir, to_canonical, RigMapping, UpAxisChoice};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}
fn fixture(name: &str) -> Bvh {
    Bvh::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)).unwrap()
}
fn rig(name: &str) -> RigMapping {
    RigMapping::load(&root().join("assets/rigs").join(format!("{name}.toml"))).unwrap()
}
fn close(a: [f64; 3], b: [f64; 3], what: &str) {
    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    assert!(d < 1e-9, "{what}: got {a:?}, expected {b:?}");
}
fn names(b: &Bvh) -> Vec<&str> {
    b.joints.iter().map(|j| j.name.as_str()).collect()
}
const L_WRIST: usize = 20;
const R_WRIST: usize = 21;
const INDEX_TIP: usize = 8;

#[test]
fn soma_fixture_wrist_and_fingertips() {
    // cm, Y-up, facing +Z, left = +X  =>  canonical (x, y, z) = 0.01 * (z, x, y).
    let bvh = fixture("soma_like.bvh");
    let rigs = load_rig_dir(&root().join("assets/rigs")).unwrap();
    assert_eq!(detect_rig(&rigs, &names(&bvh)).unwrap().name, "soma");
    let c = convert(&bvh, &rig("soma"), "soma_like.bvh").unwrap();
    assert_eq!(c.up_axis, "+y");
    assert_eq!(c.up_choice, UpAxisChoice::Detected);
    assert_eq!(c.forward_axis, "+z");
    assert!(c.unit_detected && (c.metres_per_unit - 0.01).abs() < 1e-15);
    let clip = c.clip;
    assert!(!clip.flags.no_fingers_in_source);
    assert!((clip.subject_height - 1.80).abs() < 1e-12, "crown at 180 cm, toe tip at 0");
    assert!((clip.fps - 1.0 / 0.0083333333).abs() < 1e-6);
    // Rest: hand at Hips 100 + spine 30 + collar (5, 15) + 12 + 28 + 25 along +X.
    let f0 = &clip.frames[0];
    close(f0.body_pos[L_WRIST], [0.0, 0.70, 1.45], "rest left wrist");
    close(f0.body_pos[R_WRIST], [0.0, -0.70, 1.45], "rest right wrist");
    close(f0.hands[0].keypoints[0], [0.0, 0.70, 1.45], "left wrist keypoint");
    // Index: (9, 0, 2.5) + 4 + 2.5 + End Site 2 from the hand.
    close(f0.hands[0].keypoints[INDEX_TIP], [0.025, 0.875, 1.45], "rest left index tip");
    close(f0.hands[1].keypoints[INDEX_TIP], [0.025, -0.875, 1.45], "rest right index tip");
    // Thumb: (2, -1, 3) + (3, 0, 2) + 3 + End Site 2.5.
    close(f0.hands[0].keypoints[4], [0.05, 0.805, 1.44], "rest left thumb tip");
    for q in f0.body_quat {
        assert!((q[0].abs() - 1.0).abs() < 1e-12, "rest orientations are the identity: {q:?}");
    }
    // Frame 1: root moved +10 cm in X (canonical +Y), LeftArm Zrotation 90 (arm points up).
    let f1 = &clip.frames[1];
    close(f1.body_pos[L_WRIST], [0.0, 0.27, 1.98], "raised left wrist");
    close(f1.hands[0].keypoints[INDEX_TIP], [0.025, 0.27, 2.155], "raised left index tip");
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let q = f1.hands[0].wrist_quat;
    for (a, b) in q.iter().zip([s, s, 0.0, 0.0]) {
        assert!((a - b).abs() < 1e-12, "wrist turned +90 deg about canonical X: {q:?}");
    }
    close(f1.body_pos[R_WRIST], [0.0, -0.60, 1.45], "right wrist follows the root only");
}

#[test]
fn mixamo_fixture_with_prefixed_names_and_finger_joints() {
    // cm, Y-up, facing +Z, names "mixamorig:*", fingertips are joints Index4 etc.
    let bvh = fixture("mixamo_like.bvh");
    let rigs = load_rig_dir(&root().join("assets/rigs")).unwrap();
    assert_eq!(detect_rig(&rigs, &names(&bvh)).unwrap().name, "mixamo");
    let c = convert(&bvh, &rig("mixamo"), "mixamo_like.bvh").unwrap();
    assert_eq!(c.up_choice, UpAxisChoice::FromMapping);
    assert!((c.clip.fps - 30.0).abs() < 1e-6);
    let clip = c.clip;
    assert!(!clip.flags.no_fingers_in_source);
    assert!((clip.subject_height - 1.72).abs() < 1e-12, "HeadTop_End at 174 cm, toes at 2 cm");
    let f0 = &clip.frames[0];
    close(f0.body_pos[L_WRIST], [0.0, 0.69, 1.41], "rest left wrist");
    close(f0.hands[0].keypoints[INDEX_TIP], [0.025, 0.865, 1.41], "rest left index tip");
    close(f0.hands[1].keypoints[20], [-0.035, -0.838, 1.41], "rest right little tip");
    // Frame 1: root Z -20 cm (canonical X), LeftForeArm Yrotation 90 (forearm points backward).
    let f1 = &clip.frames[1];
    close(f1.body_pos[L_WRIST], [-0.44, 0.45, 1.41], "bent left wrist");
    close(f1.hands[0].keypoints[INDEX_TIP], [-0.615, 0.475, 1.41], "bent left index tip");
}

#[test]
fn cmu_fixture_without_fingers_gets_the_neutral_hand() {
    // CMU unit 0.0564444 m, Y-up, facing +Z; no finger joints.
    let s = 0.0564444444444;
    let bvh = fixture("cmu_like.bvh");
    let rigs = load_rig_dir(&root().join("assets/rigs")).unwrap();
    assert_eq!(detect_rig(&rigs, &names(&bvh)).unwrap().name, "cmu");
    let clip = to_canonical(&bvh, &rig("cmu"), "cmu_like.bvh").unwrap();
    assert!(clip.flags.no_fingers_in_source);
    let h = 28.0 * s;
    assert!((clip.subject_height - h).abs() < 1e-12);
    let k = h / 1.75;
    let f0 = &clip.frames[0];
    let w = [0.0, 12.5 * s, 21.0 * s];
    close(f0.body_pos[L_WRIST], w, "rest left wrist");
    // Neutral open hand: index tip (0.029, 0.175, 0) for a 1.75 m subject, in the wrist frame.
    close(f0.hands[0].keypoints[INDEX_TIP], [w[0] + 0.029 * k, w[1] + 0.175 * k, w[2]], "rest neutral left index tip");
    close(f0.hands[1].keypoints[INDEX_TIP], [0.029 * k, -12.5 * s - 0.175 * k, 21.0 * s], "rest neutral right index tip");
    // Frame 1: root turned +90 deg about up (canonical Z), RightArm Yrotation -90 undoes it.
    let f1 = &clip.frames[1];
    let w1 = [-12.5 * s, 0.0, 21.0 * s];
    close(f1.body_pos[L_WRIST], w1, "turned left wrist");
    close(f1.hands[0].keypoints[INDEX_TIP], [w1[0] - 0.175 * k, w1[1] + 0.029 * k, w1[2]], "turned neutral index tip");
    close(f1.body_pos[R_WRIST], [3.0 * s, -9.5 * s, 21.0 * s], "right wrist after the counter-rotated arm");
}

#[test]
fn mapping_naming_an_absent_joint_is_a_clear_error() {
    let bvh = fixture("cmu_like.bvh");
    let text = std::fs::read_to_string(root().join("assets/rigs/cmu.toml")).unwrap().replace("\"LeftForeArm\"", "\"LeftElbow\"");
    let m = RigMapping::parse(&text, Path::new("broken.toml")).unwrap();
    let e = to_canonical(&bvh, &m, "cmu_like.bvh").unwrap_err().to_string();
    assert!(e.contains("broken.toml") && e.contains("LeftElbow") && e.contains("l_elbow"), "{e}");
    // The SOMA mapping on a CMU file: its thigh/shin names are missing.
    let e = to_canonical(&bvh, &rig("soma"), "cmu_like.bvh").unwrap_err().to_string();
    assert!(e.contains("LeftShin"), "{e}");
}

#[test]
fn mapping_file_errors_name_the_problem() {
    let good = std::fs::read_to_string(root().join("assets/rigs/cmu.toml")).unwrap();
    for (bad, needle) in [
        (good.replace("pelvis = \"Hips\"\n", ""), "pelvis"),
        (good.replace("pelvis =", "pelvix ="), "pelvix"),
        (good.replace("up = \"y\"", "up = \"w\""), "up"),
        (good.replace("unit = 0.0564444444444", "unit = \"furlong\""), "unit"),
    ] {
        let e = RigMapping::parse(&bad, Path::new("m.toml")).unwrap_err().to_string();
        assert!(e.starts_with("m.toml: ") && e.contains(needle), "{e}");
    }
}

#[test]
fn z_up_metre_file_is_detected_and_reported() {
    // Rotate the SOMA fixture to Z-up metres: (x, y, z)_yup cm -> (x, -z, y) m ... written
    // by moving every offset; the canonical result must not change.
    let mut bvh = fixture("soma_like.bvh");
    let conv = |o: [f64; 3]| [o[0] * 0.01, -o[2] * 0.01, o[1] * 0.01];
    for j in &mut bvh.joints {
        j.offset = conv(j.offset);
        j.end_site = j.end_site.map(conv);
    }
    // Root and Spine1 position channels follow the same change; the only rotation used
    // (LeftArm about Y-up's Z) becomes a rotation about -Y.
    let nc = bvh.num_channels();
    let spine = bvh.joint_index("Spine1").unwrap();
    let arm = bvh.joint_index("LeftArm").unwrap();
    let (sc, ac) = (bvh.joints[spine].first_channel, bvh.joints[arm].first_channel);
    let mut frames = bvh.frames.clone();
    for f in 0..bvh.num_frames() {
        for base in [0, sc] {
            let p = conv([frames[f * nc + base], frames[f * nc + base + 1], frames[f * nc + base + 2]]);
            frames[f * nc + base..f * nc + base + 3].copy_from_slice(&p);
        }
        // Channels are Z X Y rotation: in Z-up the old Z axis is the new -Y axis.
        let z = frames[f * nc + ac];
        frames[f * nc + ac] = 0.0;
        frames[f * nc + ac + 2] = -z;
    }
    bvh.frames = frames;
    let yup = to_canonical(&fixture("soma_like.bvh"), &rig("soma"), "a").unwrap();
    let c = convert(&bvh, &rig("soma"), "b").unwrap();
    assert_eq!(c.up_axis, "+z");
    assert!((c.metres_per_unit - 1.0).abs() < 1e-15);
    same_positions(&yup, &c.clip);
}

fn same_positions(a: &HumanClip, b: &HumanClip) {
    assert_eq!(a.frames.len(), b.frames.len());
    for (fa, fb) in a.frames.iter().zip(&b.frames) {
        for k in 0..22 {
            close(fa.body_pos[k], fb.body_pos[k], "body joint");
        }
        for h in 0..2 {
            for k in 0..21 {
                close(fa.hands[h].keypoints[k], fb.hands[h].keypoints[k], "hand keypoint");
            }
        }
    }
}

#[test]
fn from_geometry_rest_pose_turns_an_a_pose_arm_into_the_canonical_frame() {
    // The SOMA fixture with its left arm lowered 45 degrees (A-pose) in the offsets: with
    // rest_pose = "from-geometry" the rest orientation of the upper arm and forearm is the
    // swing from the T-pose direction (+Y) down to the bone: -45 deg about canonical X.
    let mut bvh = fixture("soma_like.bvh");
    let arm = bvh.joint_index("LeftArm").unwrap();
    let (c, s) = (std::f64::consts::FRAC_1_SQRT_2, std::f64::consts::FRAC_1_SQRT_2);
    let rot = |o: [f64; 3]| [o[0] * c + o[1] * s, -o[0] * s + o[1] * c, o[2]];
    let mut inside = vec![false; bvh.joints.len()];
    inside[arm] = true;
    for j in 0..bvh.joints.len() {
        if let Some(p) = bvh.joints[j].parent {
            if inside[p] {
                inside[j] = true;
                bvh.joints[j].offset = rot(bvh.joints[j].offset);
            }
        }
        if inside[j] {
            bvh.joints[j].end_site = bvh.joints[j].end_site.map(rot);
        }
    }
    let text = std::fs::read_to_string(root().join("assets/rigs/soma.toml"))
        .unwrap()
        .replace("rest_pose = \"t-pose\"", "rest_pose = \"from-geometry\"");
    let m = RigMapping::parse(&text, Path::new("soma_a_pose.toml")).unwrap();
    let clip = to_canonical(&bvh, &m, "a_pose.bvh").unwrap();
    let f0 = &clip.frames[0];
    let h = (22.5f64).to_radians();
    for k in [16, 18] {
        let q = f0.body_quat[k];
        for (a, b) in q.iter().zip([h.cos(), -h.sin(), 0.0, 0.0]) {
            assert!((a - b).abs() < 1e-12, "joint {k}: {q:?}");
        }
    }
    // LeftArm at (17, 145, 0) cm; the wrist 53 cm down the 45-degree line.
    let d = 0.53 * c;
    close(f0.body_pos[L_WRIST], [0.0, 0.17 + d, 1.45 - d], "A-pose wrist");
    // The untouched right side keeps the identity.
    assert!((f0.body_quat[17][0] - 1.0).abs() < 1e-12);
}
