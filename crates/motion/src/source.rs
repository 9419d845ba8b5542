//! The motion-source choice: a user's motion file in, a canonical clip out. Canonical
//! clip files as they are, BVH through a rig mapping (given, or built from the joint
//! names and the tree, or a shipped `assets/rigs/*.toml` whose joints the file has), and
//! SMPL-family `.npz` parameter files through a user-supplied body model. The command
//! line and the Python package both build a [`MotionSource`] from their own flags.

use crate::bvh::Bvh;
use crate::canonical::HumanClip;
use crate::rig::{convert_with, detect_mapping, detect_rig, load_rig_dir, unit_scale, Conversion, ConvertOptions, RigMapping};
use crate::MotionError;
use std::path::{Path, PathBuf};

/// Why a motion input could not be read: one line naming the file (or the option) and the
/// problem; an underlying error is the `source`.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error(transparent)]
    Motion(#[from] MotionError),
    #[error("--unit {0:?}: expected m, cm, mm, inch, cmu, ft or metres per unit")]
    Unit(String),
    #[error("loading rig mappings from {}", dir.display())]
    RigDir { dir: PathBuf, source: MotionError },
    /// Neither the joint names and tree nor a shipped mapping fit the BVH file.
    #[error(transparent)]
    NoMapping(crate::rig::DetectError),
    #[error("{}: SMPL parameter files need --body-model", file.display())]
    BodyModel { file: PathBuf },
    #[error("{}: unknown motion format (expected .bvh, a canonical clip, or an SMPL .npz)", file.display())]
    Format { file: PathBuf },
    #[error("{}: cannot read directory", dir.display())]
    ReadDir { dir: PathBuf, source: std::io::Error },
    #[error("{}: no motion files (.bvh, .hclip, .clip.json, SMPL .npz)", dir.display())]
    NoMotionFiles { dir: PathBuf },
}

type Result<T, E = InputError> = std::result::Result<T, E>;

/// Where to find rig mappings and body models for motion inputs, and overrides of what
/// the BVH conversion would otherwise detect.
#[derive(Debug, Clone)]
pub struct MotionSource {
    /// Rig mapping TOML for BVH input (None: built from the joint names and the
    /// skeleton's tree).
    pub mapping: Option<PathBuf>,
    /// Directory of rig mappings tried when the joint names and tree give no mapping.
    pub rigs: PathBuf,
    /// SMPL-family body model .npz for AMASS / GRAB parameter files, or a directory of
    /// them (the one whose path names the file's gender, e.g. SMPLX_FEMALE.npz or
    /// smplh/male/model.npz; `neutral` for a file without a gender).
    pub body_model: Option<PathBuf>,
    /// BVH length unit: m, cm, mm, inch, cmu (inch / 0.45) or metres per unit
    /// (default: the unit that makes the measured subject height plausible).
    pub unit: Option<String>,
    /// BVH up axis: x, y, z with an optional sign (default: measured from the motion).
    pub up: Option<String>,
    /// The direction the BVH subject faces in the file: x, y, z with an optional sign
    /// (default: the rest pose's facing, or the first frame's).
    pub forward: Option<String>,
    /// The subject's standing height (m): sets the BVH length unit from the measured height.
    pub subject_height: Option<f64>,
}

impl Default for MotionSource {
    fn default() -> MotionSource {
        MotionSource {
            mapping: None,
            rigs: PathBuf::from("assets/rigs"),
            body_model: None,
            unit: None,
            up: None,
            forward: None,
            subject_height: None,
        }
    }
}

/// How the mapping of a BVH file was found.
#[derive(Debug, Clone)]
pub struct MappingChoice {
    pub mapping: RigMapping,
    pub family: String,
    pub confidence: f64,
    /// "given" (--mapping), "detected" (names and tree), "shipped" (a mapping in --rigs).
    pub how: &'static str,
    pub explain: Vec<String>,
}

impl MotionSource {
    pub fn options(&self) -> Result<ConvertOptions> {
        let metres_per_unit = match &self.unit {
            Some(u) => Some(unit_scale(u).ok_or_else(|| InputError::Unit(u.clone()))?),
            None => None,
        };
        Ok(ConvertOptions { metres_per_unit, up: self.up.clone(), forward: self.forward.clone(), subject_height: self.subject_height })
    }

