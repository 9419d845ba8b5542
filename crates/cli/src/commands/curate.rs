//! `bodyhand curate`: retargeted clips -> geometric validation, transient IK repair,
//! foot-height alignment, quality screening and density-aware selection (design.md §7), in
//! parallel and resumable, with a decision record per clip and stage, the funnel of
//! clips and hours, the descriptor coverage ratio and PNG plots (coverage before/after
//! selection, per-stage clip figures). `bodyhand curate descriptors CLIP` lists one
//! clip's selection descriptors. `--shard I/N` runs the per-clip stages of one shard,
//! `--merge-shards N` the selection and report over every shard's clips.

use crate::report::Ctx;
use anyhow::{Context, Result};
use bodyhand_curate::list_clips_or_none;
use bodyhand_curate::shard::{curate_shard, merge_shards};
use bodyhand_curate::{curate_corpus, finish_corpus, list_clips, rejected_by_reason, CurateConfig, Curator, FunnelRow, Target};
use bodyhand_retarget::shard::Shard;
use bodyhand_retarget::RetargetedClip;
use bodyhand_robot::Robot;
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    #[command(flatten)]
    corpus: CorpusArgs,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// One clip's selection descriptors (name, group, value), after foot-height alignment.
    Descriptors(DescriptorArgs),
}

#[derive(clap::Args)]
struct CorpusArgs {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    /// Directory of `*.retarget.npz` clips (from `bodyhand retarget`).
    #[arg(long, required = true)]
    input: Option<PathBuf>,
    #[arg(long, required = true)]
    out: Option<PathBuf>,
    /// Thresholds (TOML; any subset of configs/curate.toml, the rest default).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Select down to this many clips (density-aware); default keeps every curated clip.
    #[arg(long, conflicts_with_all = ["target_hours", "shard"])]
    target_clips: Option<usize>,
    /// Select down to this many hours.
    #[arg(long, conflicts_with = "shard")]
    target_hours: Option<f64>,
    /// Run the per-clip stages on shard I of N only (0-based; clips assigned by name as
    /// `retarget --shard` assigns them), writing curate.shard-I-of-N.json into --out;
    /// shards may run at once on machines sharing --out. Selection runs at --merge-shards.
    #[arg(long, conflicts_with = "merge_shards")]
    shard: Option<Shard>,
    /// Join the N shards' per-clip results in --out and run the selection over them,
    /// writing what one `curate` run writes (refused while a shard is missing or ran with
    /// other settings).
    #[arg(long, value_name = "N")]
    merge_shards: Option<usize>,
    #[command(flatten)]
    self_collision: SelfCollisionArgs,
}

/// Self-collision settings on the command line; they take precedence over the robot
/// profile's `[contacts]`, which takes precedence over the curation config.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SelfCollisionArgs {
    /// Penetration between two robot collision geoms that counts as a self-collision (m).
    #[arg(long)]
    pub self_collision_depth: Option<f64>,
    /// A body pair whose contacts are not self-collisions, as BODY_A,BODY_B (repeatable).
    #[arg(long = "exclude-pair", value_name = "BODY_A,BODY_B")]
    pub exclude_pairs: Vec<String>,
}

impl SelfCollisionArgs {
    /// `cfg` with the profile's settings and then these flags applied.
    pub fn apply(&self, robot: &Robot, cfg: CurateConfig) -> Result<CurateConfig> {
        let mut cfg = cfg.for_robot(robot);
        if let Some(d) = self.self_collision_depth {
            anyhow::ensure!(d >= 0.0 && d.is_finite(), "--self-collision-depth must be >= 0 and finite, got {d}");
            cfg.quality.collision_depth_m = d;
        }
        for p in &self.exclude_pairs {
            let parts: Vec<&str> = p.split(',').map(str::trim).collect();
            let [a, b] = parts[..] else { anyhow::bail!("--exclude-pair '{p}' must be BODY_A,BODY_B") };
            cfg.robot.exclude_pairs.push([a.to_string(), b.to_string()]);
        }
        Ok(cfg)
    }
}

#[derive(clap::Args)]
struct DescriptorArgs {
    /// A retargeted clip (`*.retarget.npz`).
    clip: PathBuf,
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    /// Thresholds (TOML; any subset of configs/curate.toml, the rest default).
    #[arg(long)]
    config: Option<PathBuf>,
}

