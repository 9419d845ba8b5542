//! Shared fixtures: ao29, the bundled configurations, and plant references made by the
//! project's own pipeline (synthesizer → triaxial calibration → body IK).

#![allow(dead_code)]

use bodyhand_calibrate::{calibrate, Mode, PairSet};
use bodyhand_motion::synth::{synthesize_clip, Regime};
use bodyhand_plant::{load_setup, PlantReference, PlantSetup};
use bodyhand_retarget::{IkConfig, Retargeter};
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub fn setup() -> PlantSetup {
    let r = root();
    load_setup(&r.join("assets/robots/ao29/ao29.toml"), Some(&r.join("configs/plant.toml")), Some(&r.join("configs/gate.toml"))).unwrap()
}

/// ao29's triaxial calibration from its bundled pairs.
pub fn calibration(setup: &PlantSetup) -> bodyhand_calibrate::Calibration {
    let pairs_path = root().join("assets/calibration/ao29_pairs.json");
    let pairs = PairSet::load(&pairs_path).unwrap();
    calibrate(&setup.model.robot, &pairs, Mode::Triaxial, &pairs_path).unwrap()
}

/// A plant reference of a synthesized clip (regime, seconds, seed).
pub fn reference(setup: &PlantSetup, regime: Regime, seconds: f64, seed: u64) -> Arc<PlantReference> {
    reference_and_height(setup, regime, seconds, seed).0
}

/// [`reference`] and the clip's subject height (m), which the live reference scales by.
pub fn reference_and_height(setup: &PlantSetup, regime: Regime, seconds: f64, seed: u64) -> (Arc<PlantReference>, f64) {
    let robot = &setup.model.robot;
    let cal = calibration(setup);
    let synth = synthesize_clip(regime, seconds, seed).unwrap();
    let bvh = synth.to_bvh().unwrap();
    let mapping = bodyhand_motion::rig::RigMapping::load(&root().join("assets/rigs/soma.toml")).unwrap();
    let mut human = bodyhand_motion::rig::to_canonical(&bvh, &mapping, "synth").unwrap();
    human.regime = Some(regime.name().to_string());
    let rt = Retargeter::new(robot, &cal, IkConfig::default()).unwrap();
    let mut ik = rt.solver();
    let clip = rt.retarget(&mut ik, &human);
    (
        Arc::new(PlantReference::build(robot, &setup.model.sites, setup.hands_cfg.as_ref(), &setup.gate_cfg, &clip).unwrap()),
        human.subject_height,
    )
}
