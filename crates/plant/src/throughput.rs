//! Plant throughput against the physical limit, measured in the same run (`bench sim`).
//!
//! Both are measured on the same environments (each with its own randomized model and
//! harness damping) and the same motion states. Plant: full control steps of the
//! vectorized environments (merge through a live layout with random residual heads, PD
//! targets, harness, 4 substeps, kinematics, metrics, reward, terminations, actor and
//! critic observations). Raw: the physics states those control steps went through are
//! recorded, then bare `mj_step` calls are timed from them on all cores. The ratio is
//! plant steps/s over raw steps/s divided by the substeps: 1.0 would mean everything
//! but physics is free.

use crate::env::PlantModel;
use crate::reference::PlantReference;
use crate::sim::SimState;
use crate::vec_env::PlantVecEnv;
use bodyhand_policy::{Env, StepBuffers};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, Clone, Serialize)]
pub struct SimThroughput {
    pub threads: usize,
    pub num_envs: usize,
    pub substeps: usize,
    pub plant_steps: usize,
    pub plant_steps_per_s: f64,
    pub raw_mj_steps: usize,
    pub raw_steps_per_s: f64,
    /// Control steps per second the physics alone would allow (raw / substeps).
    pub physical_limit_steps_per_s: f64,
    pub ratio: f64,
}

/// Control steps of the vectorized plant for about `seconds`: (steps, wall seconds).
fn plant_rounds(env: &mut PlantVecEnv, buf: &mut StepBuffers, actions: &[f32], seconds: f64) -> (usize, f64) {
    let num_envs = env.spec().num_envs;
    let t0 = Instant::now();
    let mut steps = 0;
    while t0.elapsed().as_secs_f64() < seconds {
        env.step(actions, buf);
        steps += num_envs;
    }
    (steps, t0.elapsed().as_secs_f64())
}

/// Bare `mj_step` calls for about `seconds`, in the plant's own pattern: every
/// environment, in parallel, takes `substeps` steps from its next recorded state, then
/// the next round starts. (calls, wall seconds).
fn raw_rounds(env: &mut PlantVecEnv, states: &[Vec<SimState>], substeps: usize, seconds: f64) -> (usize, f64) {
    let mut envs = env.envs_mut();
    let t0 = Instant::now();
    let mut calls = 0;
    let mut k = 0;
    while t0.elapsed().as_secs_f64() < seconds {
        envs.par_iter_mut().zip(states.par_iter()).for_each(|(e, st)| {
            e.sim.restore(&st[k % st.len()]);
            for _ in 0..substeps {
                e.sim.step();
            }
        });
        calls += substeps * envs.len();
        k += 1;
    }
    (calls, t0.elapsed().as_secs_f64())
}

/// Plant and raw throughput on the same environments, states, threads and stepping
/// pattern, measured in alternating slices so background load hits both alike.
pub fn measure(model: Arc<PlantModel>, references: Vec<Arc<PlantReference>>, num_envs: usize, seconds: f64, seed: u64) -> SimThroughput {
    let threads = rayon::current_num_threads();
    let substeps = model.cfg.substeps;
    let residual_dim = model.residual_dim();
    let mut env = PlantVecEnv::new(model, references, num_envs, Default::default());
    let mut buf = StepBuffers::new(env.spec());
    env.reset(seed, false, &mut buf);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let actions: Vec<f32> = (0..num_envs * residual_dim).map(|_| rng.gen_range(-0.5..0.5)).collect();
    // Warm-up and the physics states the raw measurement restarts from.
    let mut states: Vec<Vec<SimState>> = vec![Vec::new(); num_envs];
    for _ in 0..64 {
        env.step(&actions, &mut buf);
        for (i, e) in env.envs().enumerate() {
            states[i].push(e.sim.snapshot());
        }
    }
    let slices = 6;
    let (mut ps, mut pt, mut rs, mut rt) = (0, 0.0, 0, 0.0);
    for _ in 0..slices {
        let (s, t) = plant_rounds(&mut env, &mut buf, &actions, seconds / slices as f64);
        ps += s;
        pt += t;
        let (s, t) = raw_rounds(&mut env, &states, substeps, seconds / slices as f64);
        rs += s;
        rt += t;
    }
    let plant_steps_per_s = ps as f64 / pt;
    let raw_steps_per_s = rs as f64 / rt;
    let physical = raw_steps_per_s / substeps as f64;
    SimThroughput {
        threads,
        num_envs,
        substeps,
        plant_steps: ps,
        plant_steps_per_s,
        raw_mj_steps: rs,
        raw_steps_per_s,
        physical_limit_steps_per_s: physical,
        ratio: plant_steps_per_s / physical,
    }
}

