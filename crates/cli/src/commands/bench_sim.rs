//! `bodyhand bench sim`: control steps/s of the vectorized plant on all cores next to raw
//! `mj_step` throughput of the same model on the same cores, in the same run.

use crate::report::Ctx;
use anyhow::{bail, Result};
use bodyhand_plant::suite::{load_references, SuiteManifest};
use bodyhand_plant::{load_setup, PlantReference};
use std::path::PathBuf;
use std::sync::Arc;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    /// Suite (or wrapped corpus) whose motions drive the plant; default: synthesize 5.
    #[arg(long)]
    suite: Option<PathBuf>,
    /// Environments stepped together (default: 8 per core).
    #[arg(long)]
    envs: Option<usize>,
    /// Seconds per measurement.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also time MuJoCo's pipeline stages (µs per mj_step) with its stage timers.
    #[arg(long)]
    profile: bool,
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    if !(a.seconds > 0.0) {
        bail!("--seconds must be positive");
    }
    let setup = load_setup(&a.robot, None, None)?;
    let refs: Vec<PlantReference> = match &a.suite {
        Some(dir) => load_references(&setup.model, setup.hands_cfg.as_ref(), &setup.gate_cfg, dir, &SuiteManifest::load(dir)?)?,
        None => {
            let tmp = tempfile::tempdir()?;
            ctx.info("bench sim: building a 5-motion suite (one per regime)");
            let spec = bodyhand_pipeline::SuiteSpec {
                per_regime: 1,
                seed: a.seed ^ 0xBE7C,
                seconds: 12.0,
                spare: 2.0,
                regimes: &[],
                mirror: false,
            };
            let m =
                super::suite::build_suite(ctx, &a.robot, std::path::Path::new("assets/calibration/ao29_pairs.json"), tmp.path(), &spec)?;
            load_references(&setup.model, setup.hands_cfg.as_ref(), &setup.gate_cfg, tmp.path(), &m)?
        }
    };
    let refs: Vec<_> = refs.into_iter().map(Arc::new).collect();
    let threads = rayon::current_num_threads();
    let envs = a.envs.unwrap_or(8 * threads);
    ctx.info(format!("bench sim: {envs} environments on {threads} threads, {:.1} s per measurement", a.seconds));
    let t = bodyhand_plant::throughput::measure(setup.model.clone(), refs.clone(), envs, a.seconds, a.seed);
    let stages = a.profile.then(|| bodyhand_plant::throughput::profile(setup.model.clone(), refs, envs, a.seconds, a.seed));
    let mut v = serde_json::to_value(&t)?;
    if let Some(p) = &stages {
        v["stages_per_mj_step"] = serde_json::to_value(p)?;
    }
    ctx.emit(&v, || {
        let mut s = format!(
            "raw mj_step {:.0}/s on {} threads -> physical limit {:.0} control steps/s ({} substeps); plant {:.0} control steps/s = {:.1}% of the limit",
            t.raw_steps_per_s,
            t.threads,
            t.physical_limit_steps_per_s,
            t.substeps,
            t.plant_steps_per_s,
            100.0 * t.ratio
        );
        if let Some(p) = &stages {
            s += &format!(
                "\nper mj_step (µs): kinematics {:.1}, inertia {:.1}, collision {:.1} (broad {:.1}, narrow {:.1}), make constraints {:.1}, project {:.1}, velocity {:.1}, actuation {:.1}, constraint solver {:.1}, advance {:.1}; solver iterations {:.2}, contacts {:.1}, constraint rows {:.1}",
                p.kinematics_us, p.inertia_us, p.collision_us, p.broadphase_us, p.narrowphase_us, p.make_constraints_us, p.project_us, p.velocity_us, p.actuation_us, p.constraint_solver_us, p.advance_us, p.solver_iterations, p.contacts, p.constraint_rows
            );
        }
        s
    });
    Ok(())
}
