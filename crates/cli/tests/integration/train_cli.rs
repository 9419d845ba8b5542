//! `bodyhand train` as a user runs it, killed with SIGKILL at seeded random points and
//! rerun (`--resume` once a checkpoint exists): the final policy and its metadata equal an
//! uninterrupted run's byte for byte, with no temporaries left behind. (The checkpoint
//! and log.csv also hold wall-clock timings, so they are not compared as bytes.)

use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crate::common;
use common::bodyhand;

/// configs/cartpole.toml with a checkpoint after every iteration and a short budget.
fn config(dir: &Path) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("configs/cartpole.toml")).unwrap();
    let text = text
        .replace("max_iterations = 600", "max_iterations = 40")
        .replace("save_interval = 50", "save_interval = 1")
        .replace("num_envs = 64", "num_envs = 16");
    let mjcf = root.join("assets/tasks/cartpole/cartpole.xml");
    let text = text.replace("mjcf = \"assets/tasks/cartpole/cartpole.xml\"", &format!("mjcf = \"{}\"", mjcf.display()));
    let p = dir.join("cartpole.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn train(args: &[&str]) -> Command {
    let mut c = bodyhand();
    c.arg("train").args(args).stdout(Stdio::null()).stderr(Stdio::null());
    c
}

/// Rows in the run's log (one per checkpointed iteration), 0 before the first.
fn logged(out: &Path) -> usize {
    std::fs::read_to_string(out.join("log.csv")).map(|t| t.lines().count().saturating_sub(1)).unwrap_or(0)
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn train_killed_at_random_points_resumes_to_the_uninterrupted_result() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config(tmp.path());
    let cfg_s = cfg.to_str().unwrap();
    let whole = tmp.path().join("whole");
    let st = train(&["--config", cfg_s, "--out", whole.to_str().unwrap()]).status().unwrap();
    assert!(st.success());

    let out = tmp.path().join("killed");
    let out_s = out.to_str().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    let (mut kills, mut interrupted) = (0, 0);
    loop {
        let mut cmd = if out.join("checkpoint.ckpt").is_file() {
            train(&["--resume", out_s, "--out", out_s])
        } else {
            train(&["--config", cfg_s, "--out", out_s])
        };
        if kills == 3 {
            assert!(cmd.status().unwrap().success(), "the last rerun finishes");
            break;
        }
        let mut child = cmd.spawn().unwrap();
        // Kill once the run has checkpointed past a seeded iteration, a seeded moment
        // later: inside a rollout, an update, or a checkpoint being written.
        let target = logged(&out) + rng.gen_range(1..=3);
        let extra_ms = rng.gen_range(0..200);
        while logged(&out) < target && child.try_wait().unwrap().is_none() {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        std::thread::sleep(std::time::Duration::from_millis(extra_ms));
        let running = child.try_wait().unwrap().is_none();
        let _ = child.kill();
        let _ = child.wait();
        interrupted += running as usize;
        eprintln!(
            "kill {kills}: after {} checkpointed iterations + {extra_ms} ms, {}",
            logged(&out),
            if running { "killed mid-run" } else { "had already finished" }
        );
        kills += 1;
    }
    // The kill points are early in a 40-iteration run: at least one must have hit a live run.
    assert!(interrupted > 0, "no kill interrupted the run");
    assert_eq!(files(&out), files(&whole), "same files, no temporaries left");
    for f in ["policy.onnx", "policy.json"] {
        assert!(std::fs::read(out.join(f)).unwrap() == std::fs::read(whole.join(f)).unwrap(), "{f} differs from the uninterrupted run's");
    }
}
