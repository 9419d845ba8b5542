//! Turning a user's motion file into a canonical clip: canonical clip files as they
//! are, BVH through a rig mapping (given, or detected among `assets/rigs/*.toml`), and
//! SMPL-family `.npz` parameter files through a user-supplied body model.

use anyhow::{bail, Context, Result};
use bodyhand_motion::bvh::Bvh;
use bodyhand_motion::canonical::HumanClip;
use bodyhand_motion::rig::{detect_rig, load_rig_dir, to_canonical, RigMapping};
use std::path::{Path, PathBuf};

/// Where to find rig mappings and body models for motion inputs.
#[derive(Debug, Clone, clap::Args)]
pub struct MotionSource {
    /// Rig mapping TOML for BVH input (default: detected from the joint names).
    #[arg(long)]
    pub mapping: Option<PathBuf>,
    /// Directory of rig mappings searched when --mapping is not given.
    #[arg(long, default_value = "assets/rigs")]
    pub rigs: PathBuf,
    /// SMPL-family body model .npz for AMASS / GRAB parameter files.
    #[arg(long)]
    pub body_model: Option<PathBuf>,
}

impl MotionSource {
    pub fn load(&self, path: &Path) -> Result<HumanClip> {
        if bodyhand_motion::clipfile::is_clip_file(path) {
            return Ok(bodyhand_motion::clipfile::load_clip(path)?);
        }
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        match ext.as_str() {
            "bvh" => {
                let bvh = Bvh::load(path)?;
                let mapping = match &self.mapping {
                    Some(m) => RigMapping::load(m)?,
                    None => {
                        let all = load_rig_dir(&self.rigs).with_context(|| format!("loading rig mappings from {}", self.rigs.display()))?;
                        let names: Vec<&str> = bvh.joints.iter().map(|j| j.name.as_str()).collect();
                        match detect_rig(&all, &names) {
                            Some(m) => m.clone(),
                            None => bail!("{}: no rig mapping in {} matches its joint names; pass --mapping", path.display(), self.rigs.display()),
                        }
                    }
                };
                Ok(to_canonical(&bvh, &mapping, &path.display().to_string())?)
            }
            "npz" => {
                let model = self.body_model.as_ref().with_context(|| format!("{}: SMPL parameter files need --body-model", path.display()))?;
                Ok(bodyhand_motion::smpl::load_smpl_clip(path, model)?.clip)
            }
            _ => bail!("{}: unknown motion format (expected .bvh, a canonical clip, or an SMPL .npz)", path.display()),
        }
    }
}

/// The motion files named by `input`: the file itself, or a directory's motion files
/// (sorted), ignoring manifests and derived outputs.
pub fn motion_files(input: &Path) -> Result<Vec<PathBuf>> {
    if input.is_file() {
        return Ok(vec![input.to_path_buf()]);
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(input)
        .with_context(|| format!("{}: cannot read directory", input.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let n = p.file_name().and_then(|s| s.to_str()).unwrap_or("");
            n.ends_with(".bvh") || n.ends_with(".hclip") || n.ends_with(".clip.json")
        })
        .collect();
    v.sort();
    if v.is_empty() {
        bail!("{}: no motion files (.bvh, .hclip, .clip.json)", input.display());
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
