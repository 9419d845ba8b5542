//! A curation run's plots are written as valid PNGs, atomically (no temp files left).

use crate::common;

use bodyhand_curate::plots::write_plots;
use bodyhand_curate::{curate_corpus, list_clips, select_corpus, CurateConfig, Curator, Target};
use common::{clean_clip, robot};

fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

#[test]
fn coverage_and_scores_plots_are_pngs() {
    let robot = robot();
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir_all(&input).unwrap();
    for (k, secs) in [2.0, 2.5, 3.0, 3.5].iter().enumerate() {
        clean_clip(&robot, &format!("clip{k}"), 120.0, *secs).save(&input.join(format!("clip{k}.retarget.npz"))).unwrap();
    }
    let cfg = CurateConfig::default();
    let cur = Curator::new(&robot, cfg.clone()).unwrap();
    let out = dir.path().join("out");
    let files = list_clips(&input).unwrap();
    let mut results = curate_corpus(&cur, &files, &out, || {}).unwrap();
    select_corpus(&mut results, &cfg.selection, Some(Target::Clips(2)));
    let plots = write_plots(&results, &cfg, &out).unwrap();
    let names: Vec<&str> = plots.iter().map(|p| p.file_name().unwrap().to_str().unwrap()).collect();
    assert_eq!(names, ["coverage.png", "scores.png"]);
    for p in &plots {
        let (w, h) = png_size(&std::fs::read(p).unwrap());
        assert!(w >= 800 && h >= 600, "{}: {w}x{h}", p.display());
    }
    let leftovers: Vec<_> =
        std::fs::read_dir(&out).unwrap().filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().contains("tmp")).collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}
