//! `bodyhand calibrate` and `bodyhand retarget` as a user runs them, on a small
//! synthesized corpus.

use std::path::Path;

use crate::common;
use common::{bodyhand, json};

#[test]
fn calibrate_reports_rank_and_condition_number() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("calib.json");
    let v = json(&bodyhand().args(["calibrate", "--mode", "triaxial", "--json", "--out", out.to_str().unwrap()]).output().unwrap());
    assert_eq!(v["rank"], 6);
    assert!(v["condition_number"].as_f64().unwrap() > 1.0);
    assert!(out.exists());
    let v = json(&bodyhand().args(["calibrate", "--mode", "scalar", "--json"]).output().unwrap());
    assert_eq!(v["mode"], "scalar");
}

#[test]
fn calibrate_refuses_a_rank_deficient_pose_set() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut pairs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("assets/calibration/ao29_pairs.json")).unwrap()).unwrap();
    let first = pairs["poses"][0].clone();
    pairs["poses"] = serde_json::Value::Array(vec![first; 7]);
    let p = dir.path().join("copies.json");
    std::fs::write(&p, serde_json::to_string(&pairs).unwrap()).unwrap();
    let out_file = dir.path().join("calib.json");
    let out = bodyhand().args(["calibrate", "--pairs", p.to_str().unwrap(), "--out", out_file.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("rank-deficient") && err.contains("copies.json") && err.contains("rank 3 of"), "{err}");
    assert!(!out_file.exists(), "no partial output");
}

#[test]
fn triaxial_beats_scalar_on_a_synthesized_corpus_and_runs_resume() {
    let dir = tempfile::tempdir().unwrap();
    let corpus = dir.path().join("corpus");
    bodyhand_motion::synth::synth_corpus(&corpus, 1, 42, 12.0, |_| {}).unwrap();
    let out = dir.path().join("cmp");
    let v = json(
        &bodyhand()
            .args([
                "retarget",
                "--compare",
                "scalar,triaxial",
                "--input",
                corpus.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--json",
            ])
            .output()
            .unwrap(),
    );
    let (s, t) = (&v["scalar"], &v["triaxial"]);
    assert_eq!(s["clips"], 5);
    let f = |x: &serde_json::Value, k: &str| x[k].as_f64().unwrap();
    assert!(f(t, "root_mm") < f(s, "root_mm"), "root: triaxial {} vs scalar {}", t["root_mm"], s["root_mm"]);
    assert!(f(t, "wrist_mm") < f(s, "wrist_mm"), "wrist: triaxial {} vs scalar {}", t["wrist_mm"], s["wrist_mm"]);
    assert!(out.join("table1.md").exists());

    // a plain retarget with exports, then a re-run that resumes every clip
    let calib = out.join("triaxial/calibration.json");
    let rt = dir.path().join("rt");
    let args = [
        "retarget",
        "--calib",
        calib.to_str().unwrap(),
        "--input",
        corpus.to_str().unwrap(),
        "--out",
        rt.to_str().unwrap(),
        "--export",
        "beyondmimic,soma-csv",
        "--json",
    ];
    let v = json(&bodyhand().args(args).output().unwrap());
    assert_eq!(v["clips"], 5);
    assert_eq!(v["resumed"], 0);
    let motion = rt.join("manipulation-000.motion.npz");
    let mut z = bodyhand_fileio::npz::NpzIn::open(&motion).unwrap();
    let (shape, _) = z.f64("joint_pos").unwrap().unwrap();
    assert_eq!(shape[1], 29);
    for k in ["fps", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w"] {
        assert!(z.f64(k).unwrap().is_some(), "{k}");
    }
    let csv = std::fs::read_to_string(rt.join("manipulation-000.csv")).unwrap();
    assert!(csv.lines().next().unwrap().starts_with("frame,time,root_x"));
    let v = json(&bodyhand().args(args).output().unwrap());
    assert_eq!(v["resumed"], 5);

    // Another calibration into the same folder is refused in one line, nothing touched.
    let scalar = out.join("scalar/calibration.json");
    let other = bodyhand()
        .args(["retarget", "--calib", scalar.to_str().unwrap(), "--input", corpus.to_str().unwrap(), "--out", rt.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!other.status.success());
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(err.contains("another robot, calibration or IK configuration") && err.contains("rt") && err.lines().count() == 1, "{err}");

    // SIGKILL at seeded random points, then reruns: the same clips and exports, byte
    // for byte, as the uninterrupted run, and no temporaries.
    let killed = dir.path().join("killed");
    let kargs: Vec<String> =
        args.iter().map(|a| if *a == rt.to_str().unwrap() { killed.to_str().unwrap().to_string() } else { a.to_string() }).collect();
    let clips_in = |d: &Path| {
        std::fs::read_dir(d)
            .map(|r| r.filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().ends_with(".retarget.npz")).count())
            .unwrap_or(0)
    };
    let kargs: Vec<&str> = kargs.iter().map(String::as_str).collect();
    let interrupted = common::kill_at_seeded_points(&kargs, || clips_in(&killed), 16, 2, 1..=2, 300);
    assert!(interrupted > 0, "no kill interrupted the run");
    let last = json(&bodyhand().args(&kargs).output().unwrap());
    assert!(last["resumed"].as_u64().unwrap() > 0, "{last:#}");
    let names = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    };
    assert_eq!(names(&killed), names(&rt));
    for n in names(&rt).iter().filter(|n| n.ends_with(".npz") || n.ends_with(".csv")) {
        assert!(std::fs::read(killed.join(n)).unwrap() == std::fs::read(rt.join(n)).unwrap(), "{n} differs from the uninterrupted run's");
    }
}

