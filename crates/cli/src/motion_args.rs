//! The motion-source flags every command that reads motion files shares, turned into the
//! library's [`MotionSource`].

use bodyhand_motion::source::MotionSource;
use std::path::PathBuf;

/// Where to find rig mappings and body models for motion inputs, and overrides of what
/// the BVH conversion would otherwise detect.
#[derive(Debug, Clone, clap::Args)]
pub struct MotionSourceArgs {
    /// Rig mapping TOML for BVH input (default: built from the joint names and the
    /// skeleton's tree; `bodyhand motion map-rig` writes the built one to correct).
    #[arg(long)]
    pub mapping: Option<PathBuf>,
    /// Directory of rig mappings tried when the joint names and tree give no mapping.
    #[arg(long, default_value = "assets/rigs")]
    pub rigs: PathBuf,
    /// SMPL-family body model .npz for AMASS / GRAB parameter files, or a directory of
    /// them (the one whose path names the file's gender, e.g. SMPLX_FEMALE.npz or
    /// smplh/male/model.npz; `neutral` for a file without a gender).
    #[arg(long)]
    pub body_model: Option<PathBuf>,
    /// BVH length unit: m, cm, mm, inch, cmu (inch / 0.45) or metres per unit
    /// (default: the unit that makes the measured subject height plausible).
    #[arg(long)]
    pub unit: Option<String>,
    /// BVH up axis: x, y, z with an optional sign (default: measured from the motion).
    #[arg(long, allow_hyphen_values = true)]
    pub up: Option<String>,
    /// The direction the BVH subject faces in the file: x, y, z with an optional sign
    /// (default: the rest pose's facing, or the first frame's).
    #[arg(long, allow_hyphen_values = true)]
    pub forward: Option<String>,
    /// The subject's standing height (m): sets the BVH length unit from the measured height.
    #[arg(long = "subject-height")]
    pub subject_height: Option<f64>,
}

impl MotionSourceArgs {
    pub fn source(&self) -> MotionSource {
        MotionSource {
            mapping: self.mapping.clone(),
            rigs: self.rigs.clone(),
            body_model: self.body_model.clone(),
            unit: self.unit.clone(),
            up: self.up.clone(),
            forward: self.forward.clone(),
            subject_height: self.subject_height,
        }
    }
}
