//! `bodyhand retarget`: canonical clips -> robot motion on all cores (resumable), and
//! `--compare scalar,triaxial`, Table I (design.md §6.5) on the same clips.

use crate::motion_args::MotionSourceArgs;
use crate::report::Ctx;
use anyhow::{bail, Context, Result};
use bodyhand_calibrate::{calibrate, Calibration, Mode, PairSet};
use bodyhand_motion::source::{corpus_labels, motion_files, MotionSource};
use bodyhand_retarget::shard::{merge_manifests, Shard};
use bodyhand_retarget::{Export, Manifest};
use bodyhand_robot::Robot;
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    /// Calibration JSON from `bodyhand calibrate` (not with --compare).
    #[arg(long)]
    calib: Option<PathBuf>,
    /// A motion file or a directory of them.
    #[arg(long)]
    input: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Extra outputs per clip: beyondmimic (motion .npz), soma-csv.
    #[arg(long, value_delimiter = ',')]
    export: Vec<Export>,
    /// Compare calibration modes on the same clips, e.g. scalar,triaxial (Table I).
    #[arg(long, value_delimiter = ',')]
    compare: Vec<Mode>,
    /// Paired poses, used with --compare to calibrate each mode.
    #[arg(long, default_value = "assets/calibration/ao29_pairs.json")]
    pairs: PathBuf,
    /// Retarget only shard I of N (0-based; clips assigned by name), writing
    /// manifest.shard-I-of-N.json into --out; every shard may run at once, on any machine
    /// sharing --out. Join them with --merge-shards N.
    #[arg(long, conflicts_with_all = ["compare", "merge_shards"])]
    shard: Option<Shard>,
    /// Join the N shard manifests in --out into manifest.json (after every shard of
    /// --input has finished; refuses while one is missing).
    #[arg(long, value_name = "N", conflicts_with = "compare")]
    merge_shards: Option<usize>,
    /// Also draw each retargeted clip as a PNG strip (human skeleton beside the robot, a
    /// few frames, front and side views): the PNG for a single input file, a folder with
    /// one `<clip>.png` per clip for a directory.
    #[arg(long, conflicts_with_all = ["compare", "merge_shards"])]
    strip: Option<PathBuf>,
    /// Frames (columns) of each strip, evenly spaced over the clip.
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u16).range(1..=24))]
    strip_frames: u16,
    #[command(flatten)]
    source: MotionSourceArgs,
}

/// Draws the strip of every clip in `m` (read back from `out`): into `strip` itself for a
/// single-file input, else `strip/<clip>.png`. Returns the files written.
fn draw_strips(robot: &Robot, m: &Manifest, out: &Path, strip: &Path, single: bool, columns: usize) -> Result<Vec<PathBuf>> {
    if !single {
        std::fs::create_dir_all(strip).with_context(|| format!("{}: cannot create the strip folder", strip.display()))?;
    }
    let mut written = Vec::new();
    for c in &m.clips {
        let clip = bodyhand_retarget::RetargetedClip::load(&out.join(&c.file))?;
        let t = clip.frames().min(clip.human.frames.len());
        if t == 0 {
            continue;
        }
        let picks: Vec<usize> = (0..columns).map(|k| if columns == 1 { 0 } else { k * (t - 1) / (columns - 1) }).collect();
        let frames: Vec<bodyhand_calibrate::StripFrame> = picks
            .iter()
            .map(|&f| bodyhand_calibrate::StripFrame {
                time_s: f as f64 / clip.meta.fps,
                human: &clip.human.frames[f],
                qpos: &clip.qpos[f],
            })
            .collect();
        let path = if single { strip.to_path_buf() } else { strip.join(format!("{}.png", c.name.replace(['/', ' '], "_"))) };
        let title = format!(
            "{}: human (red) and {} (blue); post-IK root {:.1} mm, wrist {:.1} mm, ankle {:.1} mm",
            c.name, robot.name, c.root_mm, c.wrist_mm, c.ankle_mm
        );
        bodyhand_calibrate::render_strip(robot, &title, &frames, &path)?;
        written.push(path);
    }
    Ok(written)
}

/// Retargets `files` with `cal` into `out`, with a progress bar.
pub fn run_batch(
    ctx: &Ctx,
    robot: &Robot,
    cal: &Calibration,
    files: &[PathBuf],
    input_dir: &Path,
    source: &MotionSource,
    out: &Path,
    exports: &[Export],
    label: &str,
) -> Result<Manifest> {
    run_batch_shard(ctx, robot, cal, files, input_dir, source, out, exports, None, label)
}

/// [`run_batch`] over the files `shard` owns.
#[allow(clippy::too_many_arguments)]
pub fn run_batch_shard(
    ctx: &Ctx,
    robot: &Robot,
    cal: &Calibration,
    files: &[PathBuf],
    input_dir: &Path,
    source: &MotionSource,
    out: &Path,
    exports: &[Export],
    shard: Option<Shard>,
    label: &str,
) -> Result<Manifest> {
    run_batch_labelled(ctx, robot, cal, files, &corpus_labels(input_dir), source, out, exports, shard, label)
}

/// [`run_batch_shard`] with the regime labels (by clip name) given, for a caller whose
/// corpus manifest is not written yet (a `suite build` shard).
#[allow(clippy::too_many_arguments)]
pub fn run_batch_labelled(
    ctx: &Ctx,
    robot: &Robot,
    cal: &Calibration,
    files: &[PathBuf],
    labels: &std::collections::HashMap<String, String>,
    source: &MotionSource,
    out: &Path,
    exports: &[Export],
    shard: Option<Shard>,
    label: &str,
) -> Result<Manifest> {
    Ok(bodyhand_pipeline::retarget_files(robot, cal, files, labels, source, out, exports, shard, label, &ctx.bars())?)
}

