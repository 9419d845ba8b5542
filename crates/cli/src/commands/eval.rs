//! `bodyhand eval`: the residual benchmark (SPEC §12) on a suite: every motion × R matched
//! replicas per condition, replica means within a motion, motion-equal aggregation per
//! regime and overall; Table III (geometry, raw saturation) and with `--tracking` Table IV
//! (success, height-normalized body error, root orientation error), as Markdown and JSON.

use crate::report::Ctx;
use anyhow::{bail, Context, Result};
use bodyhand_plant::eval::{evaluate, geometry_table, tracking_table, Condition, ConditionReport, EvalOptions};
use bodyhand_plant::suite::{load_references, SuiteManifest};
use bodyhand_learn::inference::DeployedActor;
use bodyhand_plant::load_setup;
use bodyhand_plant::training::{ConstantGates, Variant};

/// Table III's rows, in the paper's order.
pub const CONDITIONS: [&str; 6] = ["residual-off", "full", "const-reward-gate", "const-action-gate", "single-head", "upper-body-only"];

fn variant_of(name: &str) -> Result<Variant> {
    Ok(match name {
        "full" => Variant::Full,
        "const-reward-gate" => Variant::ConstRewardGate,
        "const-action-gate" => Variant::ConstActionGate,
        "single-head" => Variant::SingleHead,
        "upper-body-only" => Variant::UpperBodyOnly,
        other => bail!("unknown condition '{other}' (known: {})", CONDITIONS.join(", ")),
    })
}

fn suffix(v: Variant) -> String {
    if v == Variant::Full {
        String::new()
    } else {
        format!("_{}", v.name().replace('-', "_"))
    }
}

use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;

/// Evaluates each named condition on `refs`; learned ones load `<runs>/<name>/`.
pub fn run_conditions(ctx: &Ctx, model: &bodyhand_plant::PlantModel, refs: &[Arc<bodyhand_plant::PlantReference>], names: &[String], runs: &std::path::Path, opt: &EvalOptions) -> Result<Vec<ConditionReport>> {
    let mut actors = Vec::new();
    for name in names {
        if name == "residual-off" {
            actors.push(None);
            continue;
        }
        let variant = variant_of(name)?;
        let dir = runs.join(name);
        let actor = DeployedActor::load(&dir.join("policy.onnx")).with_context(|| format!("condition {name}: train it with configs/residual{}.toml into {}", suffix(variant), dir.display()))?;
        let obs_dim = bodyhand_plant::observation::dim(&bodyhand_plant::observation::actor_layout());
        if actor.obs_dim != obs_dim || actor.action_dim != bodyhand_plant::RESIDUAL_DIM {
            bail!("{}: policy has {} inputs / {} outputs, the plant's residual needs {obs_dim} / {}", dir.display(), actor.obs_dim, actor.action_dim, bodyhand_plant::RESIDUAL_DIM);
        }
        let gates = ConstantGates::load(&dir)?;
        actors.push(Some((actor, gates, variant)));
    }
    let mut reports = Vec::new();
    for (name, learned) in names.iter().zip(&actors) {
        let cond = match learned {
            None => Condition::residual_off(model),
            Some((actor, gates, variant)) => {
                let layout = bodyhand_plant::training::variant_layout(&model.layout, *variant);
                Condition { name: name.clone(), layout, overrides: gates.overrides(*variant), policy: Some(actor) }
            }
        };
        let pb = ctx.progress((refs.len() * opt.replicas) as u64, name);
        let r = evaluate(model, refs, &cond, opt, || pb.inc(1));
        pb.finish_and_clear();
        ctx.info(format!("  {name}: {} episodes, {} control steps in {:.1} s", r.episodes, r.control_steps, r.wall_s));
        reports.push(r);
    }
    Ok(reports)
}

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    /// Suite directory (with suite.json; see `bodyhand suite build`).
    #[arg(long)]
    suite: PathBuf,
    /// Conditions to evaluate (comma-separated or repeated), or `all`: residual-off, full,
    /// const-reward-gate, const-action-gate, single-head, upper-body-only. A learned
    /// condition reads its trained run from `<runs>/<condition>/` (policy.onnx,
    /// constant_gates.json).
    #[arg(long = "conditions", alias = "condition", value_delimiter = ',', default_value = "residual-off")]
    conditions: Vec<String>,
    /// Directory holding one trained run per learned condition.
    #[arg(long, default_value = "runs")]
    runs: PathBuf,
    #[arg(long, default_value_t = 10)]
    replicas: usize,
    /// Replica seeds derive from this (shared by every condition).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Plant configuration (default configs/plant.toml).
    #[arg(long)]
    plant_config: Option<PathBuf>,
    /// Support-harness strength override (0 = off).
    #[arg(long)]
    harness: Option<f64>,
    /// Evaluate without domain randomization.
    #[arg(long)]
    no_randomize: bool,
    /// Also print the tracking-preservation table (Table IV).
    #[arg(long)]
    tracking: bool,
    /// Write report.md and report.json here.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    if a.replicas == 0 {
        bail!("--replicas must be at least 1");
    }
    let suite = SuiteManifest::load(&a.suite)?;
    let setup = load_setup(&a.robot, a.plant_config.as_deref(), None)?;
    let mut model = (*setup.model).clone();
    if let Some(h) = a.harness {
        if !(h >= 0.0 && h.is_finite()) {
            bail!("--harness must be a non-negative number, got {h}");
        }
        model.cfg.harness.strength = h;
    }
    ctx.info(format!("eval: {} motions from {}", suite.motions.len(), a.suite.display()));
    let refs = load_references(&model, &setup.hands_cfg, &setup.gate_cfg, &a.suite, &suite)?;
    let refs: Vec<_> = refs.into_iter().map(Arc::new).collect();
    let opt = EvalOptions { replicas: a.replicas, seed: a.seed, randomize: !a.no_randomize };
    let names: Vec<String> = if a.conditions.iter().any(|c| c == "all") { CONDITIONS.iter().map(|s| s.to_string()).collect() } else { a.conditions.clone() };
    let reports = run_conditions(ctx, &model, &refs, &names, &a.runs, &opt)?;
    let mut md = format!("## Overall ({} motions x {} replicas)\n\n{}", refs.len(), a.replicas, geometry_table(&reports, None));
    let regimes: std::collections::BTreeSet<String> = reports.iter().flat_map(|r| r.per_regime.keys().cloned()).collect();
    for k in &regimes {
        md += &format!("\n## {k}\n\n{}", geometry_table(&reports, Some(k)));
    }
    if a.tracking {
        md += &format!("\n## Tracking preservation\n\n{}", tracking_table(&reports));
    }
    let mut conditions = serde_json::Map::new();
    for r in &reports {
        let mut c = serde_json::to_value(&r.overall)?;
        c["per_regime"] = serde_json::to_value(&r.per_regime)?;
        c["episodes"] = json!(r.episodes);
        c["wall_s"] = json!(r.wall_s);
        conditions.insert(r.name.clone(), c);
    }
    let summary = json!({
        "suite": a.suite.display().to_string(),
        "motions": refs.len(),
        "replicas": a.replicas,
        "seed": a.seed,
        "harness_strength": model.cfg.harness.strength,
        "randomize": !a.no_randomize,
        "conditions": conditions,
    });
    if let Some(out) = &a.out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        bodyhand_fileio::write_atomic(&out.join("report.md"), md.as_bytes())?;
        let full = json!({"summary": summary, "reports": reports});
        bodyhand_fileio::write_json_atomic(&out.join("report.json"), &full)?;
    }
    ctx.emit(&summary, || md.clone());
    Ok(())
}
