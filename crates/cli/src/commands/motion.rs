//! `bodyhand motion <cmd>`: inspect and convert human motion files (BVH of any rig, SMPL
//! parameter files, canonical clips). Each subcommand is one variant of [`Cmd`]; the
//! synthesizer's `synth` / `synth-corpus` live in motion_synth.rs.

use crate::motion_args::MotionSourceArgs;
use crate::report::Ctx;
use anyhow::{bail, Context, Result};
use bodyhand_motion::bvh::Bvh;
use bodyhand_motion::canonical::HumanClip;
use bodyhand_motion::clipfile::{is_clip_file, load_clip, save_clip};
use bodyhand_motion::rig::{UpAxisChoice, FINGERS};
use bodyhand_motion::source::MotionSource;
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
        /// For BVH: print the rig mapping built (canonical joint <- source joint, and why)
        /// and how sure it is.
        #[arg(long)]
        explain: bool,
        #[command(flatten)]
        source: MotionSourceArgs,
    },
    /// Write the rig mapping a BVH file gets (built from its joint names and tree) as a
    /// mapping TOML to correct and pass back with --mapping.
    MapRig {
        file: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        source: MotionSourceArgs,
    },
    /// Convert a motion file to a canonical clip (.hclip binary, or .clip.json).
    Convert {
        input: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        source: MotionSourceArgs,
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
        Cmd::Inspect { file, explain, source } => inspect(ctx, &file, &source.source(), explain),
        Cmd::MapRig { file, out, source } => map_rig(ctx, &file, &out, &source.source()),
        Cmd::Synth(a) => super::motion_synth::run_synth(ctx, a),
        Cmd::SynthCorpus(a) => super::motion_synth::run_synth_corpus(ctx, a),
        Cmd::Convert { input, out, source, fps, mirror, start, end } => {
            let (mut clip, _) = load_any(&input, &source.source())?;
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
    if ext == "npz" {
        let c = source.convert_smpl(path)?;
        let info = json!({
            "format": "smpl parameters",
            "layout": c.layout,
            "surface_model": c.surface_model,
            "gender": c.gender,
            "body_model": c.body_model,
            "rig_family": format!("smpl ({})", c.surface_model),
            "rig_confidence": 1.0,
            "unit_detected": "m",
            "up_axis_detected": c.world_up,
            "rest_pose": "t-pose",
            "root_speed_p95_m_s": c.root_speed_p95,
            "hands_captured": c.hands_captured,
            "finger_mask": c.clip.flags.finger_mask,
            "explain": c.notes,
        });
        return Ok((c.clip, info));
    }
    if ext != "bvh" {
        return Ok((source.load(path)?, json!({"format": "unknown"})));
    }
    let (bvh, choice, c) = source.convert_bvh(path)?;
    let choice_name = |u: UpAxisChoice| match u {
        UpAxisChoice::Detected => "detected",
        UpAxisChoice::FromMapping => "mapping",
        UpAxisChoice::Override => "override",
    };
    let info = json!({
        "format": "bvh",
        "joints": bvh.joints.len(),
        "channels": bvh.num_channels(),
        "mapping_file": choice.mapping.path.display().to_string(),
        "mapping_from": choice.how,
        "rig_family": choice.family,
        "rig_confidence": choice.confidence,
        "up_axis": c.up_axis,
        "up_axis_detected": c.up_axis,
        "up_axis_from": choice_name(c.up_choice),
        "forward_axis": c.forward_axis,
        "metres_per_unit": c.metres_per_unit,
        "unit_detected": c.unit_name,
        "unit_from": if c.unit_detected { "detected" } else if source.unit.is_some() || source.subject_height.is_some() { "override" } else { "mapping" },
        "rest_pose": c.rest_pose.name(),
        "height_from": c.height_from,
        "finger_mask": c.finger_mask,
        "explain": choice.explain,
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
        "finger_mask": clip.flags.finger_mask,
        "subject_height_m": clip.subject_height,
        "root_path_length_m": root_path,
        "inter_wrist_mean_m": mean,
        "inter_wrist_min_m": min,
        "regime": clip.regime,
        "mirrored": clip.flags.mirrored,
    })
}

fn mask_text(mask: &[bool; 10]) -> String {
    if mask.iter().all(|x| *x) {
        return "yes (all ten from the source)".into();
    }
    if !mask.iter().any(|x| *x) {
        return "no (neutral open hand)".into();
    }
    let from: Vec<String> = (0..10).filter(|&i| mask[i]).map(|i| format!("{} {}", ["left", "right"][i / 5], FINGERS[i % 5])).collect();
    format!("partly: {} from the source, the rest neutral", from.join(", "))
}

fn inspect(ctx: &Ctx, file: &Path, source: &MotionSource, explain: bool) -> Result<()> {
    let (clip, info) = load_any(file, source)?;
    let mut v = summary(&clip);
    v["file"] = json!(file.display().to_string());
    v["source"] = info.clone();
    for k in ["rig_family", "rig_confidence", "unit_detected", "up_axis_detected", "rest_pose"] {
        if let Some(x) = info.get(k) {
            v[k] = x.clone();
        }
    }
    if !explain {
        if let Some(s) = v["source"].as_object_mut() {
            s.remove("explain");
        }
    }
    ctx.emit(&v, || {
        let mut s = format!(
            "{}: {} frames at {:.3} fps ({:.2} s), rig {}, fingers {}, subject {:.3} m\n  root path (horizontal) {:.3} m, inter-wrist distance mean {:.3} m, min {:.3} m",
            file.display(),
            clip.frames.len(),
            clip.fps,
            clip.duration(),
            clip.mapping,
            mask_text(&clip.flags.finger_mask),
            clip.subject_height,
            v["root_path_length_m"].as_f64().unwrap_or(0.0),
            v["inter_wrist_mean_m"].as_f64().unwrap_or(0.0),
            v["inter_wrist_min_m"].as_f64().unwrap_or(0.0),
        );
        if v["source"]["format"] == "smpl parameters" {
            let src = &v["source"];
            s += &format!(
                "\n  SMPL: layout {}, {} poses, gender {}, body model {}; world up {}, root speed p95 {:.2} m/s",
                src["layout"].as_str().unwrap_or("?"),
                src["surface_model"].as_str().unwrap_or("?"),
                src["gender"].as_str().unwrap_or("none"),
                src["body_model"].as_str().unwrap_or("?"),
                src["up_axis_detected"].as_str().unwrap_or("?"),
                src["root_speed_p95_m_s"].as_f64().unwrap_or(0.0),
            );
            if explain {
                for l in src["explain"].as_array().into_iter().flatten() {
                    s += &format!("\n    {}", l.as_str().unwrap_or(""));
                }
            }
        }
        if v["source"]["format"] == "bvh" {
            let src = &v["source"];
            s += &format!(
                "\n  BVH: {} joints, {} channels; up axis {} ({}), forward {}, unit {} = {} m ({}); rest pose {}; height from the {}",
                src["joints"],
                src["channels"],
                src["up_axis"].as_str().unwrap_or("?"),
                src["up_axis_from"].as_str().unwrap_or("?"),
                src["forward_axis"].as_str().unwrap_or("?"),
                src["unit_detected"].as_str().unwrap_or("?"),
                src["metres_per_unit"],
                src["unit_from"].as_str().unwrap_or("?"),
                src["rest_pose"].as_str().unwrap_or("?"),
                src["height_from"].as_str().unwrap_or("?"),
            );
            if explain {
                s += &format!("\n  mapping ({}, family {}, confidence {:.2}):", src["mapping_from"].as_str().unwrap_or("?"), src["rig_family"].as_str().unwrap_or("?"), src["rig_confidence"].as_f64().unwrap_or(0.0));
                for l in src["explain"].as_array().into_iter().flatten() {
                    s += &format!("\n    {}", l.as_str().unwrap_or(""));
                }
            }
        }
        s
    });
    Ok(())
}

fn map_rig(ctx: &Ctx, file: &Path, out: &Path, source: &MotionSource) -> Result<()> {
    if !file.exists() {
        bail!("{}: no such file", file.display());
    }
    let bvh = Bvh::load(file)?;
    let choice = source.mapping_for(&bvh, file)?;
    // Convert once so a mapping that cannot convert the file is not written.
    let c = bodyhand_motion::rig::convert_with(&bvh, &choice.mapping, &file.display().to_string(), &source.options()?)?;
    let header = format!(
        "Rig mapping for {} ({} joints), {} (family {}, confidence {:.2}).\nMeasured: up {}, unit {}, rest pose {}, subject {:.3} m. Edit and pass with --mapping.\n{}",
        file.display(),
        bvh.joints.len(),
        choice.how,
        choice.family,
        choice.confidence,
        c.up_axis,
        c.unit_name,
        c.rest_pose.name(),
        c.clip.subject_height,
        choice.explain.join("\n")
    );
    let text = choice.mapping.to_toml(&header);
    bodyhand_fileio::write_atomic(out, text.as_bytes()).with_context(|| format!("{}: cannot write", out.display()))?;
    let v = json!({"file": file.display().to_string(), "out": out.display().to_string(), "rig_family": choice.family, "rig_confidence": choice.confidence, "finger_mask": c.finger_mask});
    ctx.emit(&v, || {
        format!(
            "{} -> {}: mapping ({}, family {}, confidence {:.2})",
            file.display(),
            out.display(),
            choice.how,
            choice.family,
            choice.confidence
        )
    });
    Ok(())
}
