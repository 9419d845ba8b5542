//! `bodyhand bench retarget`: body-IK frames/s on one core over a corpus, and output
//! jitter against the source motion's.

use crate::motion_args::MotionSourceArgs;
use crate::report::Ctx;
use anyhow::Result;
use bodyhand_calibrate::{calibrate, Mode, PairSet};
use bodyhand_motion::source::motion_files;
use bodyhand_retarget::{IkConfig, Retargeter};
use bodyhand_robot::Robot;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    #[arg(long, default_value = "assets/calibration/ao29_pairs.json")]
    pairs: PathBuf,
    /// A motion file or directory (e.g. a synthesized corpus).
    #[arg(long)]
    input: PathBuf,
    /// Stop after this many clips.
    #[arg(long, default_value_t = 1000)]
    max_clips: usize,
    /// Warm-start every frame from a constant-velocity prediction of the last two
    /// solutions (off by default, see IkConfig::predict_warm_start).
    #[arg(long)]
    predict: bool,
    /// The solver's relative cost tolerance (0: the step-size test only, as before).
    #[arg(long)]
    relative_cost_tolerance: Option<f64>,
    /// The solver's effector step tolerance in m (0: off; see IkConfig::effector_step_tolerance).
    #[arg(long)]
    effector_step_tolerance: Option<f64>,
    /// Let the step push body joints past their limits (and the projection pull them
    /// back), as before IkConfig::hold_joints_at_limits.
    #[arg(long)]
    no_hold_at_limits: bool,
    #[command(flatten)]
    source: MotionSourceArgs,
}

