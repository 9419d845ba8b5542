//! Benchmark suites: held-out reference motions with regime labels (design.md §12.1).
//!
//! A suite directory holds `suite.json` (this manifest) and the curated
//! `*.retarget.npz` clips it lists. `bodyhand suite build` makes one from the
//! synthesizer (seeds recorded, disjoint from training corpora); any directory of
//! retarget/curate outputs whose clips carry regime labels can be wrapped as a suite too.

use crate::env::PlantModel;
use crate::error::PlantError;
use crate::reference::PlantReference;
use bodyhand_coordination::GateConfig;
use bodyhand_hands::HandsConfig;
use bodyhand_retarget::RetargetedClip;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const REGIMES: [&str; 5] = ["low-activity", "locomotion", "manipulation", "close-bimanual", "gate-transition"];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteMotion {
    pub name: String,
    pub regime: String,
    /// Path of the curated clip, relative to the suite directory.
    pub file: String,
    /// Synthesizer seed of the source clip (None for recorded motion).
    pub seed: Option<u64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteManifest {
    pub name: String,
    /// Corpus seed the motions were synthesized from (None for wrapped corpora).
    pub corpus_seed: Option<u64>,
    pub per_regime: usize,
    pub motions: Vec<SuiteMotion>,
}

impl SuiteManifest {
    pub fn load(dir: &Path) -> Result<SuiteManifest, PlantError> {
        let path = dir.join("suite.json");
        let text = std::fs::read_to_string(&path).map_err(|source| PlantError::SuiteRead { file: path.clone(), source })?;
        let m: SuiteManifest = serde_json::from_str(&text).map_err(|source| PlantError::SuiteInvalid { file: path.clone(), source })?;
        if m.motions.is_empty() {
            return Err(PlantError::SuiteEmpty { file: path });
        }
        for mo in &m.motions {
            if !dir.join(&mo.file).is_file() {
                return Err(PlantError::SuiteMissingFile { file: path, motion: mo.name.clone(), missing: mo.file.clone() });
            }
        }
        Ok(m)
    }

    /// Wraps a directory of retargeted clips with regime labels as a suite (no seeds).
    pub fn wrap(dir: &Path, name: &str) -> Result<SuiteManifest, PlantError> {
        let mut motions = Vec::new();
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|source| PlantError::ListDir { dir: dir.to_path_buf(), source })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.to_string_lossy().ends_with(".retarget.npz"))
            .collect();
        files.sort();
        for p in files {
            let clip = RetargetedClip::load(&p)?;
            let regime = clip.meta.regime.clone().ok_or_else(|| PlantError::NoRegime { file: p.clone() })?;
            motions.push(SuiteMotion {
                name: clip.meta.name.clone(),
                regime,
                file: p.file_name().unwrap().to_string_lossy().into_owned(),
                seed: None,
            });
        }
        if motions.is_empty() {
            return Err(PlantError::NoClips { dir: dir.to_path_buf() });
        }
        Ok(SuiteManifest { name: name.to_string(), corpus_seed: None, per_regime: 0, motions })
    }

    pub fn seeds(&self) -> Vec<u64> {
        self.motions.iter().filter_map(|m| m.seed).collect()
    }
}

/// Builds the plant references of every suite motion, in parallel.
pub fn load_references(
    model: &PlantModel,
    hands_cfg: Option<&HandsConfig>,
    gate_cfg: &GateConfig,
    dir: &Path,
    suite: &SuiteManifest,
) -> Result<Vec<PlantReference>, PlantError> {
    suite
        .motions
        .par_iter()
        .map(|m| {
            let path = dir.join(&m.file);
            let clip = RetargetedClip::load(&path)?;
            let mut r = PlantReference::build(&model.robot, &model.sites, hands_cfg, gate_cfg, &clip)
                .map_err(|e| PlantError::Reference { file: path.clone(), source: Box::new(e) })?;
            r.regime = Some(m.regime.clone());
            Ok(r)
        })
        .collect()
}