/// Where one `mj_step` of the plant spends its time: MuJoCo's stage timers over every
/// physics step of `num_envs` environments driven like [`measure`]'s for about
/// `seconds`, as means per `mj_step` (µs), with the mean solver iterations, contacts and
/// constraint rows per control step.
pub fn profile(
    model: Arc<PlantModel>,
    references: Vec<Arc<PlantReference>>,
    num_envs: usize,
    seconds: f64,
    seed: u64,
) -> crate::sim::StageTimes {
    crate::sim::enable_stage_timers();
    let residual_dim = model.residual_dim();
    let substeps = model.cfg.substeps;
    let mut env = PlantVecEnv::new(model, references, num_envs, Default::default());
    let mut buf = StepBuffers::new(env.spec());
    env.reset(seed, false, &mut buf);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let actions: Vec<f32> = (0..num_envs * residual_dim).map(|_| rng.gen_range(-0.5..0.5)).collect();
    for _ in 0..16 {
        env.step(&actions, &mut buf);
    }
    for e in env.envs_mut() {
        e.sim.reset_stage_times();
    }
    let (mut iters, mut contacts, mut rows, mut samples) = (0.0, 0.0, 0.0, 0.0);
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < seconds {
        env.step(&actions, &mut buf);
        for e in env.envs() {
            let s = e.sim.stage_times();
            iters += s.solver_iterations;
            contacts += s.contacts;
            rows += s.constraint_rows;
            samples += 1.0;
        }
    }
    let mut total = crate::sim::StageTimes::default();
    for e in env.envs() {
        let s = e.sim.stage_times();
        total.steps += s.steps;
        total.step_us += s.step_us;
        total.position_us += s.position_us;
        total.kinematics_us += s.kinematics_us;
        total.inertia_us += s.inertia_us;
        total.collision_us += s.collision_us;
        total.broadphase_us += s.broadphase_us;
        total.narrowphase_us += s.narrowphase_us;
        total.make_constraints_us += s.make_constraints_us;
        total.project_us += s.project_us;
        total.velocity_us += s.velocity_us;
        total.actuation_us += s.actuation_us;
        total.constraint_solver_us += s.constraint_solver_us;
        total.advance_us += s.advance_us;
    }
    // Per physics step: control steps × substeps (the plant steps with mj_step2 then
    // mj_step1, each of which MuJoCo times as a "step").
    let n = (samples * substeps as f64).max(1.0);
    let per = |x: f64| x / n;
    crate::sim::StageTimes {
        steps: total.steps,
        step_us: per(total.step_us),
        position_us: per(total.position_us),
        kinematics_us: per(total.kinematics_us),
        inertia_us: per(total.inertia_us),
        collision_us: per(total.collision_us),
        broadphase_us: per(total.broadphase_us),
        narrowphase_us: per(total.narrowphase_us),
        make_constraints_us: per(total.make_constraints_us),
        project_us: per(total.project_us),
        velocity_us: per(total.velocity_us),
        actuation_us: per(total.actuation_us),
        constraint_solver_us: per(total.constraint_solver_us),
        advance_us: per(total.advance_us),
        solver_iterations: iters / samples.max(1.0),
        contacts: contacts / samples.max(1.0),
        constraint_rows: rows / samples.max(1.0),
    }
}
