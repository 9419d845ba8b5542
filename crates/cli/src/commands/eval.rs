//! `bodyhand eval`: the residual benchmark (design.md §12) on a suite: every motion × R matched
//! replicas per condition, replica means within a motion, motion-equal aggregation per
//! regime and overall; Table III (geometry, raw saturation) and with `--tracking` Table IV
//! (success, height-normalized body error, root orientation error), as Markdown and JSON.

use crate::report::Ctx;
use anyhow::{bail, Context, Result};
use bodyhand_plant::eval::{evaluate, geometry_table, push_recovery_table, tracking_table, ConditionReport, EvalOptions};
use bodyhand_plant::setup::load_setup_with_hands;
use bodyhand_plant::suite::{load_references, SuiteManifest};
use bodyhand_plant::training::{TrainedRun, CONDITIONS, RESIDUAL_OFF};

use bodyhand_plant::conditions::condition;
use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;

/// The trained runs of the named conditions (`bodyhand_plant::conditions`), with their
/// warnings printed.
fn load_conditions(
    ctx: &Ctx,
    names: &[String],
    runs: &std::path::Path,
    model: &bodyhand_plant::PlantModel,
) -> Result<Vec<Option<TrainedRun>>> {
    let loaded = bodyhand_plant::conditions::load_conditions(names, runs, model)?;
    for w in &loaded.warnings {
        ctx.info(format!("warning: {w}"));
    }
    Ok(loaded.runs)
}

/// Evaluates each named condition on `refs`, with a progress bar per condition.
fn evaluate_conditions(
    ctx: &Ctx,
    model: &bodyhand_plant::PlantModel,
    refs: &[Arc<bodyhand_plant::PlantReference>],
    names: &[String],
    learned: &[Option<TrainedRun>],
    opt: &EvalOptions,
) -> Vec<ConditionReport> {
    let mut reports = Vec::new();
    for (name, l) in names.iter().zip(learned) {
        let cond = condition(model, name, l);
        let pb = ctx.progress((refs.len() * opt.replicas) as u64, name);
        let r = evaluate(model, refs, &cond, opt, || pb.inc(1));
        pb.finish_and_clear();
        ctx.info(format!("  {name}: {} episodes, {} control steps in {:.1} s", r.episodes, r.control_steps, r.wall_s));
        reports.push(r);
    }
    reports
}

/// Evaluates each named condition on `refs`; learned ones load `<runs>/<name>/`.
pub fn run_conditions(
    ctx: &Ctx,
    model: &bodyhand_plant::PlantModel,
    refs: &[Arc<bodyhand_plant::PlantReference>],
    names: &[String],
    runs: &std::path::Path,
    opt: &EvalOptions,
) -> Result<Vec<ConditionReport>> {
    let learned = load_conditions(ctx, names, runs, model)?;
    Ok(evaluate_conditions(ctx, model, refs, names, &learned, opt))
}

/// One episode of the suite (replica 0 of motion `motion`) replayed under every named
/// condition in turn, for a recording or a trace.
struct EpisodeReplay<'a> {
    model: &'a bodyhand_plant::PlantModel,
    reference: &'a Arc<bodyhand_plant::PlantReference>,
    motion: usize,
    names: &'a [String],
    learned: &'a [Option<TrainedRun>],
    opt: &'a EvalOptions,
}

