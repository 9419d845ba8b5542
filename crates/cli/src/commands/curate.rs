//! `bodyhand curate`: retargeted clips -> geometric validation, transient IK repair,
//! foot-height alignment, quality screening and density-aware selection (SPEC §7), in
//! parallel and resumable, with a decision record per clip and stage, the funnel of
//! clips and hours, and the descriptor coverage ratio.

use crate::report::Ctx;
use anyhow::{Context, Result};
use bodyhand_curate::{curate_corpus, funnel, list_clips, rejected_by_reason, repaired_count, select_corpus, write_decisions, CurateConfig, Curator, Target};
use bodyhand_robot::Robot;
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    /// Directory of `*.retarget.npz` clips (from `bodyhand retarget`).
    #[arg(long)]
    input: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Thresholds (TOML; any subset of configs/curate.toml, the rest default).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Select down to this many clips (density-aware); default keeps every curated clip.
    #[arg(long, conflicts_with = "target_hours")]
    target_clips: Option<usize>,
    /// Select down to this many hours.
    #[arg(long)]
    target_hours: Option<f64>,
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    let robot = Robot::load(&a.robot)?;
    let cfg = match &a.config {
        Some(p) => CurateConfig::load(p).map_err(anyhow::Error::msg)?,
        None => CurateConfig::default(),
    };
    let target = match (a.target_clips, a.target_hours) {
        (Some(n), _) => Some(Target::Clips(n)),
        (_, Some(h)) if h.is_finite() && h >= 0.0 => Some(Target::Hours(h)),
        (_, Some(h)) => anyhow::bail!("--target-hours must be a non-negative number, got {h}"),
        _ => None,
    };
    let curator = Curator::new(&robot, cfg).map_err(anyhow::Error::msg).with_context(|| format!("robot {}", a.robot.display()))?;
    let files = list_clips(&a.input).map_err(anyhow::Error::msg)?;
    let pb = ctx.progress(files.len() as u64, "curate");
    let mut results = curate_corpus(&curator, &files, &a.out, || pb.inc(1)).map_err(anyhow::Error::msg)?;
    pb.finish_and_clear();
    let (coverage_ratio, non_constant) = select_corpus(&mut results, &curator.cfg.selection, target);
    write_decisions(&results, &a.out).map_err(anyhow::Error::msg)?;
    let selected: Vec<&str> = results.iter().filter(|r| r.passed(bodyhand_curate::SELECTION)).filter_map(|r| r.output.as_deref()).collect();
    let descriptor_count = results.iter().map(|r| r.descriptors.len()).max().unwrap_or(0);
    let rows = funnel(&results);
    let reasons = rejected_by_reason(&results);
    let repaired = repaired_count(&results);
    let summary = json!({
        "input": a.input.display().to_string(),
        "out": a.out.display().to_string(),
        "decisions": a.out.join("decisions.jsonl").display().to_string(),
        "funnel": rows,
        "rejected_by_reason": reasons,
        "repaired_by_stage": repaired,
        "coverage_ratio": coverage_ratio,
        "descriptors": descriptor_count,
        "non_constant_descriptors": non_constant,
        "selected": selected,
        "resumed": results.iter().filter(|r| r.resumed).count(),
    });
    bodyhand_fileio::write_json_atomic(&a.out.join("report.json"), &summary).with_context(|| format!("writing {}", a.out.join("report.json").display()))?;
    ctx.emit(&summary, || {
        let mut s = String::from("curation funnel:\n");
        for r in &rows {
            s += &format!("  {:<10} {:>7} clips {:>9.3} h\n", r.stage, r.clips, r.hours);
        }
        s += &format!("  coverage ratio {coverage_ratio:.4} over {non_constant} non-constant descriptors\n");
        for (k, v) in &reasons {
            s += &format!("  rejected {k}: {v}\n");
        }
        s
    });
    Ok(())
}