fn summary(m: &Manifest) -> serde_json::Value {
    let t = m.totals();
    json!({
        "clips": m.clips.len(),
        "resumed": m.clips.iter().filter(|c| c.resumed).count(),
        "failed": m.failed.len(),
        "frames": t.frames,
        "root_mm": t.root_mm(),
        "wrist_mm": t.wrist_mm(),
        "ankle_mm": t.ankle_mm(),
        "max_wrist_mm": t.max_wrist * 1e3,
        "mean_iterations": m.clips.iter().map(|c| c.mean_iterations * c.frames as f64).sum::<f64>() / t.frames.max(1) as f64,
    })
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    if let Some(n) = a.merge_shards {
        let files = motion_files(&a.input)?;
        let m = merge_manifests(&a.out, n, &files)?;
        let frames: usize = m.clips.iter().map(|c| c.frames).sum();
        let v = json!({ "shards": n, "clips": m.clips.len(), "failed": m.failed.len(), "frames": frames, "manifest": a.out.join("manifest.json").display().to_string() });
        ctx.emit(&v, || {
            format!(
                "merged {n} shards: {} clips ({} failed), {frames} frames; manifest {}",
                m.clips.len(),
                m.failed.len(),
                a.out.join("manifest.json").display()
            )
        });
        return Ok(());
    }
    let robot = Robot::load(&a.robot)?;
    let calibration = match (&a.calib, a.compare.is_empty()) {
        (Some(calib), true) => {
            let text = std::fs::read_to_string(calib).with_context(|| format!("{}: cannot read", calib.display()))?;
            Some(serde_json::from_str::<Calibration>(&text).with_context(|| format!("{}: not a calibration file", calib.display()))?)
        }
        (None, true) => bail!("--calib is required (or use --compare with --pairs)"),
        _ => None,
    };
    let files = motion_files(&a.input)?;
    let input_dir = if a.input.is_dir() { a.input.clone() } else { a.input.parent().map(Path::to_path_buf).unwrap_or_default() };
    if !a.compare.is_empty() {
        let pairs = PairSet::load(&a.pairs)?;
        let mut table = serde_json::Map::new();
        let mut md = String::from("| Method | Root (mm) | Wrist (mm) | Ankle (mm) |\n|---|---:|---:|---:|\n");
        for mode in &a.compare {
            let name = match mode {
                Mode::Scalar => "scalar",
                Mode::Triaxial => "triaxial",
            };
            let cal = calibrate(&robot, &pairs, *mode, &a.pairs)?;
            let dir = a.out.join(name);
            bodyhand_fileio::write_json_atomic(&dir.join("calibration.json"), &cal)?;
            let m = run_batch(ctx, &robot, &cal, &files, &input_dir, &a.source.source(), &dir, &a.export, name)?;
            if m.clips.is_empty() {
                bail!("no clip could be retargeted with the {name} calibration");
            }
            let s = summary(&m);
            md += &format!(
                "| {} | {:.2} | {:.2} | {:.2} |\n",
                match mode {
                    Mode::Scalar => "Scalar, 1 pose".to_string(),
                    Mode::Triaxial => format!("Triaxial, {} poses", pairs.poses.len()),
                },
                s["root_mm"].as_f64().unwrap_or(f64::NAN),
                s["wrist_mm"].as_f64().unwrap_or(f64::NAN),
                s["ankle_mm"].as_f64().unwrap_or(f64::NAN)
            );
            table.insert(name.to_string(), s);
        }
        bodyhand_fileio::write_atomic(&a.out.join("table1.md"), md.as_bytes())?;
        let v = serde_json::Value::Object(table);
        bodyhand_fileio::write_json_atomic(&a.out.join("table1.json"), &v)?;
        ctx.emit(&v, || format!("Post-IK position errors, frame-wise over {} clips:\n{md}", files.len()));
        return Ok(());
    }
    let cal = calibration.expect("loaded above when not comparing");
    let m = run_batch_shard(ctx, &robot, &cal, &files, &input_dir, &a.source.source(), &a.out, &a.export, a.shard, "retarget")?;
    let mut v = summary(&m);
    if let Some(strip) = &a.strip {
        let written = draw_strips(&robot, &m, &a.out, strip, a.input.is_file(), a.strip_frames as usize)?;
        v["strips"] = json!(written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>());
    }
    let manifest = a.out.join(a.shard.map(|s| s.manifest_file()).unwrap_or_else(|| "manifest.json".into()));
    if let Some(s) = a.shard {
        v["shard"] = json!(s.to_string());
        v["manifest"] = json!(manifest.display().to_string());
    }
    ctx.emit(&v, || {
        format!(
            "retargeted {} clips ({} resumed, {} failed), {} frames: post-IK root {:.2} mm, wrist {:.2} mm, ankle {:.2} mm; manifest {}",
            v["clips"],
            v["resumed"],
            v["failed"],
            v["frames"],
            v["root_mm"].as_f64().unwrap_or(0.0),
            v["wrist_mm"].as_f64().unwrap_or(0.0),
            v["ankle_mm"].as_f64().unwrap_or(0.0),
            manifest.display()
        )
    });
    if m.clips.is_empty() && (a.shard.is_none() || !m.failed.is_empty()) {
        bail!("no clip could be retargeted");
    }
    Ok(())
}
