//! `bodyhand train`: PPO (bodyhand-learn) on a task of the registry (bodyhand-tasks). The config defaults to
//! `configs/<task>.toml`; `--resume DIR` continues the run checkpointed in DIR.
//! Ctrl-C finishes the current iteration, writes a checkpoint and the policy, and exits.

use crate::report::Ctx;
use anyhow::{bail, Context, Result};
use bodyhand_learn::{runner, Outcome, Runner, TrainConfig};
use bodyhand_policy::{Env, StepBuffers};
use bodyhand_tasks::Task;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    /// Task name from the registry (e.g. cartpole); selects configs/<task>.toml unless
    /// --config is given.
    #[arg(long)]
    task: Option<String>,
    /// Run directory (logs, curves, checkpoint, exported policy).
    #[arg(long)]
    out: PathBuf,
    /// Training config (TOML).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Continue the run checkpointed in this directory.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Override runner.seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Override runner.max_iterations.
    #[arg(long)]
    max_iterations: Option<usize>,
}

/// The config a `train` or `bench ppo` invocation runs under: --config, else
/// configs/<task>.toml; the task named on the command line must match the config's.
pub fn resolve_config(task: Option<&str>, config: Option<&Path>) -> Result<TrainConfig> {
    let path = match (config, task) {
        (Some(p), _) => p.to_path_buf(),
        (None, Some(t)) => PathBuf::from(format!("configs/{t}.toml")),
        (None, None) => bail!("give --task or --config"),
    };
    let cfg = TrainConfig::load(&path)?;
    if let Some(t) = task {
        if cfg.task.name != t {
            bail!("{}: configures task '{}', not '{t}'", path.display(), cfg.task.name);
        }
    }
    Ok(cfg)
}

/// Raised by Ctrl-C; the runner checkpoints and stops after the current iteration.
pub fn install_stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || {
        if !s.swap(true, Ordering::SeqCst) {
            eprintln!("\ninterrupt: finishing this iteration, then writing a checkpoint");
        }
    })
    .context("installing the Ctrl-C handler")?;
    Ok(stop)
}

/// The environment of `cfg`'s task, from the task registry (bodyhand-tasks). For the
/// plant's tasks the run folder `out` keeps the configurations it trains with (eval and
/// teleop --policy use them), and the residual task's constant gates of its corpus. Also
/// returns figures measured while building it (the tracker task's raw physics rate).
fn make_env(ctx: &Ctx, cfg: &TrainConfig, out: &Path) -> Result<(Box<dyn Env>, serde_json::Map<String, serde_json::Value>)> {
    let mut extra = serde_json::Map::new();
    if cfg.task.name != "cartpole" {
        ctx.info(format!("{}: loading the training corpus", cfg.task.name));
    }
    let env: Box<dyn Env> = match bodyhand_tasks::make_task(&cfg.task)? {
        Task::CartPole(env) => env,
        Task::Residual(task) => {
            std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
            bodyhand_fileio::write_json_atomic(&out.join("constant_gates.json"), &task.constant_gates)?;
            bodyhand_plant::training::write_run_configs(out, &task.setup)?;
            let g = &task.constant_gates;
            ctx.info(format!(
                "residual: {} clips, {} frames, variant {}; constant gates m^M {:.4} m^L {:.4}, reward gates {:.4} / {:.4} / {:.4}",
                task.references.len(),
                g.frames,
                task.task.variant.name(),
                g.action_manip,
                g.action_loco,
                g.interhand_tips,
                g.inter_wrist,
                g.wrist_dir_far
            ));
            Box::new(task.env)
        }
        Task::Tracker(task) => {
            std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
            bodyhand_plant::training::write_run_configs(out, &task.setup)?;
            ctx.info(format!(
                "tracker: {} clips, {} frames; harness h_max from {} (zero share {}), pushes {}",
                task.clips,
                task.frames,
                task.task.harness.initial_max,
                task.task.harness.zero_share,
                if task.task.pushes.enabled { "on" } else { "off" }
            ));
            // The physical limit of this run's stepping, on copies of its first states.
            let substeps = task.setup.model.cfg.substeps;
            let mut env = task.env;
            let mut buf = StepBuffers::new(env.spec());
            env.reset(cfg.runner.seed, false, &mut buf);
            let raw = env.raw_mj_steps_per_s(2.0);
            ctx.info(format!(
                "tracker: raw mj_step {raw:.0}/s on {} threads (physical limit {:.0} env steps/s)",
                rayon::current_num_threads(),
                raw / substeps as f64
            ));
            extra.insert("raw_mj_steps_per_s".into(), json!(raw));
            extra.insert("physical_limit_env_steps_per_s".into(), json!(raw / substeps as f64));
            Box::new(env)
        }
    };
    Ok((env, extra))
}

type Extra = serde_json::Map<String, serde_json::Value>;

