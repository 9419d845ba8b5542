//! `bodyhand demo`: every stage that exists, end to end on bundled data, deterministic.

use crate::report::Ctx;
use anyhow::{Context, Result};
use bodyhand_calibrate::{calibrate, Calibration, Mode, PairSet};
use bodyhand_motion::source::{motion_files, MotionSource};
use bodyhand_motion::synth::CorpusManifest;
use bodyhand_robot::{hold_pose_check, Robot};
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    #[arg(long, default_value = "assets/calibration/ao29_pairs.json")]
    pairs: PathBuf,
    /// Where the demo writes its artifacts.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Synthesized clips per motion regime.
    #[arg(long, default_value_t = 2)]
    per_regime: usize,
    /// Seconds per synthesized clip.
    #[arg(long, default_value_t = 12.0)]
    seconds: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// PPO iterations of the demo's small residual (the full ablation is
    /// `bodyhand train --config configs/residual*.toml`, then `bodyhand eval --conditions all`).
    #[arg(long, default_value_t = 40)]
    train_iterations: usize,
}

/// Stage 1: the robot loads and holds its home pose without support.
fn robot_step(ctx: &Ctx, a: &Args, stages: usize) -> Result<(Robot, serde_json::Value, bodyhand_robot::HoldCheck)> {
    ctx.info(format!("[demo 1/{stages}] robot: {}", a.robot.display()));
    let robot = Robot::load(&a.robot)?;
    let info = super::robot::info_json(&robot);
    let hold = hold_pose_check(&robot, 5.0);
    ctx.info(format!(
        "  {}: {} body DoF, {} hand DoF, {:.1} kg, {:.2} m; PD hold 5 s: pelvis drift {:.1} mm",
        robot.name,
        robot.body_joints.len(),
        robot.hand_joints.len(),
        robot.total_mass(),
        info["standing_height_m"].as_f64().unwrap_or(0.0),
        hold.pelvis_drift_m * 1e3
    ));
    Ok((robot, info, hold))
}

/// Stage 3: both calibrations from the bundled pairs, written to `out`.
fn calibrate_step(ctx: &Ctx, robot: &Robot, a: &Args, stages: usize) -> Result<Vec<(&'static str, Calibration)>> {
    let pairs = PairSet::load(&a.pairs)?;
    ctx.info(format!("[demo 3/{stages}] calibrate: {} poses from {}", pairs.poses.len(), a.pairs.display()));
    let mut cals = Vec::new();
    for mode in [Mode::Scalar, Mode::Triaxial] {
        let cal = calibrate(robot, &pairs, mode, &a.pairs)?;
        let name = if mode == Mode::Scalar { "scalar" } else { "triaxial" };
        bodyhand_fileio::write_json_atomic(&a.out.join(format!("calib_{name}.json")), &cal)?;
        let wrist = cal.effectors.iter().find(|e| e.name.contains("wrist"));
        ctx.info(format!(
            "  {name:<8}: rank {} condition {:.1}; wrist scale {:?}, fit residual {:.1} mm",
            cal.rank,
            cal.condition_number,
            wrist.map(|w| w.scale.map(|s| (s * 1000.0).round() / 1000.0)),
            wrist.map(|w| w.residual_rms_mm).unwrap_or(0.0)
        ));
        cals.push((name, cal));
    }
    Ok(cals)
}

/// Stage 4: body IK of the corpus with both calibrations, and Table I.
fn retarget_step(
    ctx: &Ctx,
    robot: &Robot,
    a: &Args,
    cals: &[(&str, Calibration)],
    stages: usize,
) -> Result<serde_json::Map<String, serde_json::Value>> {
    ctx.info(format!("[demo 4/{stages}] retarget: body IK of the corpus with both calibrations (Table I)"));
    let corpus = a.out.join("corpus");
    let files = motion_files(&corpus)?;
    let source = MotionSource::default();
    let mut table = serde_json::Map::new();
    for (name, cal) in cals {
        let m = super::retarget::run_batch(ctx, robot, cal, &files, &corpus, &source, &a.out.join("retarget").join(name), &[], name)
            .with_context(|| format!("retargeting with the {name} calibration"))?;
        let t = m.totals();
        table.insert(
            name.to_string(),
            json!({"clips": m.clips.len(), "frames": t.frames, "root_mm": t.root_mm(), "wrist_mm": t.wrist_mm(), "ankle_mm": t.ankle_mm()}),
        );
    }
    ctx.info("  | Method            | Root (mm) | Wrist (mm) | Ankle (mm) |");
    for (name, label) in [("scalar", "Scalar, 1 pose"), ("triaxial", "Triaxial, 7 poses")] {
        let r = &table[name];
        ctx.info(format!(
            "  | {label:<17} | {:>9.2} | {:>10.2} | {:>10.2} |",
            r["root_mm"].as_f64().unwrap_or(f64::NAN),
            r["wrist_mm"].as_f64().unwrap_or(f64::NAN),
            r["ankle_mm"].as_f64().unwrap_or(f64::NAN)
        ));
    }
    Ok(table)
}