    /// The mapping for a BVH file: --mapping, else the one built from names and tree,
    /// else a shipped mapping whose joints the file has.
    pub fn mapping_for(&self, bvh: &Bvh, path: &Path) -> Result<MappingChoice> {
        if let Some(m) = &self.mapping {
            let mapping = RigMapping::load(m)?;
            let family = mapping.name.clone();
            return Ok(MappingChoice {
                mapping,
                family,
                confidence: 1.0,
                how: "given",
                explain: vec![format!("mapping given: {}", m.display())],
            });
        }
        let detection = detect_mapping(bvh, &path.display().to_string());
        match detection {
            Ok(d) => {
                Ok(MappingChoice { mapping: d.mapping, family: d.family, confidence: d.confidence, how: "detected", explain: d.explain })
            }
            Err(e) => {
                let all = load_rig_dir(&self.rigs).map_err(|source| InputError::RigDir { dir: self.rigs.clone(), source })?;
                let names: Vec<&str> = bvh.joints.iter().map(|j| j.name.as_str()).collect();
                match detect_rig(&all, &names) {
                    Some(m) => Ok(MappingChoice {
                        mapping: m.clone(),
                        family: m.name.clone(),
                        confidence: 1.0,
                        how: "shipped",
                        explain: vec![format!(
                            "names and tree gave no mapping ({e}); shipped mapping {} names every joint",
                            m.path.display()
                        )],
                    }),
                    None => Err(InputError::NoMapping(e)),
                }
            }
        }
    }

    /// Loads and converts a BVH file.
    pub fn convert_bvh(&self, path: &Path) -> Result<(Bvh, MappingChoice, Conversion)> {
        let bvh = Bvh::load(path)?;
        let choice = self.mapping_for(&bvh, path)?;
        let mut conv = convert_with(&bvh, &choice.mapping, &path.display().to_string(), &self.options()?)?;
        if choice.how == "detected" {
            conv.clip.mapping = format!("{} (detected from the joint names and tree, confidence {:.2})", choice.family, choice.confidence);
        }
        Ok((bvh, choice, conv))
    }

    /// Loads an SMPL-family parameter file with `--body-model` (a model file, or a
    /// directory holding one per gender).
    pub fn convert_smpl(&self, path: &Path) -> Result<crate::smpl::SmplConversion> {
        let model = self.body_model.as_ref().ok_or_else(|| InputError::BodyModel { file: path.to_path_buf() })?;
        Ok(crate::smpl::load_smpl_clip(path, model)?)
    }

    pub fn load(&self, path: &Path) -> Result<HumanClip> {
        if crate::clipfile::is_clip_file(path) {
            return Ok(crate::clipfile::load_clip(path)?);
        }
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        match ext.as_str() {
            "bvh" => Ok(self.convert_bvh(path)?.2.clip),
            "npz" => Ok(self.convert_smpl(path)?.clip),
            _ => Err(InputError::Format { file: path.to_path_buf() }),
        }
    }
}

/// The motion files named by `input`: the file itself, or a directory's motion files
/// (sorted: BVH, canonical clips, SMPL `.npz`), ignoring manifests and derived outputs.
pub fn motion_files(input: &Path) -> Result<Vec<PathBuf>> {
    if input.is_file() {
        return Ok(vec![input.to_path_buf()]);
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(input)
        .map_err(|source| InputError::ReadDir { dir: input.to_path_buf(), source })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let n = p.file_name().and_then(|s| s.to_str()).unwrap_or("");
            // SMPL parameter files too (an AMASS subject folder), but not retargeted clips
            // or AMASS's per-subject shape.npz (betas and gender only).
            let smpl = n.ends_with(".npz") && !n.ends_with(".retarget.npz") && n != "shape.npz";
            n.ends_with(".bvh") || n.ends_with(".hclip") || n.ends_with(".clip.json") || smpl
        })
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(InputError::NoMotionFiles { dir: input.to_path_buf() });
    }
    Ok(v)
}

/// Regime labels (and mirror relations) from a synthesized corpus's `manifest.json`
/// next to the clips, keyed by file stem.
pub fn corpus_labels(dir: &Path) -> std::collections::HashMap<String, String> {
    let mut out = std::collections::HashMap::new();
    let Ok(text) = std::fs::read_to_string(dir.join("manifest.json")) else { return out };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else { return out };
    for c in v["clips"].as_array().into_iter().flatten() {
        if let (Some(file), Some(regime)) = (c["file"].as_str(), c["regime"].as_str()) {
            let stem = file.split('.').next().unwrap_or(file).to_string();
            out.insert(stem, regime.to_string());
        }
    }
    out
}
