//! What the CLI tests share: the binary as a user runs it (from the repository root),
//! its `--json` summary, and killing a run at seeded points. Each test binary uses a
//! subset, hence the allowance for unused items.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output, Stdio};

pub fn bodyhand() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_bodyhand"));
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
    c
}

/// The `--json` summary of a run that must have succeeded.
pub fn json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Runs `bodyhand ARGS` `kills` times, each time killing it with SIGKILL once `progress()`
/// (finished clips, records, ...) has grown by a seeded step drawn from `steps` and a
/// seeded extra delay below `max_delay_ms` has passed. Returns how many kills hit a live
/// run. Waits on progress, never on a wall-clock deadline.
pub fn kill_at_seeded_points(
    args: &[&str],
    progress: impl Fn() -> usize,
    seed: u64,
    kills: usize,
    steps: std::ops::RangeInclusive<usize>,
    max_delay_ms: u64,
) -> usize {
    use rand::Rng;
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
    let mut interrupted = 0;
    for _ in 0..kills {
        let mut child = bodyhand().args(args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
        let target = progress() + rng.gen_range(steps.clone());
        while progress() < target && child.try_wait().unwrap().is_none() {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        std::thread::sleep(std::time::Duration::from_millis(rng.gen_range(0..max_delay_ms)));
        interrupted += child.try_wait().unwrap().is_none() as usize;
        let _ = child.kill();
        let _ = child.wait();
    }
    interrupted
}

/// Every file of the output folder `a` is in `b` with the same content, and `b` has no
/// other: `.npz` archives array by array, bit for bit, and their `meta` text; `.hclip`
/// clips loaded and compared as JSON (which writes every f64 exactly); text files
/// with each folder's own path written as OUT and the `resumed` flags of retarget
/// manifests (true for clips a rerun kept) left out; anything else byte for byte.
pub fn assert_same_tree(a: &Path, b: &Path) {
    fn files(root: &Path, dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let p = e.unwrap().path();
            if p.is_dir() {
                files(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    let (mut fa, mut fb) = (Vec::new(), Vec::new());
    files(a, a, &mut fa);
    files(b, b, &mut fb);
    fa.sort();
    fb.sort();
    assert_eq!(fa, fb, "the two folders hold other files");
    let text = |root: &Path, bytes: Vec<u8>| -> Option<String> {
        let t = String::from_utf8(bytes).ok()?;
        let t = t.replace(root.to_str().unwrap(), "OUT").replace("\"resumed\": true", "\"resumed\": false");
        Some(t.replace("\"resumed\":true", "\"resumed\":false"))
    };
    for f in &fa {
        let (pa, pb) = (a.join(f), b.join(f));
        if f.extension().is_some_and(|e| e == "npz") {
            let (mut za, mut zb) = (bodyhand_fileio::npz::NpzIn::open(&pa).unwrap(), bodyhand_fileio::npz::NpzIn::open(&pb).unwrap());
            let (mut na, mut nb) = (za.names(), zb.names());
            na.sort();
            nb.sort();
            assert_eq!(na, nb, "{}: other arrays", f.display());
            for n in &na {
                match za.f64(n) {
                    Ok(Some(x)) => {
                        let y = zb.f64(n).unwrap().unwrap();
                        assert!(
                            x.0 == y.0 && x.1.iter().zip(&y.1).all(|(p, q)| p.to_bits() == q.to_bits()),
                            "{}: array {n} differs",
                            f.display()
                        );
                    }
                    _ => {
                        let (x, y) = (za.bytes(n).unwrap().unwrap(), zb.bytes(n).unwrap().unwrap());
                        assert_eq!(text(a, x), text(b, y), "{}: entry {n} differs", f.display());
                    }
                }
            }
            continue;
        }
        if f.extension().is_some_and(|e| e == "hclip") {
            let as_json = |p: &Path| serde_json::to_vec(&bodyhand_motion::clipfile::load_clip(p).unwrap()).unwrap();
            assert_eq!(text(a, as_json(&pa)), text(b, as_json(&pb)), "{} differs", f.display());
            continue;
        }
        let (x, y) = (std::fs::read(&pa).unwrap(), std::fs::read(&pb).unwrap());
        match (text(a, x.clone()), text(b, y.clone())) {
            (Some(s), Some(t)) => assert_eq!(s, t, "{} differs", f.display()),
            _ => assert!(x == y, "{} differs", f.display()),
        }
    }
}

/// The inode of each `*.retarget.npz` in `dir`, by name: a clip a rerun keeps keeps its
/// inode, a rewritten one (temporary file and rename) gets a new one.
pub fn retargeted_inodes(dir: &Path) -> std::collections::BTreeMap<String, u64> {
    use std::os::unix::fs::MetadataExt;
    let Ok(rd) = std::fs::read_dir(dir) else { return Default::default() };
    rd.filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().ends_with(".retarget.npz"))
        .map(|e| (e.file_name().to_string_lossy().into_owned(), e.metadata().unwrap().ino()))
        .collect()
}