impl EpisodeReplay<'_> {
    fn run(&self, visit: impl FnMut(usize, &str, &bodyhand_plant::env::PlantEnv, Option<&bodyhand_plant::pushes::Kick>)) -> Result<()> {
        bodyhand_plant::conditions::replay_episode(self.model, self.reference, self.motion, self.names, self.learned, self.opt, visit);
        Ok(())
    }

    /// Writes one rerun file: the human reference once, each condition's robot and
    /// per-frame errors side by side; returns the number of frames.
    fn record(&self, path: &std::path::Path) -> Result<u64> {
        use bodyhand_plant::metrics::FrameErrors;
        let mut rec = bodyhand_record::EpisodeRecording::create(path, "bodyhand_eval")?;
        let mut failure: Option<anyhow::Error> = None;
        let mut bodies = Vec::new();
        let mut tree_logged = false;
        self.run(|k, name, env, _| {
            if !tree_logged {
                rec.robot_tree(&env.sim.body_parents());
                tree_logged = true;
            }
            let t = env.t;
            rec.set_frame(t as i64, t as f64 * bodyhand_plant::reward::CONTROL_DT);
            let r = &env.reference;
            env.sim.body_positions(&mut bodies);
            let tips: Vec<[f64; 3]> = env.robot_geometry.tips.iter().flatten().copied().collect();
            let errors = FrameErrors::of(&env.robot_geometry, &r.geometry[t], &r.human_thumb_dist[t]);
            let mut log = || -> Result<()> {
                if k == 0 {
                    rec.log_human(&r.human[t])?;
                    let g = env.overrides().action.unwrap_or(r.gate[t]);
                    rec.log_signal("gate_manip", g.manip)?;
                    rec.log_signal("gate_loco", g.loco)?;
                }
                rec.log_robot(name, &bodies)?;
                rec.log_robot_points(name, "fingertips", &tips)?;
                for (key, v) in errors.named() {
                    if let Some(v) = v {
                        rec.log_error(name, key, v)?;
                    }
                }
                Ok(())
            };
            if let Err(e) = log() {
                failure.get_or_insert(e);
            }
        })?;
        if let Some(e) = failure {
            return Err(e.context(format!("{}: writing the recording", path.display())));
        }
        let frames = rec.frames();
        rec.finish()?;
        Ok(frames)
    }

    /// Writes the frame-by-frame CSV trace (`bodyhand_plant::trace`); returns the number
    /// of rows.
    fn trace(&self, path: &std::path::Path) -> Result<usize> {
        let mut trace: Option<bodyhand_plant::trace::EpisodeTrace> = None;
        self.run(|_, name, env, kick| trace.get_or_insert_with(|| bodyhand_plant::trace::EpisodeTrace::new(env)).push(name, env, kick))?;
        let trace = trace.unwrap_or_default();
        bodyhand_fileio::write_atomic(path, trace.csv().as_bytes()).with_context(|| format!("{}: writing the trace", path.display()))?;
        Ok(trace.rows().count())
    }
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
    /// Plant configuration (default: the learned runs' own, else configs/plant.toml).
    #[arg(long)]
    plant_config: Option<PathBuf>,
    /// Action-gate configuration (default: the learned runs' own, else configs/gate.toml).
    #[arg(long)]
    gate_config: Option<PathBuf>,
    /// Hand-retargeting configuration (default: the profile's `[hands] config`, else
    /// hands.toml next to the profile; not read for a robot without hands).
    #[arg(long)]
    hands_config: Option<PathBuf>,
    /// Body tracker: `reference` (PD targets at the retargeted posture) or a learned
    /// tracker's ONNX file.
    #[arg(long, default_value = "reference")]
    tracker: String,
    /// Support-harness strength override (0 = off).
    #[arg(long)]
    harness: Option<f64>,
    /// Evaluate without domain randomization and observation corruption (the live loop's
    /// conditions).
    #[arg(long)]
    no_randomize: bool,
    /// Kick the root at random during every episode with the tracker task's push schedule
    /// (every 1-3 s, up to 0.5 m/s horizontal, 0.2 m/s vertical, 0.5 rad/s), drawn from
    /// the replica seed so every condition gets the same kicks.
    #[arg(long)]
    pushes: bool,
    /// Also print the tracking-preservation table (Table IV).
    #[arg(long)]
    tracking: bool,
    /// Write report.md and report.json here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write a rerun recording (.rrd) of one episode (replica 0) of `--record-motion`
    /// under every evaluated condition: human reference, robots, per-frame errors.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Write a frame-by-frame CSV of the same episode under every evaluated condition:
    /// root error (and its along/across-track split), distal height error, tilt, speeds,
    /// the termination limits and the test that ended it.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// The suite motion to record or trace (default: the first).
    #[arg(long)]
    record_motion: Option<String>,
}

/// Refuses flag combinations that cannot run, before any work.
fn check_args(a: &Args) -> Result<()> {
    if a.replicas == 0 {
        bail!("--replicas must be at least 1");
    }
    if let Some(path) = &a.record {
        bodyhand_record::EpisodeRecording::check_target(path).context("--record")?;
    }
    if let Some(path) = &a.trace {
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
        if !dir.is_dir() {
            bail!("--trace {}: folder {} does not exist", path.display(), dir.display());
        }
    }
    if a.record_motion.is_some() && a.record.is_none() && a.trace.is_none() {
        bail!("--record-motion names the episode of --record or --trace; give one of them");
    }
    if let Some(h) = a.harness {
        if !(h >= 0.0 && h.is_finite()) {
            bail!("--harness must be a non-negative number, got {h}");
        }
    }
    Ok(())
}

/// The plant setup the conditions run on: the runs' own plant and gate configurations
/// unless the flags name others, the tracker and the harness of the flags.
fn load_model(a: &Args, names: &[String]) -> Result<(bodyhand_plant::PlantSetup, bodyhand_plant::PlantModel)> {
    let (run_plant, run_gate) = run_configs(names, &a.runs)?;
    let plant_config = a.plant_config.clone().or(run_plant);
    let gate_config = a.gate_config.clone().or(run_gate);
    let setup = load_setup_with_hands(&a.robot, plant_config.as_deref(), gate_config.as_deref(), a.hands_config.as_deref())?;
    let tracker = bodyhand_plant::control::tracker::load(&a.tracker, &setup.model.robot)?;
    let mut model = (*setup.model).clone().with_tracker(tracker);
    if let Some(h) = a.harness {
        model.cfg.harness.strength = h;
    }
    Ok((setup, model))
}

