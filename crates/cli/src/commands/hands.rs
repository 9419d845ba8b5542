//! `bodyhand hands`: DexPilot hand retargeting of a clip — per-frame hand joint targets
//! (the profile's `hand_joints`, 32 for ao29) and how well they keep the human's
//! thumb–fingertip geometry.

use crate::motion_args::MotionSourceArgs;
use crate::report::Ctx;
use anyhow::{bail, Context, Result};
use bodyhand_hands::{BimanualRetargeter, ClipMetrics, HandsConfig, MetricsAccumulator, StepReport};
use bodyhand_motion::canonical::{HandFrame, HumanClip};
use bodyhand_robot::Robot;
use serde::Serialize;
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    /// Motion clip: a canonical clip (.hclip/.json), BVH, or SMPL .npz.
    #[arg(long)]
    input: PathBuf,
    /// Output JSON: per-frame hand joint targets, held frames, metrics.
    #[arg(long)]
    out: PathBuf,
    /// Retargeting configuration (default: the profile's `[hands] config`, else hands.toml
    /// next to the robot profile).
    #[arg(long, visible_alias = "hands-config")]
    config: Option<PathBuf>,
    #[command(flatten)]
    source: MotionSourceArgs,
}

/// One frame whose keypoints could not be retargeted (the previous targets were held).
#[derive(Debug, Clone, Serialize)]
pub struct HeldFrame {
    pub frame: usize,
    pub hand: String,
    pub reason: String,
}

/// The retargeted hand stream of one clip.
#[derive(Debug, Clone, Serialize)]
pub struct HandTargets {
    pub robot: String,
    pub clip: String,
    pub fps: f64,
    /// Joint names of each column of `targets`.
    pub joints: Vec<String>,
    /// β (robot / human hand size) used per robot hand, in profile order.
    pub beta: Vec<f64>,
    /// Radians, one row per frame.
    pub targets: Vec<Vec<f64>>,
    pub held: Vec<HeldFrame>,
    pub metrics: ClipMetrics,
    /// Mean solver iterations per hand per frame.
    pub mean_iterations: f64,
}

/// Retargets both hands of `clip`; `on_frame` is called after each frame (progress).
pub fn retarget_clip(robot: &Robot, cfg: &HandsConfig, clip: &HumanClip, mut on_frame: impl FnMut()) -> Result<HandTargets> {
    let mut bi = BimanualRetargeter::new(robot, cfg)?;
    let hands: Vec<[HandFrame; 2]> = clip.frames.iter().map(|f| f.hands).collect();
    let beta = bi.calibrate_to_subject(&hands);
    let mut out = vec![0.0; bi.ndof()];
    let idle = StepReport { held: None, iterations: 0, accepted: 0, initial_cost: 0.0, final_cost: 0.0, close: [false; 5] };
    let mut reports = vec![idle; bi.hands.len()];
    let mut acc = MetricsAccumulator::default();
    let mut targets = Vec::with_capacity(hands.len());
    let mut held = Vec::new();
    let mut iterations = 0usize;
    for (t, pair) in hands.iter().enumerate() {
        bi.step(pair, &mut out, &mut reports);
        for (i, r) in bi.hands.iter().enumerate() {
            let h = bi.human_hand_of(i);
            iterations += reports[i].iterations;
            if let Some(why) = reports[i].held {
                held.push(HeldFrame { frame: t, hand: r.side().to_string(), reason: why.to_string() });
            }
            acc.add(r.kinematics(), h == 1, &pair[h], r.output());
        }
        targets.push(out.clone());
        on_frame();
    }
    Ok(HandTargets {
        robot: robot.name.clone(),
        clip: clip.name.clone(),
        fps: clip.fps,
        joints: robot.hand_joints.iter().map(|j| j.name.clone()).collect(),
        beta,
        targets,
        held,
        metrics: acc.finish(),
        mean_iterations: iterations as f64 / (hands.len() * bi.hands.len()).max(1) as f64,
    })
}

/// The configuration for `robot`: `explicit` (`--hands-config`), else the profile's
/// `[hands] config`, else hands.toml next to its profile.
pub fn load_config(robot: &Robot, explicit: Option<&Path>) -> Result<HandsConfig> {
    Ok(HandsConfig::for_robot(robot, explicit)?)
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    let robot = Robot::load(&a.robot)?;
    if robot.hands.is_empty() {
        bail!("{}: the profile has no [hands]; nothing to retarget", a.robot.display());
    }
    let cfg = load_config(&robot, a.config.as_deref())?;
    let clip = a.source.source().load(&a.input)?;
    if clip.frames.is_empty() {
        bail!("{}: the clip has no frames", a.input.display());
    }
    if clip.flags.no_fingers_in_source {
        ctx.info(format!("[hands] note: {} has no finger joints; its hands are a neutral open hand", a.input.display()));
    }
    let pb = ctx.progress(clip.frames.len() as u64, "hands");
    let result = retarget_clip(&robot, &cfg, &clip, || pb.inc(1))?;
    pb.finish_and_clear();
    bodyhand_fileio::write_json_atomic(&a.out, &result).with_context(|| format!("writing {}", a.out.display()))?;
    let m = &result.metrics;
    let summary = json!({
        "robot": result.robot,
        "clip": result.clip,
        "frames": result.targets.len(),
        "out": a.out.display().to_string(),
        "beta": result.beta,
        "pinch_success": m.pinch_success,
        "pinch_frames": m.pinch_frames,
        "thumb_tip_err_cm": m.thumb_tip_err_cm,
        "thumb_tip_err_max_cm": m.thumb_tip_err_max_cm,
        "tip_direction_err_deg": m.tip_direction_err_deg,
        "pinch_robot_gap_cm": m.pinch_robot_gap_cm,
        "held_frames": result.held.len(),
        "mean_iterations": result.mean_iterations,
    });
    ctx.emit(&summary, || {
        let pinch = match m.pinch_success {
            Some(p) => format!("{:.1}% of {} pinch frames", 100.0 * p, m.pinch_frames),
            None => "no pinch frames".into(),
        };
        let mut s = format!(
            "{}: {} frames -> {}\n  thumb-tip distance error {:.2} cm (max {:.2}), fingertip direction error {:.1} deg, pinch success {pinch}",
            result.clip,
            result.targets.len(),
            a.out.display(),
            m.thumb_tip_err_cm,
            m.thumb_tip_err_max_cm,
            m.tip_direction_err_deg
        );
        if let Some(first) = result.held.first() {
            s += &format!(
                "\n  {} hand-frames held their previous targets (first: frame {} {} hand, {})",
                result.held.len(),
                first.frame,
                first.hand,
                first.reason
            );
        }
        s
    });
    Ok(())
}
