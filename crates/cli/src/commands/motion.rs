//! `bodyhand motion <cmd>`: inspect and convert human motion files (BVH of any rig, SMPL
//! parameter files, canonical clips). Each subcommand is one variant of [`Cmd`]; the
//! synthesizer's `synth` / `synth-corpus` live in motion_synth.rs.

use crate::inputs::MotionSource;
use crate::report::Ctx;
use anyhow::{bail, Context, Result};
use bodyhand_motion::bvh::Bvh;
use bodyhand_motion::canonical::HumanClip;
use bodyhand_motion::clipfile::{is_clip_file, load_clip, save_clip};
use bodyhand_motion::rig::{convert, detect_rig, load_rig_dir, RigMapping, UpAxisChoice};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// Summary of a motion file: fps, frames, rig, fingers, subject height, root path,
    /// inter-wrist distances (and, for BVH, the detected axes and unit).
    Inspect {
        /// BVH, canonical clip (.hclip / .clip.json) or SMPL .npz (with --body-model).
        file: PathBuf,
        #[command(flatten)]
        source: MotionSource,
    },
    /// Convert a motion file to a canonical clip (.hclip binary, or .clip.json).
    Convert {
        input: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        source: MotionSource,
        /// Resample to this frame rate (slerp for rotations).
        #[arg(long)]
        fps: Option<f64>,
        /// Mirror left/right (sagittal reflection).
        #[arg(long)]
        mirror: bool,
        /// Keep frames from this time on (s).
        #[arg(long)]
        start: Option<f64>,
        /// Keep frames up to this time (s).
        #[arg(long)]
        end: Option<f64>,
    },
    /// Synthesize one clip (SOMA-rig BVH, 120 Hz) of a motion regime.
    Synth(super::motion_synth::SynthArgs),
    /// Synthesize a corpus: <per-regime> clips of each of the five regimes + manifest.json.
    SynthCorpus(super::motion_synth::SynthCorpusArgs),
}

pub fn run(ctx: &Ctx, args: Args) -> Result<()> {
    match args.cmd {
        Cmd::Inspect { file, source } => inspect(ctx, &file, &source),
        Cmd::Synth(a) => super::motion_synth::run_synth(ctx, a),
        Cmd::SynthCorpus(a) => super::motion_synth::run_synth_corpus(ctx, a),
        Cmd::Convert { input, out, source, fps, mirror, start, end } => {
            let (mut clip, _) = load_any(&input, &source)?;
            if start.is_some() || end.is_some() {
                clip = bodyhand_motion::ops::trim(&clip, start.unwrap_or(0.0), end.unwrap_or(clip.duration()))?;
            }
            if let Some(f) = fps {
                clip = bodyhand_motion::ops::resample(&clip, f)?;
            }
            if mirror {
                clip = bodyhand_motion::ops::mirror(&clip);
            }
            save_clip(&clip, &out)?;
            let mut v = summary(&clip);
            v["out"] = json!(out.display().to_string());
            ctx.emit(&v, || format!("{} -> {}: {} frames at {} fps", input.display(), out.display(), clip.frames.len(), clip.fps));
            Ok(())
        }
    }
}

/// Loads any supported file; for BVH also returns what the conversion detected.
fn load_any(path: &Path, source: &MotionSource) -> Result<(HumanClip, Value)> {
    if !path.exists() {
        bail!("{}: no such file", path.display());
    }
    if is_clip_file(path) {
        return Ok((load_clip(path)?, json!({"format": "canonical clip"})));
    }
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if ext != "bvh" {
        return Ok((source.load(path)?, json!({"format": if ext == "npz" { "smpl parameters" } else { "unknown" }})));
    }
    let bvh = Bvh::load(path)?;
    let mapping = match &source.mapping {
        Some(m) => RigMapping::load(m)?,
        None => {
            let all = load_rig_dir(&source.rigs).with_context(|| format!("loading rig mappings from {}", source.rigs.display()))?;
            let names: Vec<&str> = bvh.joints.iter().map(|j| j.name.as_str()).collect();
            match detect_rig(&all, &names) {
                Some(m) => m.clone(),
                None => bail!("{}: no rig mapping in {} matches its joint names; pass --mapping", path.display(), source.rigs.display()),
            }
        }
    };
    let c = convert(&bvh, &mapping, &path.display().to_string())?;
    let info = json!({
        "format": "bvh",
        "joints": bvh.joints.len(),
        "channels": bvh.num_channels(),
        "mapping_file": mapping.path.display().to_string(),
        "up_axis": c.up_axis,
        "up_axis_detected": c.up_choice == UpAxisChoice::Detected,
        "forward_axis": c.forward_axis,
        "metres_per_unit": c.metres_per_unit,
        "unit_detected": c.unit_detected,
    });
    Ok((c.clip, info))
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn summary(clip: &HumanClip) -> Value {
    let root_path: f64 = clip
        .frames
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0].body_pos[0], w[1].body_pos[0]);
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
        })
        .sum();
    let wrist: Vec<f64> = clip.frames.iter().map(|f| dist(f.body_pos[20], f.body_pos[21])).collect();
    let mean = wrist.iter().sum::<f64>() / wrist.len().max(1) as f64;
    let min = wrist.iter().copied().fold(f64::INFINITY, f64::min);
    json!({
        "name": clip.name,
        "fps": clip.fps,
        "frames": clip.frames.len(),
        "duration_s": clip.duration(),
        "rig": clip.mapping,
        "has_fingers": !clip.flags.no_fingers_in_source,
        "subject_height_m": clip.subject_height,
        "root_path_length_m": root_path,
        "inter_wrist_mean_m": mean,
        "inter_wrist_min_m": min,
        "regime": clip.regime,
        "mirrored": clip.flags.mirrored,
    })
}

fn inspect(ctx: &Ctx, file: &Path, source: &MotionSource) -> Result<()> {
    let (clip, info) = load_any(file, source)?;
    let mut v = summary(&clip);
    v["file"] = json!(file.display().to_string());
    v["source"] = info;
    ctx.emit(&v, || {
        let mut s = format!(
            "{}: {} frames at {:.3} fps ({:.2} s), rig {}, fingers {}, subject {:.3} m\n  root path (horizontal) {:.3} m, inter-wrist distance mean {:.3} m, min {:.3} m",
            file.display(),
            clip.frames.len(),
            clip.fps,
            clip.duration(),
            clip.mapping,
            if clip.flags.no_fingers_in_source { "no (neutral open hand)" } else { "yes" },
            clip.subject_height,
            v["root_path_length_m"].as_f64().unwrap_or(0.0),
            v["inter_wrist_mean_m"].as_f64().unwrap_or(0.0),
            v["inter_wrist_min_m"].as_f64().unwrap_or(0.0),
        );
        if v["source"]["format"] == "bvh" {
            let src = &v["source"];
            s += &format!(
                "\n  BVH: {} joints, {} channels; up axis {} ({}), forward {}, {} m per unit ({})",
                src["joints"],
                src["channels"],
                src["up_axis"].as_str().unwrap_or("?"),
                if src["up_axis_detected"] == true { "detected" } else { "from the mapping" },
                src["forward_axis"].as_str().unwrap_or("?"),
                src["metres_per_unit"],
                if src["unit_detected"] == true { "detected" } else { "from the mapping" },
            );
        }
        s
    });
    Ok(())
}