/// `--record` and `--trace` of one episode: their `--json` entries (null when not asked).
fn record_and_trace(ctx: &Ctx, a: &Args, replay: Option<&EpisodeReplay>) -> Result<(serde_json::Value, serde_json::Value)> {
    let n = replay.map_or(0, |r| r.names.len());
    let recording = match (&a.record, replay) {
        (Some(path), Some(r)) => {
            let frames = r.record(path)?;
            ctx.info(format!("eval: recorded {} ({n} conditions, {frames} frames) to {}", r.reference.name, path.display()));
            json!({"path": path.display().to_string(), "motion": r.reference.name, "frames": frames})
        }
        _ => serde_json::Value::Null,
    };
    let trace = match (&a.trace, replay) {
        (Some(path), Some(r)) => {
            let rows = r.trace(path)?;
            ctx.info(format!("eval: traced {} ({n} conditions, {rows} rows) to {}", r.reference.name, path.display()));
            json!({"path": path.display().to_string(), "motion": r.reference.name, "rows": rows})
        }
        _ => serde_json::Value::Null,
    };
    Ok((recording, trace))
}

/// The Markdown report: Table III overall and per regime, Table IV with `--tracking`, the
/// push-recovery table with `--pushes`, and the runs' training table.
fn markdown_report(a: &Args, names: &[String], motions: usize, reports: &[ConditionReport]) -> String {
    let mut md = format!("## Overall ({motions} motions x {} replicas)\n\n{}", a.replicas, geometry_table(reports, None));
    let regimes: std::collections::BTreeSet<String> = reports.iter().flat_map(|r| r.per_regime.keys().cloned()).collect();
    for k in &regimes {
        md += &format!("\n## {k}\n\n{}", geometry_table(reports, Some(k)));
    }
    if a.tracking {
        md += &format!("\n## Tracking preservation\n\n{}", tracking_table(reports));
    }
    let recovery = push_recovery_table(reports);
    if !recovery.is_empty() {
        md += &format!("\n## Push recovery\n\n{recovery}");
    }
    let training = training_table(names, &a.runs);
    if !training.is_empty() {
        md += &format!("\n## Training\n\n{training}");
    }
    md
}

