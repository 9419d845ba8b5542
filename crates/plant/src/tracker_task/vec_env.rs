//! N tracker-training environments stepped together on all cores (bodyhand-learn's
//! `Env`), with the harness curriculum and the adaptive start sampler updated once per
//! rollout, and the whole state saved so a resumed run continues exactly.

use crate::env::PlantModel;
use crate::reference::PlantReference;
use crate::rng_state::RngState;
use crate::tracker_task::curriculum::{HarnessCurriculum, StartSampler};
use crate::tracker_task::env::{TrackerEnv, TrackerEnvState};
use crate::tracker_task::reward::TrackingTerms;
use crate::tracker_task::TrackerTaskConfig;
use bodyhand_policy::{Env, EnvSpec, StepBuffers};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

struct Slot {
    env: TrackerEnv,
    rng: ChaCha8Rng,
    term_sums: [f64; 9],
    steps: u64,
    /// Episodes that ended since the last rollout: (clip, start frame, end frame, failed).
    ended: Vec<(usize, usize, usize, bool)>,
    /// Of `steps` and of the failures in `ended`: those at harness strength 0.
    unsupported: Unsupported,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
struct Unsupported {
    steps: u64,
    failed: u64,
}

pub struct TrackerVecEnv {
    spec: EnvSpec,
    references: Vec<Arc<PlantReference>>,
    slots: Vec<Slot>,
    curriculum: HarnessCurriculum,
    pub harness_max: f64,
    sampler: StartSampler,
    randomization_scale: f64,
    episodes: u64,
    last_failure_rate: Option<f64>,
}

#[derive(Serialize, Deserialize)]
struct SlotState {
    env: TrackerEnvState,
    rng: RngState,
    term_sums: [f64; 9],
    steps: u64,
    /// Always empty in a checkpoint (emptied every iteration before the save), so
    /// checkpoints from when it had no end frame read the same.
    ended: Vec<(usize, usize, usize, bool)>,
    /// Absent from checkpoints written before it was counted.
    #[serde(default)]
    unsupported: Unsupported,
}

#[derive(Serialize, Deserialize)]
struct VecState {
    harness_max: f64,
    sampler: StartSampler,
    episodes: u64,
    slots: Vec<SlotState>,
}

impl TrackerVecEnv {
    pub fn new(model: Arc<PlantModel>, references: Vec<Arc<PlantReference>>, num_envs: usize, cfg: &TrackerTaskConfig) -> TrackerVecEnv {
        assert!(!references.is_empty(), "TrackerVecEnv needs at least one reference");
        let probe = TrackerEnv::new(model.clone(), references[0].clone(), cfg);
        let interface = probe.interface.clone();
        let obs_layout = bodyhand_policy::env::layout(&interface.segments());
        let mut critic_parts = interface.segments();
        critic_parts.extend([
            ("root_height", 1),
            ("root_lin_vel_h", 3),
            ("root_ang_vel_b", 3),
            ("harness_strength", 1),
            ("reference_root_height", 1),
            ("key_sites_h", 15),
            ("reference_key_sites_h", 15),
        ]);
        let critic_layout = bodyhand_policy::env::layout(&critic_parts);
        let robot = &model.robot;
        let spec = EnvSpec {
            task: super::TASK.into(),
            num_envs,
            obs_dim: interface.dim(),
            critic_obs_dim: interface.dim() + TrackerEnv::CRITIC_EXTRA,
            action_dim: interface.joints.len(),
            obs_layout,
            critic_obs_layout: critic_layout,
            action_names: interface.joints.iter().map(|j| robot.body_joints[j.body].name.clone()).collect(),
            action_scale: interface.joints.iter().map(|j| j.scale).collect(),
            // The action is around the reference posture (q* = q_ref + s ⊙ a); the default
            // pose is recorded for tools that expect one.
            default_action: interface.joints.iter().map(|j| j.default).collect(),
            dt: crate::reward::CONTROL_DT,
            max_episode_steps: model.cfg.max_episode_steps,
        };
        let frames: Vec<usize> = references.iter().map(|r| r.frames()).collect();
        let sampler = StartSampler::new(cfg.start_sampling, &frames, 1.0 / crate::reward::CONTROL_DT);
        let mut slots = Vec::with_capacity(num_envs);
        slots.push(Slot {
            env: probe,
            rng: ChaCha8Rng::seed_from_u64(0),
            term_sums: [0.0; 9],
            steps: 0,
            ended: Vec::new(),
            unsupported: Unsupported::default(),
        });
        while slots.len() < num_envs {
            slots.push(Slot {
                env: TrackerEnv::new(model.clone(), references[0].clone(), cfg),
                rng: ChaCha8Rng::seed_from_u64(0),
                term_sums: [0.0; 9],
                steps: 0,
                ended: Vec::new(),
                unsupported: Unsupported::default(),
            });
        }
        TrackerVecEnv {
            spec,
            references,
            slots,
            curriculum: cfg.harness,
            harness_max: cfg.harness.initial_max,
            sampler,
            randomization_scale: cfg.randomization_scale,
            episodes: 0,
            last_failure_rate: None,
        }
    }