/// Stage 5: DexPilot hand retargeting of the clips with hand work.
fn hands_step(ctx: &Ctx, robot: &Robot, a: &Args, manifest: &CorpusManifest, stages: usize) -> Result<serde_json::Value> {
    ctx.info(format!("[demo 5/{stages}] hands: DexPilot retargeting of the manipulation and close-bimanual clips"));
    let corpus = a.out.join("corpus");
    let source = MotionSource::default();
    let hands_cfg = super::hands::load_config(robot, None)?;
    let mut hand_rows = Vec::new();
    let (mut pinch_frames, mut pinch_ok, mut tip_err_sum, mut scored) = (0usize, 0.0f64, 0.0f64, 0usize);
    for c in manifest.clips.iter().filter(|c| matches!(c.regime.name(), "manipulation" | "close-bimanual")) {
        let clip = source.load(&corpus.join(&c.file))?;
        let t = super::hands::retarget_clip(robot, &hands_cfg, &clip, || {})?;
        let m = &t.metrics;
        pinch_frames += m.pinch_frames;
        pinch_ok += m.pinch_success.unwrap_or(0.0) * m.pinch_frames as f64;
        tip_err_sum += m.thumb_tip_err_cm * m.hand_frames as f64;
        scored += m.hand_frames;
        ctx.info(format!(
            "  {:<22} thumb-tip error {:.2} cm, pinch success {} over {} pinch frames, {:.1} iterations/solve",
            c.name,
            m.thumb_tip_err_cm,
            m.pinch_success.map(|p| format!("{:.1}%", p * 100.0)).unwrap_or_else(|| "n/a".into()),
            m.pinch_frames,
            t.mean_iterations
        ));
        hand_rows.push(json!({"clip": c.name, "metrics": m}));
    }
    Ok(json!({
        "clips": hand_rows,
        "pinch_frames": pinch_frames,
        "pinch_success": if pinch_frames > 0 { Some(pinch_ok / pinch_frames as f64) } else { None },
        "thumb_tip_err_cm": tip_err_sum / scored.max(1) as f64,
    }))
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    let stages = 8;
    let (robot, info, hold) = robot_step(ctx, &a, stages)?;
    let corpus = a.out.join("corpus");
    ctx.info(format!(
        "[demo 2/{stages}] motion: synthesizing {} clips per regime ({} s, seed {}) into {}",
        a.per_regime,
        a.seconds,
        a.seed,
        corpus.display()
    ));
    let pb = ctx.progress((a.per_regime * 5) as u64, "synthesize");
    let manifest = bodyhand_motion::synth::synth_corpus(&corpus, a.per_regime, a.seed, a.seconds, |_| pb.inc(1))?;
    pb.finish_and_clear();
    let hours: f64 = manifest.clips.iter().map(|c| c.duration).sum::<f64>() / 3600.0;
    ctx.info(format!("  {} clips, {:.1} min of 120 Hz SOMA-rig BVH", manifest.clips.len(), hours * 60.0));
    let cals = calibrate_step(ctx, &robot, &a, stages)?;
    let table = retarget_step(ctx, &robot, &a, &cals, stages)?;
    let hands_summary = hands_step(ctx, &robot, &a, &manifest, stages)?;
    let curation = curate_step(ctx, &robot, &a, stages)?;
    let residual = residual_steps(ctx, &a, stages)?;

    let summary = json!({
        "residual": residual,
        "curation": curation,
        "hands": hands_summary,
        "robot": info,
        "hold_check": hold,
        "corpus": {"dir": corpus.display().to_string(), "clips": manifest.clips.len(), "hours": hours},
        "table1": table,
        "out": a.out.display().to_string(),
    });
    bodyhand_fileio::write_json_atomic(&a.out.join("summary.json"), &summary)?;
    ctx.emit(&summary, || format!("[demo] done; summary in {}", a.out.join("summary.json").display()));
    Ok(())
}

/// Curates the triaxial retargeting of the corpus into `out/curate` (from scratch, so
/// a rerun never resumes stale records) and prints the funnel.
fn curate_step(ctx: &Ctx, robot: &Robot, a: &Args, stages: usize) -> Result<serde_json::Value> {
    let (input, out) = (a.out.join("retarget").join("triaxial"), a.out.join("curate"));
    ctx.info(format!("[demo 6/{stages}] curate: the triaxial retargeting of the corpus into {}", out.display()));
    if out.exists() {
        std::fs::remove_dir_all(&out).with_context(|| format!("clearing {}", out.display()))?;
    }
    let summary = super::curate::curate_dir(ctx, robot, &a.robot, bodyhand_curate::CurateConfig::default(), &input, &out, None)?;
    for line in super::curate::human_summary(&summary).lines() {
        ctx.info(format!("  {line}"));
    }
    Ok(summary)
}