/// Each condition's overall figures, with its per-regime ones, episodes and wall time.
fn conditions_json(reports: &[ConditionReport]) -> Result<serde_json::Map<String, serde_json::Value>> {
    let mut conditions = serde_json::Map::new();
    for r in reports {
        let mut c = serde_json::to_value(&r.overall)?;
        c["per_regime"] = serde_json::to_value(&r.per_regime)?;
        c["episodes"] = json!(r.episodes);
        c["wall_s"] = json!(r.wall_s);
        conditions.insert(r.name.clone(), c);
    }
    Ok(conditions)
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    check_args(&a)?;
    let suite = SuiteManifest::load(&a.suite)?;
    let names: Vec<String> =
        if a.conditions.iter().any(|c| c == "all") { CONDITIONS.iter().map(|s| s.to_string()).collect() } else { a.conditions.clone() };
    let (setup, model) = load_model(&a, &names)?;
    ctx.info(format!("eval: {} motions from {}", suite.motions.len(), a.suite.display()));
    let refs = load_references(&model, setup.hands_cfg.as_ref(), &setup.gate_cfg, &a.suite, &suite)?;
    let refs: Vec<_> = refs.into_iter().map(Arc::new).collect();
    let pushes = a.pushes.then(bodyhand_plant::pushes::Pushes::default);
    let opt = EvalOptions { replicas: a.replicas, seed: a.seed, randomize: !a.no_randomize, pushes };
    let record_index = match &a.record_motion {
        Some(n) => Some(
            refs.iter()
                .position(|r| &r.name == n)
                .with_context(|| format!("--record-motion {n}: no such motion in {}", a.suite.display()))?,
        ),
        None => (a.record.is_some() || a.trace.is_some()).then_some(0),
    };
    let learned = load_conditions(ctx, &names, &a.runs, &model)?;
    let reports = evaluate_conditions(ctx, &model, &refs, &names, &learned, &opt);
    let replay =
        record_index.map(|i| EpisodeReplay { model: &model, reference: &refs[i], motion: i, names: &names, learned: &learned, opt: &opt });
    let (recording, trace) = record_and_trace(ctx, &a, replay.as_ref())?;
    let md = markdown_report(&a, &names, refs.len(), &reports);
    let config_of = |p: &Option<PathBuf>| p.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "built-in defaults".into());
    let summary = json!({
        "suite": a.suite.display().to_string(),
        "motions": refs.len(),
        "replicas": a.replicas,
        "seed": a.seed,
        "harness_strength": model.cfg.harness.strength,
        "tracker": model.tracker.info(),
        "plant_config": config_of(&setup.plant_cfg_path),
        "gate_config": config_of(&setup.gate_cfg_path),
        "randomize": !a.no_randomize,
        "pushes": pushes,
        // What each condition's `kicks` counts by: bin lower edges and the ending window.
        "kick_bins_m_s": bodyhand_plant::pushes::KICK_BINS_M_S,
        "recovery_window_s": bodyhand_plant::pushes::RECOVERY_WINDOW_S,
        "conditions": conditions_json(&reports)?,
        "recording": recording,
        "trace": trace,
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

/// The plant and gate configurations the learned conditions' runs trained with (they
/// must agree, so every condition is evaluated on the plant it learned on).
fn run_configs(names: &[String], runs: &std::path::Path) -> Result<(Option<PathBuf>, Option<PathBuf>)> {
    let mut found: [Option<(PathBuf, Vec<u8>)>; 2] = [None, None];
    for name in names.iter().filter(|n| n.as_str() != RESIDUAL_OFF) {
        for (slot, file) in found.iter_mut().zip([bodyhand_plant::training::RUN_PLANT_CONFIG, bodyhand_plant::training::RUN_GATE_CONFIG]) {
            let p = runs.join(name).join(file);
            let Ok(bytes) = std::fs::read(&p) else { continue };
            match slot {
                None => *slot = Some((p, bytes)),
                Some((first, b)) if *b != bytes => bail!("{} and {} differ: the learned conditions were trained on different configurations; pass --plant-config / --gate-config", first.display(), p.display()),
                Some(_) => {}
            }
        }
    }
    let [plant, gate] = found;
    Ok((plant.map(|p| p.0), gate.map(|g| g.0)))
}

/// One row per learned condition from its run's `log.csv`: iterations, env steps, the last
/// mean return, the summed collection + update time, and the curves it was drawn into.
/// Conditions without a readable log are left out (the policy alone is enough to evaluate).
fn training_table(names: &[String], runs: &std::path::Path) -> String {
    let mut rows = String::new();
    for name in names.iter().filter(|n| n.as_str() != RESIDUAL_OFF) {
        let dir = runs.join(name);
        let Ok(text) = std::fs::read_to_string(dir.join("log.csv")) else { continue };
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        let col = |k: &str| header.iter().position(|h| *h == k);
        let (Some(it), Some(steps), Some(ret), Some(coll), Some(upd)) =
            (col("iteration"), col("env_steps"), col("mean_return"), col("collection_s"), col("update_ms"))
        else {
            continue;
        };
        let (mut last, mut seconds) = (None, 0.0);
        for line in lines {
            let f: Vec<&str> = line.split(',').collect();
            let num = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
            seconds += num(coll).unwrap_or(0.0) + num(upd).unwrap_or(0.0) / 1000.0;
            last = Some((num(it), num(steps), num(ret)));
        }
        if let Some((Some(i), Some(n), r)) = last {
            let r = r.map(|r| format!("{r:.2}")).unwrap_or_else(|| "N/A".into());
            rows += &format!("| {name} | {i:.0} | {n:.0} | {r} | {:.0} | {} |\n", seconds, dir.join("curves.png").display());
        }
    }
    if rows.is_empty() {
        return rows;
    }
    format!("| Condition | Iterations | Env steps | Last mean return | Collection + update (s) | Curves |\n|---|---:|---:|---:|---:|---|\n{rows}")
}

#[cfg(test)]
mod tests {
    use super::training_table;

    #[test]
    fn training_table_reads_each_learned_run_log() {
        let runs = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(runs.path().join("full")).unwrap();
        let log =
            "iteration,env_steps,mean_return,collection_s,update_ms,reward_total\n1,100,0.5,2.0,500.0,0.04\n2,200,1.5,2.5,1000.0,0.05\n";
        std::fs::write(runs.path().join("full/log.csv"), log).unwrap();
        let names = ["residual-off", "full", "single-head"].map(String::from);
        let t = training_table(&names, runs.path());
        let rows: Vec<&str> = t.lines().skip(2).collect();
        assert_eq!(rows.len(), 1, "only the run with a log: {t}");
        assert!(rows[0].starts_with("| full | 2 | 200 | 1.50 | 6 |"), "{}", rows[0]);
        assert!(training_table(&names[..1], runs.path()).is_empty());
    }
}