/// CPU seconds the calling thread has used, from /proc/thread-self/stat (10 ms ticks);
/// `None` off Linux. On a shared machine wall time counts other jobs; this does not.
fn thread_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let after = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Ratio of a signal's mean absolute second difference to that of its moving-average
/// (9 samples) smoothed version: 1 means no high-frequency content beyond the motion.
fn jitter_ratio(series: &[Vec<f64>]) -> (f64, f64) {
    let t = series.len();
    if t < 12 {
        return (0.0, 0.0);
    }
    let d = series[0].len();
    let smooth: Vec<Vec<f64>> = (0..t)
        .map(|i| {
            let (a, b) = (i.saturating_sub(4), (i + 4).min(t - 1));
            (0..d).map(|k| (a..=b).map(|j| series[j][k]).sum::<f64>() / (b - a + 1) as f64).collect()
        })
        .collect();
    let acc = |s: &[Vec<f64>]| {
        let mut sum = 0.0;
        let mut n = 0;
        for i in 5..t - 5 {
            for k in 0..d {
                sum += (s[i + 1][k] - 2.0 * s[i][k] + s[i - 1][k]).abs();
                n += 1;
            }
        }
        sum / n.max(1) as f64
    };
    (acc(series), acc(&smooth))
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    let robot = Robot::load(&a.robot)?;
    let pairs = PairSet::load(&a.pairs)?;
    let cal = calibrate(&robot, &pairs, Mode::Triaxial, &a.pairs)?;
    let defaults = IkConfig::default();
    let cfg = IkConfig {
        predict_warm_start: a.predict,
        relative_cost_tolerance: a.relative_cost_tolerance.unwrap_or(defaults.relative_cost_tolerance),
        effector_step_tolerance: a.effector_step_tolerance.unwrap_or(defaults.effector_step_tolerance),
        hold_joints_at_limits: !a.no_hold_at_limits,
        ..defaults
    };
    let cfg_tol = cfg.relative_cost_tolerance;
    let cfg_eff_tol = cfg.effector_step_tolerance;
    let retargeter = Retargeter::new(&robot, &cal, cfg)?;
    let mut ik = retargeter.solver();
    let files = motion_files(&a.input)?;
    let files = &files[..files.len().min(a.max_clips)];
    let pb = ctx.progress(files.len() as u64, "bench IK");
    let (mut frames, mut secs, mut iters) = (0usize, 0.0f64, 0.0f64);
    let mut cpu = Some(0.0f64);
    let (mut root_mm, mut wrist_mm, mut ankle_mm, mut n_wrist, mut n_ankle) = (0.0, 0.0, 0.0, 0usize, 0usize);
    let (mut out_raw, mut out_smooth, mut src_raw, mut src_smooth) = (0.0, 0.0, 0.0, 0.0);
    let source = a.source.source();
    for f in files {
        let clip = source.load(f)?;
        let t0 = Instant::now();
        let c0 = thread_cpu_s();
        let r = retargeter.retarget(&mut ik, &clip);
        secs += t0.elapsed().as_secs_f64();
        cpu = cpu.zip(c0.zip(thread_cpu_s()).map(|(a, b)| b - a)).map(|(s, d)| s + d);
        for (pe, _) in r.pos_err.iter().zip(&r.ori_err) {
            root_mm += pe[0] * 1e3;
            for (k, name) in r.meta.effectors.iter().enumerate() {
                if name.contains("wrist") {
                    wrist_mm += pe[k] * 1e3;
                    n_wrist += 1;
                } else if name.contains("ankle") {
                    ankle_mm += pe[k] * 1e3;
                    n_ankle += 1;
                }
            }
        }
        frames += r.frames();
        iters += r.meta.mean_iterations * r.frames() as f64;
        let joints: Vec<Vec<f64>> = r.qpos.iter().map(|q| robot.body_joints.iter().map(|j| q[j.qpos_adr]).collect()).collect();
        let human: Vec<Vec<f64>> = clip.frames.iter().map(|h| h.body_pos.iter().flatten().copied().collect()).collect();
        let (o, os) = jitter_ratio(&joints);
        let (s, ss) = jitter_ratio(&human);
        out_raw += o;
        out_smooth += os;
        src_raw += s;
        src_smooth += ss;
        pb.inc(1);
    }
    pb.finish_and_clear();
    let fps = frames as f64 / secs.max(1e-12);
    let cpu_fps = cpu.filter(|c| *c > 0.0).map(|c| frames as f64 / c);
    let out_ratio = out_raw / out_smooth.max(1e-300);
    let src_ratio = src_raw / src_smooth.max(1e-300);
    let v = json!({
        "clips": files.len(),
        "frames": frames,
        "seconds": secs,
        "frames_per_s_per_core": fps,
        "cpu_s": cpu,
        "frames_per_cpu_s": cpu_fps,
        "prediction": a.predict,
        "relative_cost_tolerance": cfg_tol,
        "effector_step_tolerance_m": cfg_eff_tol,
        "hold_joints_at_limits": !a.no_hold_at_limits,
        "root_mm": root_mm / frames.max(1) as f64,
        "wrist_mm": wrist_mm / n_wrist.max(1) as f64,
        "ankle_mm": ankle_mm / n_ankle.max(1) as f64,
        "mean_iterations": iters / frames.max(1) as f64,
        "output_jitter_ratio": out_ratio,
        "source_jitter_ratio": src_ratio,
        "output_mean_abs_joint_accel_rad_s2": out_raw / files.len().max(1) as f64 * 120.0 * 120.0,
    });
    ctx.emit(&v, || {
        format!(
            "body IK: {frames} frames from {} clips in {secs:.2} s on one core = {fps:.0} frames/s per core ({:.2} LM iterations/frame){}\n  post-IK mean errors: root {:.2} mm, wrist {:.2} mm, ankle {:.2} mm\n  jitter (mean |d2| / its 9-sample smoothed value): output {out_ratio:.3}, source motion {src_ratio:.3}",
            files.len(),
            iters / frames.max(1) as f64,
            cpu_fps.map_or(String::new(), |f| format!("; {f:.0} frames per CPU-second of the solving thread")),
            root_mm / frames.max(1) as f64,
            wrist_mm / n_wrist.max(1) as f64,
            ankle_mm / n_ankle.max(1) as f64,
        )
    });
    Ok(())
}
