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
