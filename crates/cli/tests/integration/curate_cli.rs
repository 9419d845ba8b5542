//! `bodyhand bench curate`, `bodyhand curate` and `bodyhand curate descriptors` as a
//! user runs them, on a small synthesized and retargeted corpus.

use std::path::Path;

use crate::common;
use common::{bodyhand, json};

fn is_png(p: &Path) -> bool {
    std::fs::read(p).is_ok_and(|b| b.len() > 24 && b.starts_with(b"\x89PNG\r\n\x1a\n") && &b[12..16] == b"IHDR")
}

#[test]
fn bench_then_curate_then_descriptors_on_a_synthesized_corpus() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("bench");
    let w = work.to_str().unwrap();
    let v = json(
        &bodyhand()
            .args(["bench", "curate", "--work", w, "--per-regime", "1", "--seconds", "12", "--seed", "3", "--json"])
            .output()
            .unwrap(),
    );
    assert_eq!(v["clips"], 5, "{v:#}");
    assert!(v["frames"].as_u64().unwrap() >= 5 * 1400, "{v:#}");
    assert!(v["threads"].as_u64().unwrap() >= 1);
    for k in ["clips_per_s", "frames_per_s", "frames_per_s_per_core"] {
        assert!(v[k].as_f64().unwrap() > 0.0, "{k}: {v:#}");
    }
    let f = |k: &str| v[k].as_f64().unwrap();
    assert!((f("frames_per_s_per_core") * f("threads") - f("frames_per_s")).abs() < 1e-6 * f("frames_per_s"));

    // the corpus curated by the command itself: funnel, decisions and plots
    let clips = work.join("retarget");
    let out = dir.path().join("curated");
    let args = ["curate", "--input", clips.to_str().unwrap(), "--out", out.to_str().unwrap(), "--target-clips", "2", "--json"];
    let c = json(&bodyhand().args(args).output().unwrap());
    let funnel = c["funnel"].as_array().unwrap();
    assert_eq!(funnel[0]["stage"], "input");
    assert_eq!(funnel[0]["clips"], 5);
    assert!(funnel.windows(2).all(|p| p[1]["clips"].as_u64() <= p[0]["clips"].as_u64()), "{funnel:?}");
    let plots: Vec<&str> = c["plots"].as_array().unwrap().iter().map(|p| p.as_str().unwrap()).collect();
    assert_eq!(plots.len(), 2);
    assert!(plots.iter().any(|p| p.ends_with("coverage.png")) && plots.iter().any(|p| p.ends_with("scores.png")), "{plots:?}");
    for p in &plots {
        assert!(is_png(Path::new(p)), "{p} is not a PNG");
    }
    assert!(out.join("decisions.jsonl").is_file());

    // Other curation settings into the same folder are refused in one line.
    let other = bodyhand()
        .args(["curate", "--input", clips.to_str().unwrap(), "--out", out.to_str().unwrap(), "--self-collision-depth", "0.5"])
        .output()
        .unwrap();
    assert!(!other.status.success());
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(err.contains("another robot, curation configuration or retarget") && err.lines().count() == 1, "{err}");

    // SIGKILL at seeded random points, then a rerun: the same curated clips, records and
    // decisions as the uninterrupted run, and no temporaries.
    let killed = dir.path().join("killed");
    let kargs: Vec<&str> = args.iter().map(|a| if *a == out.to_str().unwrap() { killed.to_str().unwrap() } else { a }).collect();
    let records_in = |d: &Path| {
        std::fs::read_dir(d.join("records"))
            .map(|r| r.filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().ends_with(".json")).count())
            .unwrap_or(0)
    };
    let interrupted = common::kill_at_seeded_points(&kargs, || records_in(&killed), 21, 3, 0..=1, 400);
    assert!(interrupted > 0, "no kill interrupted the run");
    json(&bodyhand().args(&kargs).output().unwrap());
    let listing = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    };
    for sub in ["clips", "records"] {
        assert_eq!(listing(&killed.join(sub)), listing(&out.join(sub)), "{sub}");
    }
    for n in listing(&out.join("clips")) {
        assert!(std::fs::read(killed.join("clips").join(&n)).unwrap() == std::fs::read(out.join("clips").join(&n)).unwrap(), "{n} differs");
    }
    for n in listing(&out.join("records")) {
        let read = |d: &Path| std::fs::read_to_string(d.join("records").join(&n)).unwrap().replace(d.to_str().unwrap(), "OUT");
        assert_eq!(read(&killed), read(&out), "record {n}");
    }
    assert!(std::fs::read(killed.join("decisions.jsonl")).unwrap() == std::fs::read(out.join("decisions.jsonl")).unwrap());
    assert!(!listing(&killed).iter().chain(&listing(&killed.join("clips"))).any(|n| n.starts_with(".tmp-")));

    // one clip's descriptors
    let clip = clips.join("locomotion-000.retarget.npz");
    let d = json(&bodyhand().args(["curate", "descriptors", clip.to_str().unwrap(), "--json"]).output().unwrap());
    let desc = d["descriptors"].as_array().unwrap();
    assert_eq!(d["count"].as_u64().unwrap() as usize, desc.len());
    assert!(desc.len() >= 100, "{} descriptors", desc.len());
    let groups = ["locomotion", "posture", "gait", "workspace", "joint_range", "dynamics", "periodicity", "symmetry"];
    for g in groups {
        assert!(desc.iter().any(|x| x["group"] == g), "no {g} descriptor");
    }
    assert!(desc.iter().all(|x| x["name"].is_string()
        && groups.contains(&x["group"].as_str().unwrap())
        && x["value"].as_f64().is_some_and(f64::is_finite)));
    let speed = desc.iter().find(|x| x["name"] == "root_speed_mean").unwrap()["value"].as_f64().unwrap();
    assert!(speed > 0.05, "a locomotion clip moves: root speed {speed} m/s");
    assert_eq!(d["align"]["stage"], "align");
}

#[test]
fn descriptors_of_a_missing_or_broken_clip_fail_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.retarget.npz");
    let broken = dir.path().join("broken.retarget.npz");
    std::fs::write(&broken, "not an npz").unwrap();
    for p in [&missing, &broken] {
        let out = bodyhand().args(["curate", "descriptors", p.to_str().unwrap(), "--json"]).output().unwrap();
        assert!(!out.status.success());
        assert!(out.stdout.is_empty());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(p.file_name().unwrap().to_str().unwrap()), "{err}");
    }
}

#[test]
fn curate_still_takes_its_flat_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let out = bodyhand()
        .args(["curate", "--input", dir.path().to_str().unwrap(), "--out", dir.path().join("o").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no *.retarget.npz clips"), "{err}");
}
