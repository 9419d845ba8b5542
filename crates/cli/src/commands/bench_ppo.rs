//! `bodyhand bench ppo`: trains the task's config once per seed (seeds 1..=N) and reports
//! rollout throughput (env steps per second of collection, inference included), PPO
//! update time per iteration, and how many seeds reached the success return within the
//! config's step budget. Each seed's run directory and a combined return plot go to `out`.

use super::train::{install_stop_flag, resolve_config};
use crate::report::Ctx;
use anyhow::{bail, Result};
use bodyhand_learn::curves::{self, Panel, RGBColor, Series};
use bodyhand_learn::{Outcome, Runner};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "cartpole")]
    task: String,
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// Training config; default configs/<task>.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Where each seed's run directory and the combined curves go.
    #[arg(long, default_value = "runs/bench_ppo")]
    out: PathBuf,
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    let (task, seeds, config, out) = (a.task.as_str(), a.seeds, a.config.as_deref(), a.out.as_path());
    if seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    let base = resolve_config(Some(task), config)?;
    let r = &base.runner;
    let step_budget = (base.task.num_envs * r.num_steps_per_env * r.max_iterations) as u64;
    let stop = install_stop_flag()?;
    let t0 = Instant::now();
    let mut per_seed = Vec::new();
    let mut series = Vec::new();
    let (mut steps, mut collect_s, mut update_ms, mut iters) = (0u64, 0.0f64, 0.0f64, 0usize);
    let mut solved_seeds = 0;
    for seed in 1..=seeds {
        let mut cfg = base.clone();
        cfg.runner.seed = seed;
        let dir = out.join(format!("seed_{seed}"));
        let ts = Instant::now();
        let env = bodyhand_tasks::make_env(&cfg.task)?;
        let mut runner = Runner::new(cfg, env)?;
        let pb = ctx.progress(runner.cfg.runner.max_iterations as u64, &format!("seed {seed}"));
        let outcome = runner.train(&dir, &stop, Some(&pb))?;
        pb.finish_and_clear();
        let wall = ts.elapsed().as_secs_f64();
        for row in &runner.log {
            steps += (row.env_steps_per_s * row.collection_s).round() as u64;
            collect_s += row.collection_s;
            update_ms += row.update_ms;
            iters += 1;
        }
        if runner.solved.is_some() {
            solved_seeds += 1;
        }
        let last = runner.log.last().map(|l| l.mean_return).unwrap_or(f64::NAN);
        ctx.info(format!(
            "seed {seed}: final mean return {last:.1}, solved: {}, {wall:.1} s",
            runner.solved.map(|s| format!("at {} env steps", s.env_steps)).unwrap_or_else(|| "no".into())
        ));
        per_seed.push(json!({
            "seed": seed,
            "solved": runner.solved.is_some(),
            "solved_at_env_steps": runner.solved.map(|s| s.env_steps),
            "final_mean_return": last.is_finite().then_some(last),
            "env_steps": runner.env_steps,
            "wall_s": wall,
            "curves_png": dir.join("curves.png"),
            "policy_onnx": dir.join("policy.onnx"),
        }));
        series.push(Series::new(
            format!("seed {seed}"),
            runner.log.iter().map(|l| (l.env_steps as f64, l.mean_return)).collect(),
            COLORS[(seed as usize - 1) % COLORS.len()],
        ));
        if outcome == Outcome::Interrupted {
            bail!("interrupted during seed {seed}; its checkpoint is in {}", dir.display());
        }
    }
    let mut panel = Panel {
        title: format!("{task}: mean return of the last {} episodes", base.runner.return_window),
        x_label: "env steps".into(),
        series,
        hline: None,
        log_y: false,
    };
    if base.runner.success_return.is_finite() {
        panel.hline = Some((base.runner.success_return, format!("success {}", base.runner.success_return)));
    }
    let combined = out.join("curves.png");
    curves::plot(&combined, &format!("PPO {task}, {seeds} seeds"), &[panel])?;
    let wall_s = t0.elapsed().as_secs_f64();
    let v = json!({
        "task": task,
        "seeds": seeds,
        "num_envs": base.task.num_envs,
        "step_budget": step_budget,
        "success_return": base.runner.success_return,
        "return_window": base.runner.return_window,
        "solved_seeds": solved_seeds,
        "env_steps_per_s": steps as f64 / collect_s,
        "update_ms_per_iter": update_ms / iters as f64,
        "iterations": iters,
        "wall_s": wall_s,
        "threads": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        "curves_png": combined,
        "per_seed": per_seed,
    });
    ctx.emit(&v, || {
        format!(
            "ppo {task}: {solved_seeds}/{seeds} seeds reached return {} within {step_budget} env steps; {:.0} env steps/s (collection), {:.1} ms per update; {wall_s:.1} s; curves {}",
            base.runner.success_return,
            steps as f64 / collect_s,
            update_ms / iters as f64,
            combined.display()
        )
    });
    Ok(())
}
