//! N plant environments stepped together on all cores (the training interface of
//! bodyhand-learn). Each environment samples a reference clip and a start frame when it
//! resets; an episode ends at a termination, the end of its clip or the step limit (the
//! last two are timeouts the runner bootstraps through).

use crate::env::{EpisodeStart, GateOverrides, PlantEnv, PlantEnvState, PlantModel};
use crate::observation::{actor_layout, critic_layout, dim};
use crate::reference::PlantReference;
use crate::rng_state::RngState;
use bodyhand_policy::env::StateError;
use bodyhand_policy::{Env, EnvSpec, StepBuffers};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The training curriculum (design.md §11.7): each knob moves linearly from its first to its
/// second value over training; the reference mixture and objectives stay fixed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Curriculum {
    /// Probability of starting at a clip's first frame rather than a random frame.
    pub first_frame_prob: [f64; 2],
    /// Probability of starting from the robot's default posture.
    pub default_pose_prob: [f64; 2],
    /// Factor on the domain-randomization ranges.
    pub randomization_scale: [f64; 2],
    /// Factor on every cost weight (motion, collision, residual regularization).
    pub regularization_scale: [f64; 2],
}

impl Default for Curriculum {
    fn default() -> Self {
        Curriculum {
            first_frame_prob: [0.1, 0.1],
            default_pose_prob: [0.0, 0.2],
            randomization_scale: [0.3, 1.0],
            regularization_scale: [0.3, 1.0],
        }
    }
}

/// The curriculum's knobs at one point of training.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResetSchedule {
    pub first_frame_prob: f64,
    pub default_pose_prob: f64,
    pub randomization_scale: f64,
    pub cost_scale: f64,
}

impl Curriculum {
    pub fn at(&self, progress: f64) -> ResetSchedule {
        let p = progress.clamp(0.0, 1.0);
        let l = |v: [f64; 2]| v[0] + (v[1] - v[0]) * p;
        ResetSchedule {
            first_frame_prob: l(self.first_frame_prob),
            default_pose_prob: l(self.default_pose_prob),
            randomization_scale: l(self.randomization_scale),
            cost_scale: l(self.regularization_scale),
        }
    }
}

struct Slot {
    env: PlantEnv,
    rng: ChaCha8Rng,
    /// The reference the episode runs on and how it started (for checkpoints).
    reference: usize,
    start: EpisodeStart,
    episode_return: f64,
    /// Sums since the last `iteration_info`: reward terms, steps, episodes, terminations.
    term_sums: [f64; crate::reward::RewardTerms::COUNT],
    steps: u64,
    ended: u64,
    failed: u64,
}

#[derive(Serialize, Deserialize)]
struct SlotState {
    env: PlantEnvState,
    reference: usize,
    rng: RngState,
    episode_return: f64,
    term_sums: Vec<f64>,
    steps: u64,
    ended: u64,
    failed: u64,
}

#[derive(Serialize, Deserialize)]
struct VecState {
    seed: u64,
    episodes: u64,
    slots: Vec<SlotState>,
}

pub struct PlantVecEnv {
    spec: EnvSpec,
    model: Arc<PlantModel>,
    references: Vec<Arc<PlantReference>>,
    /// Sampling weight of each reference (frames, so every control frame is equally likely).
    cumulative: Vec<f64>,
    slots: Vec<Slot>,
    pub curriculum: Curriculum,
    pub schedule: ResetSchedule,
    pub overrides: GateOverrides,
    seed: u64,
    episodes: u64,
}

