// Shared by the integration tests: the bundled robot and its hand configuration.
#![allow(dead_code)]

use bodyhand_hands::HandsConfig;
use bodyhand_robot::Robot;
use std::path::PathBuf;

pub fn profile() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/ao29/ao29.toml")
}

pub fn robot() -> Robot {
    Robot::load(profile()).expect("bundled ao29 profile loads")
}

pub fn config() -> HandsConfig {
    HandsConfig::load(&HandsConfig::path_next_to(&profile())).expect("bundled hands.toml loads")
}
