//! `cargo xtask fuzz [TARGET ...] [--seconds N] [--runs N] [--json]`: coverage-guided
//! fuzzing of the parsers in `crates/fuzz` with libFuzzer on the nightly toolchain.
//!
//! Each target runs until `--seconds` (default 600) or `--runs` executions (default
//! 10,000,000), whichever comes first, starting from its checked-in corpus
//! (`fuzz/corpus/<target>/`). New inputs go to `target/fuzz/corpus/<target>/`; at the end
//! the checked-in corpus is replaced by a smallest set covering what both reach, and every crash
//! input is copied there too (the stable test `crates/fuzz/tests/corpus.rs` replays it,
//! so it fails until the parser is fixed). Prints executions, coverage and crashes per
//! target.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::Command;

const TRIPLE: &str = "x86_64-unknown-linux-gnu";

/// libFuzzer's figures for one target run.
#[derive(Debug, Default)]
struct Outcome {
    target: String,
    executions: u64,
    seconds: f64,
    coverage: u64,
    features: u64,
    corpus_files: usize,
    corpus_files_before: usize,
    crashes: Vec<PathBuf>,
}

pub fn run(root: &Path, args: &[String]) -> Result<()> {
    let mut targets = Vec::new();
    let (mut seconds, mut runs, mut json) = (600u64, 10_000_000u64, false);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--seconds" => seconds = it.next().context("--seconds needs a value")?.parse().context("--seconds")?,
            "--runs" => runs = it.next().context("--runs needs a value")?.parse().context("--runs")?,
            "--json" => json = true,
            s if s.starts_with('-') => bail!("unknown option '{s}' (fuzz [TARGET ...] [--seconds N] [--runs N] [--json])"),
            t => targets.push(t.to_string()),
        }
    }
    let all = target_names(root)?;
    if targets.is_empty() {
        targets = all.clone();
    }
    for t in &targets {
        if !all.contains(t) {
            bail!("unknown fuzz target '{t}' (targets: {})", all.join(", "));
        }
    }
    let toolchains = Command::new("rustup").args(["toolchain", "list"]).output().context("running rustup toolchain list")?;
    if !String::from_utf8_lossy(&toolchains.stdout).lines().any(|l| l.starts_with("nightly")) {
        bail!("cargo xtask fuzz needs a nightly toolchain (libFuzzer's coverage instrumentation); `rustup toolchain list` shows none");
    }
    let bin = build(root)?;
    let mut outcomes = Vec::new();
    for t in &targets {
        let o = fuzz_one(root, &bin, t, seconds, runs)?;
        eprintln!(
            "xtask fuzz: {:<15} {:>11} runs in {:>6.0} s ({:>8.0}/s), cov {:>5}, ft {:>6}, corpus {:>4} (was {}), crashes {}",
            o.target,
            o.executions,
            o.seconds,
            o.executions as f64 / o.seconds.max(1e-9),
            o.coverage,
            o.features,
            o.corpus_files,
            o.corpus_files_before,
            o.crashes.len()
        );
        outcomes.push(o);
    }
    if json {
        let rows: Vec<String> = outcomes
            .iter()
            .map(|o| {
                format!(
                    "{{\"target\":\"{}\",\"executions\":{},\"seconds\":{:.1},\"coverage\":{},\"features\":{},\"corpus_files\":{},\"corpus_files_before\":{},\"crashes\":[{}]}}",
                    o.target,
                    o.executions,
                    o.seconds,
                    o.coverage,
                    o.features,
                    o.corpus_files,
                    o.corpus_files_before,
                    o.crashes.iter().map(|c| format!("\"{}\"", c.display())).collect::<Vec<_>>().join(",")
                )
            })
            .collect();
        println!("{{\"targets\":[{}]}}", rows.join(","));
    }
    let crashed: Vec<&str> = outcomes.iter().filter(|o| !o.crashes.is_empty()).map(|o| o.target.as_str()).collect();
    if !crashed.is_empty() {
        bail!("crashes in {} (inputs copied into fuzz/corpus; fix the parser, then run the corpus test)", crashed.join(", "));
    }
    Ok(())
}

/// The target names, read from the checked-in corpus folders.
fn target_names(root: &Path) -> Result<Vec<String>> {
    let dir = root.join("fuzz/corpus");
    let mut v: Vec<String> = std::fs::read_dir(&dir)
        .with_context(|| format!("{}: cannot list the fuzz corpus", dir.display()))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    Ok(v)
}

/// Builds the libFuzzer driver with coverage instrumentation (no sanitizer: the parsers
/// are safe Rust; the instrumentation is what guides the search).
fn build(root: &Path) -> Result<PathBuf> {
    let target_dir = root.join("target/fuzz");
    let mujoco = root.join("third_party/mujoco/lib");
    let flags = [
        "-Cpasses=sancov-module",
        "-Cllvm-args=-sanitizer-coverage-level=4",
        "-Cllvm-args=-sanitizer-coverage-inline-8bit-counters",
        "-Cllvm-args=-sanitizer-coverage-pc-table",
        "-Cllvm-args=-sanitizer-coverage-trace-compares",
        "--cfg=fuzzing",
    ];
    let rustflags = format!("{} -Clink-arg=-Wl,-rpath,{}", flags.join(" "), mujoco.display());
    eprintln!("xtask fuzz: building the instrumented driver (nightly) into {}", target_dir.display());
    let mut cmd = Command::new("cargo");
    // The outer `cargo xtask` exports its own toolchain; the nightly one must win.
    for v in ["RUSTUP_TOOLCHAIN", "RUSTC", "RUSTDOC", "CARGO", "RUSTC_WRAPPER", "CARGO_TARGET_DIR", "CARGO_ENCODED_RUSTFLAGS"] {
        cmd.env_remove(v);
    }
    let status = cmd
        .args(["+nightly", "build", "--release", "--bin", "fuzz_parsers", "--manifest-path"])
        .arg(root.join("fuzz/Cargo.toml"))
        .args(["--target", TRIPLE, "--target-dir"])
        .arg(&target_dir)
        .env("RUSTFLAGS", rustflags)
        .current_dir(root.join("fuzz"))
        .status()
        .context("running cargo +nightly build")?;
    if !status.success() {
        bail!("building the fuzz driver failed ({status})");
    }
    Ok(target_dir.join(TRIPLE).join("release/fuzz_parsers"))
}

