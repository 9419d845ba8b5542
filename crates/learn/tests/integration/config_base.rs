//! `base` chains in training configs: a curriculum of many stages, each file naming the one
//! before it, resolves with the last word winning; a chain that loops is refused by name.

use bodyhand_learn::TrainConfig;
use bodyhand_policy::config::ConfigError;
use std::path::{Path, PathBuf};

fn cartpole() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/cartpole.toml")
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_long_base_chain_resolves_with_the_last_word_winning() {
    let dir = tempfile::tempdir().unwrap();
    let root = TrainConfig::load(&cartpole()).unwrap();
    write(dir.path(), "stage0.toml", &format!("base = {:?}\n[runner]\nseed = 100\n", cartpole().display().to_string()));
    // Twelve stages: longer than the old loader's limit of 8.
    for i in 1..=12 {
        let extra = if i == 5 { "save_interval = 7\n" } else { "" };
        write(dir.path(), &format!("stage{i}.toml"), &format!("base = \"stage{}.toml\"\n[runner]\nseed = {}\n{extra}", i - 1, 100 + i));
    }
    let cfg = TrainConfig::load(&dir.path().join("stage12.toml")).unwrap();
    assert_eq!(cfg.runner.seed, 112);
    // Set by stage 5 only, and kept by the seven files above it, whose [runner] tables merge.
    assert_eq!(cfg.runner.save_interval, 7);
    assert_eq!(cfg.runner.max_iterations, root.runner.max_iterations);
    assert_eq!(cfg.task.name, root.task.name);
    assert_eq!(cfg.task.num_envs, root.task.num_envs);
}

#[test]
fn a_base_chain_that_loops_is_refused_naming_its_files() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "a.toml", "base = \"b.toml\"\n[runner]\nseed = 1\n");
    write(dir.path(), "b.toml", "base = \"sub/../a.toml\"\n");
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    let err = TrainConfig::load(&dir.path().join("a.toml")).unwrap_err();
    let ConfigError::Invalid { msg, .. } = &err else { panic!("expected an invalid-config error, got {err:?}") };
    assert!(msg.contains("cycle"), "{msg}");
    assert!(msg.contains("a.toml") && msg.contains("b.toml"), "{msg}");
    // A file naming itself is the shortest loop.
    write(dir.path(), "self.toml", "base = \"self.toml\"\n");
    assert!(matches!(TrainConfig::load(&dir.path().join("self.toml")), Err(ConfigError::Invalid { .. })));
}
