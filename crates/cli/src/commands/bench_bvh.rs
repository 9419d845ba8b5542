//! `bodyhand bench bvh`: BVH parse + canonical conversion throughput on a generated clip
//! (SOMA rig padded to the requested joint count, every channel moving), and with
//! `--file` the same on a real BVH file (parse, rig detection, conversion), repeated.

use crate::report::Ctx;
use anyhow::Result;
use bodyhand_motion::bvh::generate::soma_test_clip;
use bodyhand_motion::bvh::Bvh;
use bodyhand_motion::rig::{to_canonical, RigMapping};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    /// Clip length in seconds.
    #[arg(long, default_value_t = 600.0)]
    seconds: f64,
    #[arg(long, default_value_t = 120.0)]
    fps: f64,
    /// Joints in the rig (the 53-joint SOMA rig padded with extra joints).
    #[arg(long, default_value_t = 77)]
    joints: usize,
    #[arg(long, default_value = "assets/rigs/soma.toml")]
    mapping: PathBuf,
    /// A real BVH file to time next to the generated clip (rig detected from its names).
    #[arg(long)]
    file: Option<PathBuf>,
    /// How many times the real file is parsed and converted.
    #[arg(long, default_value_t = 20)]
    repeat: usize,
}

/// CPU seconds this process has used (all threads), from /proc/self/stat; `None` off Linux.
/// On a shared machine the wall clock counts other jobs' time too; CPU time does not.
fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let after = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    let frames = (a.seconds * a.fps).round().max(1.0) as usize;
    let mapping = RigMapping::load(&a.mapping)?;
    ctx.info(format!("generating a {} s, {} Hz clip of a {}-joint rig ({frames} frames)", a.seconds, a.fps, a.joints.max(53)));
    let text = soma_test_clip(a.joints, frames, a.fps, 0).to_bvh_string();
    let cpu0 = process_cpu_s();
    let t0 = Instant::now();
    let bvh = Bvh::parse(text.as_bytes())?;
    let parse_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let clip = to_canonical(&bvh, &mapping, "generated.bvh")?;
    let convert_s = t1.elapsed().as_secs_f64();
    let total = parse_s + convert_s;
    let cpu_s = cpu0.zip(process_cpu_s()).map(|(a, b)| b - a);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let real = match &a.file {
        Some(path) => {
            let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            let name = path.display().to_string();
            let (mut parse, mut convert, mut n) = (0.0, 0.0, 0usize);
            let mut family = String::new();
            for _ in 0..a.repeat.max(1) {
                let t0 = Instant::now();
                let b = Bvh::parse(&bytes).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
                parse += t0.elapsed().as_secs_f64();
                let t1 = Instant::now();
                let d = bodyhand_motion::rig::detect_mapping(&b, &name)?;
                let c = bodyhand_motion::rig::convert(&b, &d.mapping, &name)?;
                convert += t1.elapsed().as_secs_f64();
                n = c.clip.frames.len();
                family = d.family;
            }
            let reps = a.repeat.max(1) as f64;
            Some(json!({
                "file": name, "rig_family": family, "frames": n, "bytes": bytes.len(), "repeats": a.repeat.max(1),
                "parse_s": parse / reps, "detect_convert_s": convert / reps,
                "frames_per_s": n as f64 * reps / (parse + convert).max(1e-12),
            }))
        }
        None => None,
    };
    let v = json!({
        "frames": clip.frames.len(),
        "joints": bvh.joints.len(),
        "channels": bvh.num_channels(),
        "bytes": text.len(),
        "threads": threads,
        "parse_s": parse_s,
        "convert_s": convert_s,
        "total_s": total,
        "parse_frames_per_s": frames as f64 / parse_s,
        "convert_frames_per_s": frames as f64 / convert_s,
        "frames_per_s": frames as f64 / total,
        "cpu_s": cpu_s,
        "real": real,
    });
    ctx.emit(&v, || {
        format!(
            "bvh: {frames} frames x {} joints ({:.0} MB): parse {parse_s:.3} s ({:.0} frames/s), convert {convert_s:.3} s ({:.0} frames/s), total {total:.3} s = {:.0} frames/s on {threads} threads{}",
            bvh.joints.len(),
            text.len() as f64 / 1e6,
            frames as f64 / parse_s,
            frames as f64 / convert_s,
            frames as f64 / total,
            cpu_s.map_or(String::new(), |c| format!("; parse+convert used {c:.2} CPU-s")),
        ) + &match &v["real"] {
            serde_json::Value::Null => String::new(),
            r => format!(
                "\nreal file {} ({}, {} frames, {:.1} kB): parse {:.4} s, detect+convert {:.4} s = {:.0} frames/s (mean of {})",
                r["file"].as_str().unwrap_or("?"),
                r["rig_family"].as_str().unwrap_or("?"),
                r["frames"],
                r["bytes"].as_f64().unwrap_or(0.0) / 1e3,
                r["parse_s"].as_f64().unwrap_or(0.0),
                r["detect_convert_s"].as_f64().unwrap_or(0.0),
                r["frames_per_s"].as_f64().unwrap_or(0.0),
                r["repeats"]
            ),
        }
    });
    Ok(())
}