    pub fn envs(&self) -> impl Iterator<Item = &TrackerEnv> {
        self.slots.iter().map(|s| &s.env)
    }

    /// Bare `mj_step` calls per second from the environments' current physics states,
    /// on all cores, in the plant's pattern (every environment takes its substeps, then
    /// the next round), for about `seconds`. It steps copies: training is unaffected.
    pub fn raw_mj_steps_per_s(&self, seconds: f64) -> f64 {
        let model = &self.slots[0].env.plant.model;
        let substeps = model.cfg.substeps;
        let states: Vec<crate::sim::SimState> = self.slots.iter().map(|s| s.env.plant.sim.snapshot()).collect();
        let mut sims: Vec<crate::sim::Sim> = states.iter().map(|_| crate::sim::Sim::new(&model.robot)).collect();
        let t0 = std::time::Instant::now();
        let mut calls = 0usize;
        while t0.elapsed().as_secs_f64() < seconds {
            sims.par_iter_mut().zip(&states).for_each(|(sim, st)| {
                sim.restore(st);
                for _ in 0..substeps {
                    sim.step();
                }
            });
            calls += substeps * sims.len();
        }
        calls as f64 / t0.elapsed().as_secs_f64()
    }

    pub fn harness_curriculum(&self) -> HarnessCurriculum {
        self.curriculum
    }
}

struct Shared<'a> {
    refs: &'a [Arc<PlantReference>],
    sampler: &'a StartSampler,
    curriculum: HarnessCurriculum,
    harness_max: f64,
    randomization_scale: f64,
}

fn reset_slot(slot: &mut Slot, s: &Shared) {
    let (clip, frame) = slot.env_sample(s.sampler);
    let harness = s.curriculum.draw(s.harness_max, slot.rng.gen(), slot.rng.gen());
    let seed = slot.rng.gen();
    slot.env.reset(clip, s.refs[clip].clone(), frame, seed, s.randomization_scale, harness);
}

impl Slot {
    fn env_sample(&mut self, sampler: &StartSampler) -> (usize, usize) {
        sampler.sample(self.rng.gen(), self.rng.gen(), self.rng.gen())
    }
}