impl PlantVecEnv {
    pub fn new(model: Arc<PlantModel>, references: Vec<Arc<PlantReference>>, num_envs: usize, overrides: GateOverrides) -> PlantVecEnv {
        assert!(!references.is_empty(), "PlantVecEnv needs at least one reference");
        let (nb, nh) = (model.body_dof(), model.hand_dof());
        let actor = actor_layout(nb, nh);
        let critic = critic_layout(nb, nh, &model.sites.fingers);
        let robot = &model.robot;
        let mut action_names: Vec<String> = robot.body_joints.iter().map(|j| format!("residual/{}", j.name)).collect();
        action_names.extend(robot.hand_joints.iter().map(|j| format!("residual/{}", j.name)));
        let spec = EnvSpec {
            task: "residual".into(),
            num_envs,
            obs_dim: dim(&actor),
            critic_obs_dim: dim(&critic),
            action_dim: nb + nh,
            obs_layout: actor,
            critic_obs_layout: critic,
            action_names,
            // The residual heads are raw pre-tanh values; bounds and gates apply in the merge.
            action_scale: vec![1.0; nb + nh],
            default_action: vec![0.0; nb + nh],
            dt: crate::reward::CONTROL_DT,
            max_episode_steps: model.cfg.max_episode_steps,
        };
        let mut total = 0.0;
        let cumulative = references
            .iter()
            .map(|r| {
                total += (r.frames() - 2) as f64;
                total
            })
            .collect();
        let slots = (0..num_envs)
            .map(|_| Slot {
                env: PlantEnv::new(model.clone(), references[0].clone()),
                rng: ChaCha8Rng::seed_from_u64(0),
                reference: 0,
                start: EpisodeStart { frame: 0, seed: 0, randomization_scale: 0.0, default_pose: false },
                episode_return: 0.0,
                term_sums: [0.0; crate::reward::RewardTerms::COUNT],
                steps: 0,
                ended: 0,
                failed: 0,
            })
            .collect();
        let curriculum = Curriculum::default();
        PlantVecEnv {
            spec,
            model,
            references,
            cumulative,
            slots,
            schedule: curriculum.at(0.0),
            curriculum,
            overrides,
            seed: 0,
            episodes: 0,
        }
    }

    pub fn model(&self) -> &Arc<PlantModel> {
        &self.model
    }

    pub fn envs(&self) -> impl Iterator<Item = &PlantEnv> {
        self.slots.iter().map(|s| &s.env)
    }

    pub fn envs_mut(&mut self) -> Vec<&mut PlantEnv> {
        self.slots.iter_mut().map(|s| &mut s.env).collect()
    }

    pub fn episodes(&self) -> u64 {
        self.episodes
    }
}

fn reset_slot(
    slot: &mut Slot,
    refs: &[Arc<PlantReference>],
    cumulative: &[f64],
    schedule: ResetSchedule,
    overrides: GateOverrides,
    random_progress: bool,
) {
    let total = *cumulative.last().unwrap();
    let x = slot.rng.gen_range(0.0..total);
    let i = cumulative.partition_point(|c| *c <= x).min(refs.len() - 1);
    let r = refs[i].clone();
    let frame = if slot.rng.gen_bool(schedule.first_frame_prob.clamp(0.0, 1.0)) { 0 } else { slot.rng.gen_range(0..r.frames() - 2) };
    let default_pose = slot.rng.gen_bool(schedule.default_pose_prob.clamp(0.0, 1.0));
    let seed = slot.rng.gen();
    slot.env.set_overrides(overrides);
    slot.env.cost_scale = schedule.cost_scale;
    slot.reference = i;
    slot.start = EpisodeStart { frame, seed, randomization_scale: schedule.randomization_scale, default_pose };
    slot.env.reset_with(r, frame, seed, schedule.randomization_scale, default_pose);
    if random_progress {
        slot.env.steps = slot.rng.gen_range(0..slot.env.model.cfg.max_episode_steps / 2);
    }
    slot.episode_return = 0.0;
}

impl Env for PlantVecEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64, random_episode_start: bool, out: &mut StepBuffers) {
        self.seed = seed;
        let (od, cd) = (self.spec.obs_dim, self.spec.critic_obs_dim);
        let (refs, cum, sched, ov) = (&self.references, &self.cumulative, self.schedule, self.overrides);
        self.slots.par_iter_mut().zip(out.obs.par_chunks_mut(od)).zip(out.critic_obs.par_chunks_mut(cd)).enumerate().for_each(
            |(i, ((slot, obs), cobs))| {
                slot.rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ i as u64);
                reset_slot(slot, refs, cum, sched, ov, random_episode_start);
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
        let (refs, cum, sched, ov) = (&self.references, &self.cumulative, self.schedule, self.overrides);
        let finished: usize = self
            .slots
            .par_iter_mut()
            .zip(actions.par_chunks(ad))
            .zip(out.obs.par_chunks_mut(od))
            .zip(out.critic_obs.par_chunks_mut(cd))
            .zip(out.rewards.par_iter_mut())
            .zip(out.dones.par_iter_mut().zip(out.timeouts.par_iter_mut()))
            .map(|(((((slot, a), obs), cobs), rew), (done, timeout))| {
                let o = slot.env.step(Some(a));
                slot.episode_return += o.reward;
                for (s, t) in slot.term_sums.iter_mut().zip(slot.env.terms.values()) {
                    *s += t;
                }
                slot.steps += 1;
                if o.terminated || o.truncated {
                    slot.ended += 1;
                    slot.failed += o.terminated as u64;
                }
                *rew = o.reward as f32;
                *done = o.terminated || o.truncated;
                *timeout = o.truncated;
                if *done {
                    reset_slot(slot, refs, cum, sched, ov, false);
                }
                slot.env.write_actor_obs(obs);
                slot.env.write_critic_obs(cobs);
                *done as usize
            })
            .sum();
        self.episodes += finished as u64;
    }