#[test]
fn retarget_with_a_broken_calibration_file_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let calib = dir.path().join("calib.json");
    std::fs::write(&calib, "{ not json").unwrap();
    let out = bodyhand()
        .args([
            "retarget",
            "--calib",
            calib.to_str().unwrap(),
            "--input",
            "assets/calibration",
            "--out",
            dir.path().join("o").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
}

/// Pixels of a PNG close to the strip's human red and robot blue, and its size.
fn strip_colours(path: &Path) -> (u32, u32, usize, usize) {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let step = info.color_type.samples();
    let near = |p: &[u8], c: [u8; 3]| p.iter().zip(c).all(|(a, b)| (*a as i32 - b as i32).abs() < 30);
    let (mut red, mut blue) = (0, 0);
    for p in buf[..info.buffer_size()].chunks(step) {
        red += usize::from(near(&p[..3], [200, 60, 40]));
        blue += usize::from(near(&p[..3], [40, 90, 200]));
    }
    (info.width, info.height, red, blue)
}

#[test]
fn retarget_strip_draws_the_human_beside_the_robot() {
    let dir = tempfile::tempdir().unwrap();
    let real = Path::new(env!("CARGO_MANIFEST_DIR")).join("../motion/tests/fixtures/real");
    let calib = dir.path().join("calib.json");
    assert!(bodyhand().args(["calibrate", "--out", calib.to_str().unwrap()]).output().unwrap().status.success());
    // One file: the strip is the named PNG; four columns, front and side rows.
    let png = dir.path().join("walk.png");
    let v = json(
        &bodyhand()
            .args(["retarget", "--calib", calib.to_str().unwrap(), "--json", "--strip-frames", "4", "--strip", png.to_str().unwrap()])
            .args(["--input", real.join("cmu_walk.bvh").to_str().unwrap(), "--out", dir.path().join("one").to_str().unwrap()])
            .output()
            .unwrap(),
    );
    assert_eq!(v["strips"][0], png.display().to_string());
    let (w, h, red, blue) = strip_colours(&png);
    assert_eq!((w, h), (4 * 340, 2 * 340 + 40));
    assert!(red > 2000 && blue > 2000, "human {red} and robot {blue} pixels");
    // A folder of clips: one PNG per clip in the --strip folder.
    let input = dir.path().join("clips");
    std::fs::create_dir_all(&input).unwrap();
    for f in ["mixamo_freebvh.bvh", "biovision_mocapbank.bvh"] {
        std::fs::copy(real.join(f), input.join(f)).unwrap();
    }
    let strips = dir.path().join("strips");
    let v = json(
        &bodyhand()
            .args(["retarget", "--calib", calib.to_str().unwrap(), "--json", "--strip", strips.to_str().unwrap()])
            .args(["--input", input.to_str().unwrap(), "--out", dir.path().join("many").to_str().unwrap()])
            .output()
            .unwrap(),
    );
    assert_eq!(v["strips"].as_array().unwrap().len(), 2, "{v}");
    for name in ["mixamo_freebvh.png", "biovision_mocapbank.png"] {
        let (w, _, red, blue) = strip_colours(&strips.join(name));
        assert_eq!(w, 6 * 340);
        assert!(red > 2000 && blue > 2000, "{name}: human {red} and robot {blue} pixels");
    }
}
