//! `bodyhand bench hands`: time per hand per frame of the DexPilot retargeter on one
//! core (p50 / p99 / max) and solver iterations per solve.

use crate::motion_args::MotionSourceArgs;
use crate::report::Ctx;
use anyhow::{Context, Result};
use bodyhand_hands::{HandRetargeter, PinchSequence};
use bodyhand_motion::canonical::HandFrame;
use bodyhand_robot::Robot;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    /// Retargeting configuration (default: hands.toml next to the robot profile).
    #[arg(long)]
    config: Option<PathBuf>,
    /// A clip whose hands to time; default: the seeded synthetic pinch sequence.
    #[arg(long)]
    input: Option<PathBuf>,
    #[command(flatten)]
    source: MotionSourceArgs,
    /// Pinch cycles of the synthetic sequence (each about 7 s at 50 Hz).
    #[arg(long, default_value_t = 6)]
    cycles: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Timed passes over the frames (after one warm-up pass).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    let robot = Robot::load(&a.robot)?;
    let cfg = super::hands::load_config(&robot, a.config.as_deref())?;
    let (frames, label): (Vec<[HandFrame; 2]>, String) = match &a.input {
        Some(p) => {
            let clip = a.source.source().load(p).with_context(|| format!("loading {}", p.display()))?;
            (clip.frames.iter().map(|f| f.hands).collect(), clip.name)
        }
        None => (
            PinchSequence { seed: a.seed, cycles: a.cycles.max(1), noise_m: 0.001 }.frames(),
            format!("synthetic pinch sequence (seed {}, {} cycles)", a.seed, a.cycles.max(1)),
        ),
    };
    anyhow::ensure!(!frames.is_empty(), "no frames to time");
    let mut times_us = Vec::with_capacity(frames.len() * 2 * a.repeats.max(1));
    let mut iterations = Vec::with_capacity(times_us.capacity());
    for (i, hand) in robot.hands.iter().enumerate() {
        let human = if hand.side == "left" { 0 } else { 1 };
        let mut r = HandRetargeter::new(&robot, i, &cfg)?;
        for pass in 0..=a.repeats.max(1) {
            r.reset();
            for pair in &frames {
                let t = Instant::now();
                let report = r.step(&pair[human]);
                let dt = t.elapsed().as_secs_f64() * 1e6;
                std::hint::black_box(r.output());
                if pass > 0 {
                    times_us.push(dt);
                    iterations.push(report.iterations as f64);
                }
            }
        }
    }
    times_us.sort_by(f64::total_cmp);
    let pct = |p: f64| times_us[((times_us.len() - 1) as f64 * p).round() as usize];
    let mean_it = iterations.iter().sum::<f64>() / iterations.len() as f64;
    let max_it = iterations.iter().cloned().fold(0.0, f64::max);
    let v = json!({
        "robot": robot.name,
        "input": label,
        "hand_solves": times_us.len(),
        "p50_us": pct(0.5),
        "p99_us": pct(0.99),
        "max_us": times_us[times_us.len() - 1],
        "mean_us": times_us.iter().sum::<f64>() / times_us.len() as f64,
        "mean_iterations": mean_it,
        "max_iterations": max_it,
        "threads": 1,
    });
    ctx.emit(&v, || {
        format!(
            "{} hands on {label}: {} solves, one core: p50 {:.1} us, p99 {:.1} us, max {:.1} us per hand per frame; {:.1} iterations per solve (max {max_it})",
            robot.name,
            times_us.len(),
            pct(0.5),
            pct(0.99),
            times_us[times_us.len() - 1],
            mean_it
        )
    });
    Ok(())
}