    fn set_progress(&mut self, fraction: f64) {
        self.schedule = self.curriculum.at(fraction);
    }

    fn iteration_info(&mut self) -> Vec<(String, f64)> {
        let mut sums = [0.0; crate::reward::RewardTerms::COUNT];
        let (mut steps, mut ended, mut failed) = (0u64, 0u64, 0u64);
        for s in &mut self.slots {
            for (a, b) in sums.iter_mut().zip(&s.term_sums) {
                *a += b;
            }
            steps += s.steps;
            ended += s.ended;
            failed += s.failed;
            s.term_sums = [0.0; crate::reward::RewardTerms::COUNT];
            s.steps = 0;
            s.ended = 0;
            s.failed = 0;
        }
        let mut out: Vec<(String, f64)> =
            crate::reward::TERM_NAMES.iter().zip(sums).map(|(n, v)| (format!("reward_{n}"), v / steps.max(1) as f64)).collect();
        out.push(("termination_rate".into(), if ended > 0 { failed as f64 / ended as f64 } else { 0.0 }));
        out.push(("curriculum_randomization".into(), self.schedule.randomization_scale));
        out
    }

    /// Every environment's episode (physics, controller, counters, RNG streams), so a
    /// resumed run continues the uninterrupted one bit for bit.
    fn save_state(&self) -> Vec<u8> {
        let st = VecState {
            seed: self.seed,
            episodes: self.episodes,
            slots: self
                .slots
                .iter()
                .map(|s| SlotState {
                    env: s.env.save(s.start),
                    reference: s.reference,
                    rng: RngState::of(&s.rng),
                    episode_return: s.episode_return,
                    term_sums: s.term_sums.to_vec(),
                    steps: s.steps,
                    ended: s.ended,
                    failed: s.failed,
                })
                .collect(),
        };
        serde_json::to_vec(&st).unwrap_or_default()
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        let st: VecState = serde_json::from_slice(bytes)?;
        let (refs, overrides) = (&self.references, self.overrides);
        restore_slots(&mut self.slots, &st.slots, |slot, s| {
            let r = refs
                .get(s.reference)
                .ok_or_else(|| StateError::Mismatch(format!("saved reference {} is not in the corpus", s.reference)))?;
            slot.env.set_overrides(overrides);
            slot.env.restore(&s.env, r.clone())?;
            slot.reference = s.reference;
            slot.start = s.env.start;
            slot.rng = s.rng.to_rng()?;
            slot.episode_return = s.episode_return;
            if s.term_sums.len() != slot.term_sums.len() {
                return Err(StateError::Mismatch("reward terms in the checkpoint do not match".into()));
            }
            slot.term_sums.copy_from_slice(&s.term_sums);
            slot.steps = s.steps;
            slot.ended = s.ended;
            slot.failed = s.failed;
            Ok(())
        })?;
        self.seed = st.seed;
        self.episodes = st.episodes;
        Ok(())
    }
}

/// Restores every environment of a checkpoint in parallel, `restore` once a slot with
/// its saved state; refuses a checkpoint of another environment count. Shared by the
/// residual and the tracker task.
pub(crate) fn restore_slots<Slot: Send, Saved: Sync>(
    slots: &mut [Slot],
    saved: &[Saved],
    restore: impl Fn(&mut Slot, &Saved) -> Result<(), StateError> + Sync + Send,
) -> Result<(), StateError> {
    if saved.len() != slots.len() {
        return Err(StateError::Mismatch(format!("{} environments saved, {} configured", saved.len(), slots.len())));
    }
    slots.par_iter_mut().zip(saved).try_for_each(|(slot, s)| restore(slot, s))
}