/// The run's configuration with the flags' overrides, the policy heads fitted to the task.
fn configured(mut cfg: TrainConfig, a: &Args) -> Result<TrainConfig> {
    if let Some(s) = a.seed {
        cfg.runner.seed = s;
    }
    if let Some(m) = a.max_iterations {
        cfg.runner.max_iterations = m;
    }
    bodyhand_plant::training::fit_policy_heads(&mut cfg)?;
    Ok(cfg)
}

/// The run in `dir` resumed, under its own configuration or the one the flags name.
fn resume(ctx: &Ctx, a: &Args, dir: &Path) -> Result<(Runner, Extra)> {
    let cfg = match (&a.config, &a.task) {
        (None, None) => runner::checkpoint_config(dir)?,
        _ => resolve_config(a.task.as_deref(), a.config.as_deref())?,
    };
    let cfg = configured(cfg, a)?;
    let mut measured = None;
    let r = Runner::resume_with(dir, Some(cfg), |c| {
        let (env, extra) = make_env(ctx, c, &a.out)?;
        measured = Some(extra);
        Ok(env)
    })?;
    ctx.info(format!("resuming {} at iteration {} ({} env steps)", dir.display(), r.iteration, r.env_steps));
    Ok((r, measured.unwrap_or_default()))
}

/// A new run, warm-started when its config says `runner.init_from`.
fn start(ctx: &Ctx, a: &Args) -> Result<(Runner, Extra)> {
    let cfg = configured(resolve_config(a.task.as_deref(), a.config.as_deref())?, a)?;
    let (env, mut extra) = make_env(ctx, &cfg, &a.out)?;
    let mut r = Runner::with_env(cfg, env)?;
    if let Some(from) = r.cfg.runner.init_from.clone() {
        r.warm_start()?;
        ctx.info(format!("warm start: the networks and normalizers of {}", from.display()));
        extra.insert("init_from".into(), json!(from));
    }
    Ok((r, extra))
}

/// The human summary of a finished invocation.
fn summary_line(runner: &Runner, outcome: Outcome, wall_s: f64, out: &Path) -> String {
    let how = match outcome {
        Outcome::Finished => "finished",
        Outcome::Solved => "solved",
        Outcome::Interrupted => "interrupted (resume with --resume)",
    };
    format!(
        "{}: {how} after {} iterations, {} env steps, {:.1} s; mean return {}; solved: {}\n  checkpoint {}\n  policy {}\n  curves {}",
        runner.spec.task,
        runner.iteration,
        runner.env_steps,
        wall_s,
        runner.log.last().map(|r| format!("{:.1}", r.mean_return)).unwrap_or_else(|| "-".into()),
        runner.solved.map(|s| format!("at {} env steps", s.env_steps)).unwrap_or_else(|| "no".into()),
        out.join(runner::CHECKPOINT_FILE).display(),
        out.join("policy.onnx").display(),
        out.join("curves.png").display()
    )
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    let (mut runner, mut extra) = match &a.resume {
        Some(dir) => resume(ctx, &a, dir)?,
        None => start(ctx, &a)?,
    };
    let net = runner.ppo.inference_net();
    let heads = net.actor_heads.len().max(1);
    ctx.info(format!("policy: {} actor parameters ({heads} head{})", net.actor_parameter_count(), if heads == 1 { "" } else { "s" }));
    let stop = install_stop_flag()?;
    let pb = ctx.progress(runner.cfg.runner.max_iterations as u64, "train");
    let t0 = Instant::now();
    let first_new = runner.log.len();
    let outcome = runner.train(&a.out, &stop, Some(&pb))?;
    pb.finish_and_clear();
    let wall_s = t0.elapsed().as_secs_f64();
    let last = runner.log.last();
    // Collection throughput of this invocation's iterations (the update excluded).
    let new = &runner.log[first_new.min(runner.log.len())..];
    let collected: f64 = new.iter().map(|r| r.collection_s).sum();
    let new_steps = (new.len() * runner.spec.num_envs * runner.cfg.runner.num_steps_per_env) as f64;
    extra.insert("env_steps_per_s".into(), json!(if collected > 0.0 { new_steps / collected } else { 0.0 }));
    if let Some(h) = last.and_then(|r| r.env.get("harness_max")) {
        extra.insert("final_harness_max".into(), json!(h));
    }
    let mut v = json!({
        "task": runner.spec.task,
        "actor_parameters": runner.ppo.inference_net().actor_parameter_count(),
        "out": a.out,
        "outcome": outcome,
        "iterations": runner.iteration,
        "env_steps": runner.env_steps,
        "mean_return": last.map(|r| r.mean_return).filter(|v| v.is_finite()),
        "success_return": runner.cfg.runner.success_return,
        "solved": runner.solved,
        "wall_s": wall_s,
        "checkpoint": a.out.join(runner::CHECKPOINT_FILE),
        "policy_onnx": a.out.join("policy.onnx"),
        "policy_metadata": a.out.join("policy.json"),
        "log_csv": a.out.join("log.csv"),
        "curves_png": a.out.join("curves.png"),
    });
    if let Some(m) = v.as_object_mut() {
        m.extend(extra);
    }
    ctx.emit(&v, || summary_line(&runner, outcome, wall_s, &a.out));
    Ok(())
}