/// Stages 7 and 8: a small held-out suite with the Residual Off table, then a small
/// residual trained for a few minutes on a disjoint training corpus and compared.
fn residual_steps(ctx: &Ctx, a: &Args, stages: usize) -> Result<serde_json::Value> {
    use super::suite::build_suite;
    use bodyhand_pipeline::SuiteSpec;
    use bodyhand_plant::eval::{geometry_table, EvalOptions};
    let suite_dir = a.out.join("suite");
    let train_dir = a.out.join("train_corpus");
    for d in [&suite_dir, &train_dir] {
        if d.exists() {
            std::fs::remove_dir_all(d).with_context(|| format!("clearing {}", d.display()))?;
        }
    }
    ctx.info(format!(
        "[demo 7/{stages}] residual benchmark: a held-out suite (5 regimes x 1, seed {}) and the Residual Off row",
        9001 + a.seed
    ));
    let suite = build_suite(
        ctx,
        &a.robot,
        &a.pairs,
        &suite_dir,
        &SuiteSpec { per_regime: 1, seed: 9001 + a.seed, seconds: a.seconds.max(12.0), spare: 2.0, regimes: &[], mirror: false },
    )?;
    let setup = bodyhand_plant::load_setup(&a.robot, None, None)?;
    let refs: Vec<_> = bodyhand_plant::suite::load_references(&setup.model, setup.hands_cfg.as_ref(), &setup.gate_cfg, &suite_dir, &suite)?
        .into_iter()
        .map(std::sync::Arc::new)
        .collect();
    let opt = EvalOptions { replicas: 2, seed: a.seed, randomize: true, pushes: None };
    let runs = a.out.join("runs");
    let off = super::eval::run_conditions(ctx, &setup.model, &refs, &["residual-off".to_string()], &runs, &opt)?;
    for line in geometry_table(&off, None).lines() {
        ctx.info(format!("  {line}"));
    }

    ctx.info(format!(
        "[demo 8/{stages}] residual: training corpus (manipulation, close-bimanual, locomotion + mirrors, seed {}), {} PPO iterations",
        1234 + a.seed,
        a.train_iterations
    ));
    let regimes: Vec<String> = ["manipulation", "close-bimanual", "locomotion"].iter().map(|s| s.to_string()).collect();
    build_suite(
        ctx,
        &a.robot,
        &a.pairs,
        &train_dir,
        &SuiteSpec { per_regime: 2, seed: 1234 + a.seed, seconds: a.seconds.max(12.0), spare: 1.0, regimes: &regimes, mirror: true },
    )?;
    let mut cfg = bodyhand_policy::TrainConfig::load(std::path::Path::new("configs/residual.toml"))?;
    cfg.task.params.insert("corpus".into(), toml::Value::String(train_dir.display().to_string()));
    cfg.task.params.insert("robot".into(), toml::Value::String(a.robot.display().to_string()));
    cfg.task.num_envs = 32;
    cfg.runner.max_iterations = a.train_iterations;
    cfg.runner.save_interval = a.train_iterations.max(1);
    let task = bodyhand_plant::training::make_residual_task(&cfg.task)?;
    let run_dir = runs.join("full");
    std::fs::create_dir_all(&run_dir)?;
    bodyhand_fileio::write_json_atomic(&run_dir.join("constant_gates.json"), &task.constant_gates)?;
    let mut runner = bodyhand_learn::Runner::with_env(cfg, Box::new(task.env))?;
    let t0 = std::time::Instant::now();
    let pb = ctx.progress(a.train_iterations as u64, "train");
    runner.train(&run_dir, &std::sync::atomic::AtomicBool::new(false), Some(&pb))?;
    pb.finish_and_clear();
    let train_s = t0.elapsed().as_secs_f64();
    let both = super::eval::run_conditions(ctx, &setup.model, &refs, &["residual-off".to_string(), "full".to_string()], &runs, &opt)?;
    ctx.info(format!("  trained {} iterations ({} env steps) in {:.0} s; held-out suite:", runner.iteration, runner.env_steps, train_s));
    for line in geometry_table(&both, None).lines() {
        ctx.info(format!("  {line}"));
    }
    let conditions: serde_json::Map<String, serde_json::Value> =
        both.iter().map(|r| (r.name.clone(), serde_json::to_value(&r.overall).unwrap_or_default())).collect();
    Ok(
        json!({"suite": suite_dir.display().to_string(), "train_s": train_s, "iterations": runner.iteration, "env_steps": runner.env_steps, "conditions": conditions}),
    )
}
