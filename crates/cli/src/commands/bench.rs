//! `bodyhand bench <stage>`: the benchmark behind each performance claim.

use crate::report::Ctx;
use anyhow::Result;
use bodyhand_robot::{step_timing, Robot};
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// BVH parse + canonical conversion frames/s (default: 10 min at 120 Hz, 77 joints).
    Bvh(super::bench_bvh::Args),
    /// Body-IK frames/s per core on a corpus, and output jitter vs the source's.
    Retarget(super::bench_retarget::Args),
    /// DexPilot hand retargeting: time per hand per frame (p50/p99) and iterations, one core.
    Hands(super::bench_hands::Args),
    /// PPO over several seeds: env steps/s, update ms per iteration, seeds reaching the
    /// config's success return within its step budget.
    Ppo(super::bench_ppo::Args),
    /// Corpus curation (all stages and selection): clips/s and frames/s per core.
    Curate(super::bench_curate::Args),
    /// Vectorized plant control steps/s on all cores next to raw mj_step throughput (same run).
    Sim(super::bench_sim::Args),
    /// Live teleop loop: per-tick latency (receive -> command out, p50/p99/max) and
    /// deadline misses, a synthesized clip replayed over localhost UDP.
    Teleop(super::bench_teleop::Args),
    /// Raw mj_step throughput of a robot model on one core.
    Step {
        #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
        robot: PathBuf,
        #[arg(long, default_value_t = 20000)]
        steps: usize,
    },
}

pub fn run(ctx: &Ctx, args: Args) -> Result<()> {
    match args.cmd {
        Cmd::Bvh(a) => super::bench_bvh::run(ctx, a),
        Cmd::Retarget(a) => super::bench_retarget::run(ctx, a),
        Cmd::Hands(a) => super::bench_hands::run(ctx, a),
        Cmd::Ppo(a) => super::bench_ppo::run(ctx, a),
        Cmd::Curate(a) => super::bench_curate::run(ctx, a),
        Cmd::Sim(a) => super::bench_sim::run(ctx, a),
        Cmd::Teleop(a) => super::bench_teleop::run(ctx, a),
        Cmd::Step { robot, steps } => {
            let r = Robot::load(&robot)?;
            let s = step_timing(&r, steps.max(1));
            let v = json!({"robot": r.name, "steps": steps, "us_per_step": s * 1e6, "steps_per_s": 1.0 / s});
            ctx.emit(&v, || format!("{}: {:.2} us per mj_step ({:.0} steps/s, one core)", r.name, s * 1e6, 1.0 / s));
            Ok(())
        }
    }
}