fn fuzz_one(root: &Path, bin: &Path, target: &str, seconds: u64, runs: u64) -> Result<Outcome> {
    let corpus = root.join("fuzz/corpus").join(target);
    let found = root.join("target/fuzz/corpus").join(target);
    let artifacts = root.join("target/fuzz/artifacts").join(target);
    for d in [&found, &artifacts] {
        std::fs::create_dir_all(d)?;
    }
    let before = count_files(&corpus);
    let crashes_before = list_files(&artifacts);
    let started = std::time::Instant::now();
    let out = Command::new(bin)
        .env("BODYHAND_FUZZ_TARGET", target)
        .arg(&found)
        .arg(&corpus)
        .arg(format!("-runs={runs}"))
        .arg(format!("-max_total_time={seconds}"))
        .arg("-max_len=65536")
        .arg("-timeout=20")
        .arg("-rss_limit_mb=4096")
        .arg("-print_final_stats=1")
        .arg(format!("-artifact_prefix={}/", artifacts.display()))
        .output()
        .with_context(|| format!("running {}", bin.display()))?;
    let elapsed = started.elapsed().as_secs_f64();
    let log = String::from_utf8_lossy(&out.stderr).into_owned();
    std::fs::write(root.join("target/fuzz").join(format!("{target}.log")), &log)?;
    let stat = |key: &str| -> Option<u64> { log.lines().find_map(|l| l.strip_prefix(key).and_then(|r| r.trim().parse().ok())) };
    // The last status line holds the final coverage ("#N DONE cov: C ft: F ...").
    let status_line = log.lines().rev().find(|l| l.starts_with('#') && l.contains(" cov: ")).unwrap_or("");
    let field = |name: &str| -> u64 {
        let mut words = status_line.split_whitespace();
        while let Some(w) = words.next() {
            if w == name {
                return words.next().and_then(|v| v.parse().ok()).unwrap_or(0);
            }
        }
        0
    };
    let crashes: Vec<PathBuf> = list_files(&artifacts).into_iter().filter(|p| !crashes_before.contains(p)).collect();
    for c in &crashes {
        let name = c.file_name().expect("a file").to_string_lossy().into_owned();
        std::fs::copy(c, corpus.join(&name))?;
    }
    if crashes.is_empty() && !out.status.success() {
        bail!("{target}: the fuzzer stopped with {} and no crash input; see target/fuzz/{target}.log", out.status);
    }
    minimize_corpus(root, bin, target, &corpus, &found)?;
    Ok(Outcome {
        target: target.to_string(),
        executions: stat("stat::number_of_executed_units:").unwrap_or(0),
        seconds: elapsed,
        coverage: field("cov:"),
        features: field("ft:"),
        corpus_files: count_files(&corpus),
        corpus_files_before: before,
        crashes,
    })
}

/// Replaces the checked-in corpus by a smallest set of inputs (libFuzzer's set-cover merge)
/// that covers every feature the checked-in and the new inputs reach together; seeds
/// (`seed-*`) and regression inputs (`crash-*`, `timeout-*`, `oom-*`) always stay.
fn minimize_corpus(root: &Path, bin: &Path, target: &str, corpus: &Path, found: &Path) -> Result<()> {
    let merged = root.join("target/fuzz/merged").join(target);
    let _ = std::fs::remove_dir_all(&merged);
    std::fs::create_dir_all(&merged)?;
    let out = Command::new(bin)
        .env("BODYHAND_FUZZ_TARGET", target)
        .arg("-set_cover_merge=1")
        .arg("-max_len=65536")
        .arg("-timeout=20")
        .arg(&merged)
        .arg(corpus)
        .arg(found)
        .output()
        .context("merging the corpus")?;
    if !out.status.success() {
        bail!("{target}: merging the corpus failed: {}", String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or(""));
    }
    let kept = |p: &Path| {
        let n = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        ["seed-", "crash-", "timeout-", "oom-"].iter().any(|k| n.starts_with(k))
    };
    for f in list_files(corpus).into_iter().filter(|f| !kept(f)) {
        std::fs::remove_file(f)?;
    }
    for f in list_files(&merged) {
        let dest = corpus.join(f.file_name().expect("a file"));
        if !dest.exists() {
            std::fs::copy(&f, dest)?;
        }
    }
    Ok(())
}

fn list_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> =
        std::fs::read_dir(dir).map(|r| r.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_file()).collect()).unwrap_or_default();
    v.sort();
    v
}

fn count_files(dir: &Path) -> usize {
    list_files(dir).len()
}
