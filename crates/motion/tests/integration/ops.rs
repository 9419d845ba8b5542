//! Clip operations and the clip file format.

use bodyhand_motion::bvh::generate::soma_test_clip;
use bodyhand_motion::canonical::HumanClip;
use bodyhand_motion::clipfile::{is_clip_file, load_clip, save_clip};
use bodyhand_motion::ops::{mirror, resample, sample, trim};
use bodyhand_motion::rig::{to_canonical, RigMapping};
use std::path::Path;

fn clip(frames: usize) -> HumanClip {
    let bvh = soma_test_clip(53, frames, 120.0, 11);
    let m = RigMapping::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/rigs/soma.toml")).unwrap();
    to_canonical(&bvh, &m, "generated.bvh").unwrap()
}

#[test]
fn mirror_twice_is_the_identity() {
    let c = clip(50);
    let m = mirror(&c);
    assert!(m.flags.mirrored && m.mirror_of.as_deref() == Some(c.name.as_str()));
    assert_ne!(m.frames, c.frames);
    // The mirrored left wrist is the reflected right wrist.
    let (l, r) = (m.frames[10].body_pos[20], c.frames[10].body_pos[21]);
    assert_eq!(l, [r[0], -r[1], r[2]]);
    let (l, r) = (m.frames[10].hands[0].keypoints[8], c.frames[10].hands[1].keypoints[8]);
    assert_eq!(l, [r[0], -r[1], r[2]]);
    let back = mirror(&m);
    assert_eq!(back, c);
}

#[test]
fn resample_keeps_positions_at_shared_times() {
    let c = clip(241); // 2 s at 120 Hz
    let r = resample(&c, 50.0).unwrap();
    assert_eq!(r.frames.len(), 101);
    assert_eq!(r.fps, 50.0);
    // 50 Hz and 120 Hz share every 0.1 s: r frame 5k = c frame 12k.
    for k in 0..=20 {
        for j in 0..22 {
            let (a, b) = (r.frames[5 * k].body_pos[j], c.frames[12 * k].body_pos[j]);
            for ax in 0..3 {
                assert!((a[ax] - b[ax]).abs() < 1e-12, "t = {} s joint {j}", k as f64 * 0.1);
            }
        }
    }
    // Between samples: positions lie on the segment, orientations stay unit.
    let mid = sample(&c, 0.5 / 120.0);
    for ax in 0..3 {
        let want = 0.5 * (c.frames[0].body_pos[20][ax] + c.frames[1].body_pos[20][ax]);
        assert!((mid.body_pos[20][ax] - want).abs() < 1e-12);
    }
    for q in r.frames.iter().flat_map(|f| f.body_quat) {
        assert!(((q.iter().map(|x| x * x).sum::<f64>()) - 1.0).abs() < 1e-9);
    }
    // Upsampling then taking every other frame returns the original.
    let up = resample(&c, 240.0).unwrap();
    for k in 0..c.frames.len() {
        for ax in 0..3 {
            assert!((up.frames[2 * k].body_pos[7][ax] - c.frames[k].body_pos[7][ax]).abs() < 1e-12);
        }
    }
    assert!(resample(&c, 0.0).is_err());
}

#[test]
fn trim_selects_the_time_range() {
    let c = clip(120);
    let t = trim(&c, 0.25, 0.5).unwrap();
    assert_eq!(t.frames.len(), 31);
    assert_eq!(t.frames[0], c.frames[30]);
    assert!(trim(&c, 5.0, 6.0).unwrap_err().to_string().contains("holds no frame"));
}

#[test]
fn clip_files_round_trip_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = clip(30);
    c.regime = Some("manipulation".into());
    let c = mirror(&c);
    for name in ["a.hclip", "b.clip.json"] {
        let p = dir.path().join(name);
        save_clip(&c, &p).unwrap();
        assert!(is_clip_file(&p));
        assert_eq!(load_clip(&p).unwrap(), c, "{name}");
    }
    // A truncated binary clip is rejected with the file named.
    let p = dir.path().join("a.hclip");
    let bytes = std::fs::read(&p).unwrap();
    let cut = dir.path().join("cut.hclip");
    std::fs::write(&cut, &bytes[..bytes.len() - 8]).unwrap();
    let e = load_clip(&cut).unwrap_err().to_string();
    assert!(e.contains("cut.hclip") && e.contains("bytes"), "{e}");
}