impl Env for TrackerVecEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64, random_episode_start: bool, out: &mut StepBuffers) {
        let (od, cd) = (self.spec.obs_dim, self.spec.critic_obs_dim);
        let shared = Shared {
            refs: &self.references,
            sampler: &self.sampler,
            curriculum: self.curriculum,
            harness_max: self.harness_max,
            randomization_scale: self.randomization_scale,
        };
        self.slots.par_iter_mut().zip(out.obs.par_chunks_mut(od)).zip(out.critic_obs.par_chunks_mut(cd)).enumerate().for_each(
            |(i, ((slot, obs), cobs))| {
                slot.rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ i as u64);
                reset_slot(slot, &shared);
                if random_episode_start {
                    slot.env.plant.steps = slot.rng.gen_range(0..slot.env.plant.model.cfg.max_episode_steps / 2);
                }
                slot.env.write_actor_obs(obs);
                slot.env.write_critic_obs(cobs);
            },
        );
        out.rewards.fill(0.0);
        out.dones.fill(false);
        out.timeouts.fill(false);
    }

    fn step(&mut self, actions: &[f32], out: &mut StepBuffers) {
        let (od, cd, ad) = (self.spec.obs_dim, self.spec.critic_obs_dim, self.spec.action_dim);
        let shared = Shared {
            refs: &self.references,
            sampler: &self.sampler,
            curriculum: self.curriculum,
            harness_max: self.harness_max,
            randomization_scale: self.randomization_scale,
        };
        let finished: usize = self
            .slots
            .par_iter_mut()
            .zip(actions.par_chunks(ad))
            .zip(out.obs.par_chunks_mut(od))
            .zip(out.critic_obs.par_chunks_mut(cd))
            .zip(out.rewards.par_iter_mut())
            .zip(out.dones.par_iter_mut().zip(out.timeouts.par_iter_mut()))
            .map(|(((((slot, a), obs), cobs), rew), (done, timeout))| {
                let (r, failed, truncated) = slot.env.step(a);
                for (s, t) in slot.term_sums.iter_mut().zip(slot.env.terms.values()) {
                    *s += t;
                }
                slot.steps += 1;
                if slot.env.plant.harness_strength() == 0.0 {
                    slot.unsupported.steps += 1;
                    slot.unsupported.failed += failed as u64;
                }
                *rew = r as f32;
                *done = failed || truncated;
                *timeout = truncated;
                if *done {
                    slot.ended.push((slot.env.clip, slot.env.episode.frame, slot.env.plant.t, failed));
                    reset_slot(slot, &shared);
                }
                slot.env.write_actor_obs(obs);
                slot.env.write_critic_obs(cobs);
                *done as usize
            })
            .sum();
        self.episodes += finished as u64;
    }

    fn iteration_info(&mut self) -> Vec<(String, f64)> {
        let mut sums = [0.0; 9];
        let (mut steps, mut ended, mut failed) = (0u64, 0u64, 0u64);
        let mut harness_sum = 0.0;
        let mut unsupported = Unsupported::default();
        for s in &mut self.slots {
            for (a, b) in sums.iter_mut().zip(&s.term_sums) {
                *a += b;
            }
            steps += s.steps;
            for &(clip, start, end, f) in &s.ended {
                self.sampler.record(clip, start, end, f);
                ended += 1;
                failed += f as u64;
            }
            harness_sum += s.env.plant.harness_strength();
            unsupported.steps += s.unsupported.steps;
            unsupported.failed += s.unsupported.failed;
            s.term_sums = [0.0; 9];
            s.steps = 0;
            s.ended.clear();
            s.unsupported = Unsupported::default();
        }
        self.sampler.refresh();
        let rate = (ended > 0).then(|| failed as f64 / ended as f64);
        let per_min = |failed: u64, steps: u64| (steps > 0).then(|| failed as f64 / (steps as f64 * crate::reward::CONTROL_DT / 60.0));
        let falls_per_min = per_min(failed, steps);
        let falls_unsupported = per_min(unsupported.failed, unsupported.steps);
        let falls_supported = per_min(failed - unsupported.failed, steps - unsupported.steps);
        let used_max = self.harness_max;
        self.harness_max = self.curriculum.next_max(self.harness_max, self.curriculum.signal_of(falls_per_min, falls_supported));
        self.last_failure_rate = rate;
        let mut out: Vec<(String, f64)> =
            TrackingTerms::NAMES.iter().zip(sums).map(|(n, v)| (format!("reward_{n}"), v / steps.max(1) as f64)).collect();
        out.push(("reward_total".into(), sums.iter().sum::<f64>() / steps.max(1) as f64));
        out.push(("termination_rate".into(), rate.unwrap_or(0.0)));
        out.push(("falls_per_min".into(), falls_per_min.unwrap_or(0.0)));
        out.push(("falls_per_min_unsupported".into(), falls_unsupported.unwrap_or(0.0)));
        out.push(("falls_per_min_supported".into(), falls_supported.unwrap_or(0.0)));
        out.push(("harness_max".into(), self.curriculum.applied_max(used_max)));
        out.push(("harness_mean".into(), harness_sum / self.slots.len() as f64));
        out.push(("start_failure_mean".into(), self.sampler.mean_failure()));
        out
    }

    fn plot_groups(&self) -> Vec<(String, Vec<String>)> {
        let keys = |k: &[&str]| k.iter().map(|s| s.to_string()).collect();
        vec![
            ("harness curriculum (strength)".into(), keys(&["harness_max", "harness_mean", "termination_rate"])),
            ("falls per simulated minute".into(), keys(&["falls_per_min", "falls_per_min_unsupported", "falls_per_min_supported"])),
        ]
    }

    fn save_state(&self) -> Vec<u8> {
        let st = VecState {
            harness_max: self.harness_max,
            sampler: self.sampler.clone(),
            episodes: self.episodes,
            slots: self
                .slots
                .iter()
                .map(|s| SlotState {
                    env: s.env.save(),
                    rng: RngState::of(&s.rng),
                    term_sums: s.term_sums,
                    steps: s.steps,
                    ended: s.ended.clone(),
                    unsupported: s.unsupported,
                })
                .collect(),
        };
        serde_json::to_vec(&st).unwrap_or_default()
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), bodyhand_policy::env::StateError> {
        let st: VecState = serde_json::from_slice(bytes)?;
        let refs = &self.references;
        crate::vec_env::restore_slots(&mut self.slots, &st.slots, |slot, s| {
            let r = refs
                .get(s.env.clip)
                .ok_or_else(|| bodyhand_policy::env::StateError::Mismatch(format!("saved clip {} is not in the corpus", s.env.clip)))?;
            slot.env.restore(&s.env, r.clone())?;
            slot.rng = s.rng.to_rng()?;
            slot.term_sums = s.term_sums;
            slot.steps = s.steps;
            slot.ended = s.ended.clone();
            slot.unsupported = s.unsupported;
            Ok(())
        })?;
        self.harness_max = st.harness_max;
        self.sampler = st.sampler;
        self.episodes = st.episodes;
        Ok(())
    }

    fn onnx_metadata(&self) -> Vec<(String, String)> {
        let env = &self.slots[0].env;
        let mut m = env.interface.metadata(&env.plant.model.robot);
        m.push(("robot".into(), env.plant.model.robot.name.clone()));
        m.push(("final_harness_max".into(), format!("{}", self.curriculum.applied_max(self.harness_max))));
        m
    }
}
