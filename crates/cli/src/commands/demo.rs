//! `bodyhand demo`: every stage that exists, end to end on bundled data, deterministic.

use crate::inputs::{motion_files, MotionSource};
use crate::report::Ctx;
use anyhow::{Context, Result};
use bodyhand_calibrate::{calibrate, Mode, PairSet};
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
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    let stages = 6;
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

    let corpus = a.out.join("corpus");
    ctx.info(format!("[demo 2/{stages}] motion: synthesizing {} clips per regime ({} s, seed {}) into {}", a.per_regime, a.seconds, a.seed, corpus.display()));
    let pb = ctx.progress((a.per_regime * 5) as u64, "synthesize");
    let manifest = bodyhand_motion::synth::synth_corpus(&corpus, a.per_regime, a.seed, a.seconds, |_| pb.inc(1))?;
    pb.finish_and_clear();
    let hours: f64 = manifest.clips.iter().map(|c| c.duration).sum::<f64>() / 3600.0;
    ctx.info(format!("  {} clips, {:.1} min of 120 Hz SOMA-rig BVH", manifest.clips.len(), hours * 60.0));

    let pairs = PairSet::load(&a.pairs)?;
    ctx.info(format!("[demo 3/{stages}] calibrate: {} poses from {}", pairs.poses.len(), a.pairs.display()));
    let mut cals = Vec::new();
    for mode in [Mode::Scalar, Mode::Triaxial] {
        let cal = calibrate(&robot, &pairs, mode, &a.pairs)?;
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

    ctx.info(format!("[demo 4/{stages}] retarget: body IK of the corpus with both calibrations (Table I)"));
    let files = motion_files(&corpus)?;
    let source = MotionSource { mapping: None, rigs: PathBuf::from("assets/rigs"), body_model: None };
    let mut table = serde_json::Map::new();
    for (name, cal) in &cals {
        let m = super::retarget::run_batch(ctx, &robot, cal, &files, &corpus, &source, &a.out.join("retarget").join(name), &[], name)
            .with_context(|| format!("retargeting with the {name} calibration"))?;
        let t = m.totals();
        table.insert(name.to_string(), json!({"clips": m.clips.len(), "frames": t.frames, "root_mm": t.root_mm(), "wrist_mm": t.wrist_mm(), "ankle_mm": t.ankle_mm()}));
    }
    ctx.info("  | Method            | Root (mm) | Wrist (mm) | Ankle (mm) |".to_string());
    for (name, label) in [("scalar", "Scalar, 1 pose"), ("triaxial", "Triaxial, 7 poses")] {
        let r = &table[name];
        ctx.info(format!(
            "  | {label:<17} | {:>9.2} | {:>10.2} | {:>10.2} |",
            r["root_mm"].as_f64().unwrap_or(f64::NAN),
            r["wrist_mm"].as_f64().unwrap_or(f64::NAN),
            r["ankle_mm"].as_f64().unwrap_or(f64::NAN)
        ));
    }

    ctx.info(format!("[demo 5/{stages}] hands: DexPilot retargeting of the manipulation and close-bimanual clips"));
    let hands_cfg = super::hands::load_config(&a.robot, None)?;
    let mut hand_rows = Vec::new();
    let (mut pinch_frames, mut pinch_ok, mut tip_err_sum, mut scored) = (0usize, 0.0f64, 0.0f64, 0usize);
    for c in manifest.clips.iter().filter(|c| matches!(c.regime.name(), "manipulation" | "close-bimanual")) {
        let clip = source.load(&corpus.join(&c.file))?;
        let t = super::hands::retarget_clip(&robot, &hands_cfg, &clip, || {})?;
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
    let hands_summary = json!({
        "clips": hand_rows,
        "pinch_frames": pinch_frames,
        "pinch_success": if pinch_frames > 0 { Some(pinch_ok / pinch_frames as f64) } else { None },
        "thumb_tip_err_cm": tip_err_sum / scored.max(1) as f64,
    });

    let curation = curate_step(ctx, &robot, &a, stages)?;

    let summary = json!({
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
    ctx.info(format!("[demo {stages}/{stages}] curate: the triaxial retargeting of the corpus into {}", out.display()));
    if out.exists() {
        std::fs::remove_dir_all(&out).with_context(|| format!("clearing {}", out.display()))?;
    }
    let summary = super::curate::curate_dir(ctx, robot, &a.robot, bodyhand_curate::CurateConfig::default(), &input, &out, None)?;
    for line in super::curate::human_summary(&summary).lines() {
        ctx.info(format!("  {line}"));
    }
    Ok(summary)
}