fn load_config(path: Option<&Path>) -> Result<CurateConfig> {
    match path {
        Some(p) => Ok(CurateConfig::load(p)?),
        None => Ok(CurateConfig::default()),
    }
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    if let Some(Cmd::Descriptors(d)) = a.cmd {
        return descriptors(ctx, d);
    }
    let a = a.corpus;
    let (Some(input), Some(out)) = (a.input, a.out) else { anyhow::bail!("curate needs --input DIR and --out DIR") };
    let robot = Robot::load(&a.robot)?;
    let cfg = a.self_collision.apply(&robot, load_config(a.config.as_deref())?)?;
    let target = match (a.target_clips, a.target_hours) {
        (Some(n), _) => Some(Target::Clips(n)),
        (_, Some(h)) if h.is_finite() && h >= 0.0 => Some(Target::Hours(h)),
        (_, Some(h)) => anyhow::bail!("--target-hours must be a non-negative number, got {h}"),
        _ => None,
    };
    if let Some(shard) = a.shard {
        let curator = Curator::new(&robot, cfg).with_context(|| format!("robot {}", a.robot.display()))?;
        let owned = shard.select(&list_clips_or_none(&input)?).len();
        let pb = ctx.progress(owned as u64, "curate");
        let results = curate_shard(&curator, &input, &out, shard, || pb.inc(1))?;
        pb.finish_and_clear();
        let passed = results.iter().filter(|r| r.output.is_some()).count();
        let record = out.join(bodyhand_curate::shard::record_file(shard));
        let v = json!({
            "shard": shard.to_string(),
            "clips": results.len(),
            "resumed": results.iter().filter(|r| r.resumed).count(),
            "curated": passed,
            "rejected_by_reason": rejected_by_reason(&results),
            "record": record.display().to_string(),
        });
        ctx.emit(&v, || {
            format!(
                "curate shard {shard}: {} clips ({} resumed), {passed} through every per-clip stage; {} (selection runs at --merge-shards {})",
                results.len(),
                v["resumed"],
                record.display(),
                shard.count
            )
        });
        return Ok(());
    }
    let summary = match a.merge_shards {
        Some(n) => merge_dir(&robot, &a.robot, cfg, &input, &out, n, target)?,
        None => curate_dir(ctx, &robot, &a.robot, cfg, &input, &out, target)?,
    };
    ctx.emit(&summary, || human_summary(&summary));
    Ok(())
}

/// Joins the `count` shards curated into `out` and runs the corpus-level steps over them:
/// the same files as [`curate_dir`] over the whole of `input`.
pub fn merge_dir(
    robot: &Robot,
    robot_path: &Path,
    cfg: CurateConfig,
    input: &Path,
    out: &Path,
    count: usize,
    target: Option<Target>,
) -> Result<serde_json::Value> {
    let curator = Curator::new(robot, cfg).with_context(|| format!("robot {}", robot_path.display()))?;
    let mut results = merge_shards(&curator, input, out, count)?;
    Ok(finish_corpus(&curator, &mut results, input, out, target)?)
}

/// Curates every clip of `input` into `out` (clips, records, decisions.jsonl,
/// report.json, plots) and returns the run's summary.
pub fn curate_dir(
    ctx: &Ctx,
    robot: &Robot,
    robot_path: &Path,
    cfg: CurateConfig,
    input: &Path,
    out: &Path,
    target: Option<Target>,
) -> Result<serde_json::Value> {
    let curator = Curator::new(robot, cfg).with_context(|| format!("robot {}", robot_path.display()))?;
    let files = list_clips(input)?;
    let pb = ctx.progress(files.len() as u64, "curate");
    let mut results = curate_corpus(&curator, &files, out, || pb.inc(1))?;
    pb.finish_and_clear();
    Ok(finish_corpus(&curator, &mut results, input, out, target)?)
}

/// The funnel, coverage and rejection reasons of a [`curate_dir`] summary, one per line.
pub fn human_summary(summary: &serde_json::Value) -> String {
    let rows: Vec<FunnelRow> = serde_json::from_value(summary["funnel"].clone()).unwrap_or_default();
    let mut s = String::from("curation funnel:\n");
    for r in &rows {
        s += &format!("  {:<10} {:>7} clips {:>9.3} h\n", r.stage, r.clips, r.hours);
    }
    s += &format!(
        "  coverage ratio {:.4} over {} non-constant descriptors\n",
        summary["coverage_ratio"].as_f64().unwrap_or(f64::NAN),
        summary["non_constant_descriptors"].as_u64().unwrap_or(0)
    );
    for (k, v) in summary["rejected_by_reason"].as_object().into_iter().flatten() {
        s += &format!("  rejected {k}: {v}\n");
    }
    for p in summary["plots"].as_array().into_iter().flatten() {
        s += &format!("  plot {}\n", p.as_str().unwrap_or(""));
    }
    s
}

fn descriptors(ctx: &Ctx, a: DescriptorArgs) -> Result<()> {
    let robot = Robot::load(&a.robot)?;
    let cfg = load_config(a.config.as_deref())?.for_robot(&robot);
    let curator = Curator::new(&robot, cfg).with_context(|| format!("robot {}", a.robot.display()))?;
    let clip = RetargetedClip::load(&a.clip)?;
    let mut replay = curator.replay();
    let (desc, align) = curator.describe(&mut replay, clip).map_err(|e| anyhow::anyhow!("{}: {e}", a.clip.display()))?;
    let v = json!({
        "clip": a.clip.display().to_string(),
        "name": align.clip,
        "robot": robot.name,
        "align": align,
        "count": desc.len(),
        "descriptors": desc,
    });
    ctx.emit(&v, || {
        let mut s = format!(
            "{}: {} descriptors (align: {} {})\n",
            a.clip.display(),
            desc.len(),
            serde_json::to_value(align.verdict).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default(),
            align.reason
        );
        for d in &desc {
            s += &format!("  {:<12} {:<40} {:>12.5}\n", d.group, d.name, d.value);
        }
        s
    });
    Ok(())
}
