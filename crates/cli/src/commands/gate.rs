//! `bodyhand gate CLIP`: the human-motion action gate (design.md §10.2) over a whole clip at
//! 50 Hz — summary statistics of m^M and m^L, optionally a PNG of both over time and a
//! per-frame JSON of multipliers, raw scores and features.

use crate::motion_args::MotionSourceArgs;
use crate::report::Ctx;
use anyhow::{bail, Context, Result};
use bodyhand_coordination::timeline_plot::plot_gate_timeline;
use bodyhand_coordination::{gate_clip, GateConfig, GateOutput, GATE_FPS};
use bodyhand_motion::canonical::HumanClip;
use bodyhand_motion::source::corpus_labels;
use serde_json::json;
use std::path::{Path, PathBuf};

/// A multiplier above this counts as the group holding most of its authority.
const HIGH: f64 = 0.75;

#[derive(clap::Args)]
pub struct Args {
    /// Motion clip: a canonical clip (.hclip/.clip.json), BVH, or SMPL .npz.
    clip: PathBuf,
    /// Gate constants (feature bounds, weights, smoothing).
    #[arg(long, default_value = "configs/gate.toml")]
    config: PathBuf,
    /// Write a PNG of m^M and m^L (and the raw scores) over time.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Write per-frame multipliers, raw scores and features as JSON.
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    source: MotionSourceArgs,
}

fn check_finite(clip: &HumanClip, path: &Path) -> Result<()> {
    for (t, f) in clip.frames.iter().enumerate() {
        let body = f.body_pos.iter().flatten();
        let hands = f.hands.iter().flat_map(|h| h.keypoints.iter().flatten());
        if body.chain(hands).any(|v| !v.is_finite()) {
            bail!("{}: frame {t} has a non-finite joint or keypoint position", path.display());
        }
    }
    Ok(())
}

fn stats(values: &[f64]) -> serde_json::Value {
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        let pos = q * (s.len() - 1) as f64;
        let i = pos.floor() as usize;
        if i + 1 >= s.len() {
            s[s.len() - 1]
        } else {
            s[i] + (pos - i as f64) * (s[i + 1] - s[i])
        }
    };
    json!({
        "mean": s.iter().sum::<f64>() / s.len() as f64,
        "p10": pct(0.1),
        "p90": pct(0.9),
        "frac_above_0_75": s.iter().filter(|v| **v > HIGH).count() as f64 / s.len() as f64,
    })
}

/// The regime label of the clip itself, or of a synthesized corpus's manifest beside it.
fn regime_of(clip: &HumanClip, path: &Path) -> Option<String> {
    clip.regime.clone().or_else(|| {
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let name = path.file_name()?.to_str()?;
        corpus_labels(dir).remove(name.split('.').next().unwrap_or(name))
    })
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    let cfg = GateConfig::load(&a.config)?;
    let clip = a.source.source().load(&a.clip)?;
    if clip.frames.is_empty() {
        bail!("{}: the clip has no frames", a.clip.display());
    }
    check_finite(&clip, &a.clip)?;
    let clip50 = bodyhand_motion::ops::resample(&clip, GATE_FPS).with_context(|| a.clip.display().to_string())?;
    let gate: Vec<GateOutput> = gate_clip(&cfg, &clip50.frames);
    let m_manip: Vec<f64> = gate.iter().map(|o| o.m_manip).collect();
    let m_loco: Vec<f64> = gate.iter().map(|o| o.m_loco).collect();
    let regime = regime_of(&clip, &a.clip);
    if let Some(plot) = &a.plot {
        let title = format!("action gate: {} ({})", clip.name, regime.as_deref().unwrap_or("regime unknown"));
        plot_gate_timeline(plot, &title, &gate, GATE_FPS)?;
    }
    if let Some(out) = &a.out {
        let per_frame = json!({ "clip": clip.name, "fps": GATE_FPS, "frames": gate });
        bodyhand_fileio::write_json_atomic(out, &per_frame).with_context(|| format!("writing {}", out.display()))?;
    }
    let summary = json!({
        "clip": clip.name,
        "source": a.clip.display().to_string(),
        "config": a.config.display().to_string(),
        "regime": regime,
        "fps": GATE_FPS,
        "frames": gate.len(),
        "duration_s": clip50.duration(),
        "m_manip": stats(&m_manip),
        "m_loco": stats(&m_loco),
        "plot": a.plot.as_ref().map(|p| p.display().to_string()),
        "out": a.out.as_ref().map(|p| p.display().to_string()),
    });
    ctx.emit(&summary, || {
        let line = |name: &str, v: &serde_json::Value| {
            format!(
                "  {name}: mean {:.3}, P10 {:.3}, P90 {:.3}, {:.0}% of frames above {HIGH}",
                v["mean"].as_f64().unwrap_or(f64::NAN),
                v["p10"].as_f64().unwrap_or(f64::NAN),
                v["p90"].as_f64().unwrap_or(f64::NAN),
                100.0 * v["frac_above_0_75"].as_f64().unwrap_or(f64::NAN)
            )
        };
        let mut s = format!(
            "{} ({}): {} frames at 50 Hz ({:.1} s)\n{}\n{}",
            clip.name,
            regime.as_deref().unwrap_or("regime unknown"),
            gate.len(),
            clip50.duration(),
            line("m^M (upper body, hands)", &summary["m_manip"]),
            line("m^L (legs)", &summary["m_loco"])
        );
        if let Some(p) = &a.plot {
            s += &format!("\n  plot: {}", p.display());
        }
        if let Some(p) = &a.out {
            s += &format!("\n  per-frame gate: {}", p.display());
        }
        s
    });
    Ok(())
}
