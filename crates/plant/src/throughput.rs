//! Plant throughput against the physical limit, measured in the same run (`bench sim`).
//!
//! Raw: each worker steps its own copy of the model with bare `mj_step` from the
//! references' start postures (actuators holding them). Plant: the vectorized
//! environments, full control steps (merge through a live layout with random residual
//! heads, PD targets, harness, 4 substeps, kinematics, metrics, reward, terminations,
//! actor and critic observations). The ratio is plant steps/s over raw steps/s divided
//! by the substeps: 1.0 would mean everything but physics is free.

use crate::env::{PlantModel, RESIDUAL_DIM};
use crate::reference::PlantReference;
use crate::sim::Sim;
use crate::vec_env::PlantVecEnv;
use bodyhand_learn::{Env, StepBuffers};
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

/// Raw `mj_step` calls per second on all cores for about `seconds`.
pub fn raw_mj_step_rate(model: &PlantModel, references: &[Arc<PlantReference>], workers: usize, seconds: f64) -> (usize, f64) {
    let start = Instant::now();
    let counts: Vec<usize> = (0..workers)
        .into_par_iter()
        .map(|w| {
            let mut sim = Sim::new(&model.robot);
            let r = &references[w % references.len()];
            sim.qpos_mut().copy_from_slice(&r.q_ref[0]);
            for j in model.robot.body_joints.iter().chain(&model.robot.hand_joints) {
                let q = sim.qpos()[j.qpos_adr];
                sim.ctrl_mut()[j.actuator_id] = q;
            }
            sim.forward();
            let t0 = Instant::now();
            let mut n = 0;
            while t0.elapsed().as_secs_f64() < seconds {
                for _ in 0..50 {
                    sim.step();
                }
                n += 50;
            }
            n
        })
        .collect();
    let wall = start.elapsed().as_secs_f64();
    let n: usize = counts.iter().sum();
    (n, n as f64 / wall)
}

/// Control steps per second of the vectorized plant for about `seconds`.
pub fn plant_step_rate(model: Arc<PlantModel>, references: Vec<Arc<PlantReference>>, num_envs: usize, seconds: f64, seed: u64) -> (usize, f64) {
    let mut env = PlantVecEnv::new(model, references, num_envs, Default::default());
    let mut buf = StepBuffers::new(env.spec());
    env.reset(seed, false, &mut buf);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let actions: Vec<f32> = (0..num_envs * RESIDUAL_DIM).map(|_| rng.gen_range(-0.5..0.5)).collect();
    // Warm-up outside the timed window (first-touch page faults, thread pool start).
    env.step(&actions, &mut buf);
    let t0 = Instant::now();
    let mut steps = 0;
    while t0.elapsed().as_secs_f64() < seconds {
        env.step(&actions, &mut buf);
        steps += num_envs;
    }
    (steps, steps as f64 / t0.elapsed().as_secs_f64())
}

pub fn measure(model: Arc<PlantModel>, references: Vec<Arc<PlantReference>>, num_envs: usize, seconds: f64, seed: u64) -> SimThroughput {
    let threads = rayon::current_num_threads();
    let substeps = model.cfg.substeps;
    let (raw_mj_steps, raw_steps_per_s) = raw_mj_step_rate(&model, &references, threads, seconds);
    let (plant_steps, plant_steps_per_s) = plant_step_rate(model, references, num_envs, seconds, seed);
    let physical = raw_steps_per_s / substeps as f64;
    SimThroughput {
        threads,
        num_envs,
        substeps,
        plant_steps,
        plant_steps_per_s,
        raw_mj_steps,
        raw_steps_per_s,
        physical_limit_steps_per_s: physical,
        ratio: plant_steps_per_s / physical,
    }
}
