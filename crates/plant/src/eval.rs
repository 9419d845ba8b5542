//! The residual benchmark protocol (design.md §12.3): every suite motion × R matched replicas
//! (the same domain-randomization and corruption seeds in every condition), replica
//! means within a motion, then motion-equal aggregation per regime and overall.

use crate::env::{GateOverrides, PlantEnv, PlantModel};
use crate::metrics::{mean_aggregates, AggregateMetrics, EpisodeMetrics};
use crate::pushes::{Kick, KickTally, Pushes, KICK_BINS_M_S, RECOVERY_WINDOW_S};
use crate::reference::PlantReference;
use crate::reward::CONTROL_DT;
use bodyhand_coordination::MergeLayout;
use bodyhand_policy::inference::{ActorScratch, DeployedActor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;

/// One benchmark condition: the merge layout it applies, fixed gates if any, its policy.
pub struct Condition<'a> {
    pub name: String,
    pub layout: MergeLayout,
    pub overrides: GateOverrides,
    /// The exported residual actor (deterministic raw heads u: body then hand channels).
    pub policy: Option<&'a DeployedActor>,
}

impl<'a> Condition<'a> {
    /// Direct composition: every residual scale 0, the same inference path.
    pub fn residual_off(model: &PlantModel) -> Condition<'a> {
        Condition {
            name: crate::training::RESIDUAL_OFF.into(),
            layout: model.layout.zeroed(),
            overrides: GateOverrides::default(),
            policy: None,
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub struct EvalOptions {
    pub replicas: usize,
    pub seed: u64,
    /// Domain randomization and observation corruption (off: the nominal plant, clean
    /// observations, as the live loop sees them).
    pub randomize: bool,
    /// Random root kicks during every episode (the tracker task's schedule), drawn from
    /// the replica seed: the same kicks in every condition.
    pub pushes: Option<Pushes>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MotionResult {
    pub name: String,
    pub regime: String,
    pub metrics: AggregateMetrics,
    pub replicas: Vec<EpisodeMetrics>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ConditionReport {
    pub name: String,
    pub overall: AggregateMetrics,
    pub per_regime: BTreeMap<String, AggregateMetrics>,
    pub motions: Vec<MotionResult>,
    pub episodes: usize,
    pub control_steps: usize,
    pub wall_s: f64,
}

/// The seed of replica `r` of motion `m`: shared by every condition.
pub fn replica_seed(seed: u64, motion: usize, replica: usize) -> u64 {
    bodyhand_motion::seed::splitmix64(seed ^ ((motion as u64) << 32) ^ replica as u64)
}

/// How one episode is disturbed: domain randomization and observation corruption, and
/// root pushes.
#[derive(Debug, Clone, Copy, Default)]
pub struct Disturbance {
    pub randomize: bool,
    pub pushes: Option<Pushes>,
}

impl From<&EvalOptions> for Disturbance {
    fn from(o: &EvalOptions) -> Self {
        Disturbance { randomize: o.randomize, pushes: o.pushes }
    }
}

/// Runs one episode of `reference` from its first frame to its end (or a termination);
/// `observe` sees the environment after the reset and after every step (recordings,
/// traces), with the root kick applied just before that step, if any.
#[allow(clippy::too_many_arguments)]
pub fn run_episode(
    env: &mut PlantEnv,
    reference: Arc<PlantReference>,
    seed: u64,
    disturbance: Disturbance,
    policy: Option<(&DeployedActor, &mut ActorScratch)>,
    obs: &mut [f32],
    u: &mut [f32],
    mut observe: impl FnMut(&PlantEnv, Option<&Kick>),
) -> (EpisodeMetrics, usize) {
    let mut policy = policy;
    env.reset(reference, 0, seed, disturbance.randomize);
    observe(env, None);
    // Its own stream, so pushes leave the randomization and noise draws as they were.
    let mut push_rng = ChaCha8Rng::seed_from_u64(seed ^ 0xD1B5_4A32_D192_ED03);
    let pushes = disturbance.pushes.filter(|p| p.enabled);
    let mut next_push = pushes.map_or(usize::MAX, |p| p.steps_to_next(&mut push_rng));
    let root_dof = env.model.robot.root_dof_adr;
    let mut steps = 0;
    let mut kicks = KickTally::default();
    // (step, horizontal size) of the latest kick.
    let mut last_kick: Option<(usize, f64)> = None;
    loop {
        let mut kick = None;
        if let Some(p) = pushes.filter(|_| steps >= next_push) {
            let k = p.kick(env.sim.qvel_mut(), root_dof, &mut push_rng);
            let size = k.horizontal_size();
            kicks.kick(size);
            last_kick = Some((steps, size));
            kick = Some(k);
            next_push = steps.saturating_add(p.steps_to_next(&mut push_rng));
        }
        let out = match &mut policy {
            Some((p, scratch)) => {
                env.write_actor_obs(obs);
                p.forward(obs, scratch, u);
                env.step(Some(u))
            }
            None => env.step(None),
        };
        steps += 1;
        observe(env, kick.as_ref());
        if out.terminated {
            kicks.ending(last_kick.map(|(at, size)| ((steps - at) as f64 * CONTROL_DT, size)));
            break;
        }
        if env.remaining() == 0 {
            break;
        }
    }
    let mut metrics = env.episode_metrics();
    metrics.kicks = kicks;
    (metrics, steps)
}

/// Evaluates one condition on every reference × replica, on all cores.
pub fn evaluate(
    base: &PlantModel,
    references: &[Arc<PlantReference>],
    cond: &Condition,
    opt: &EvalOptions,
    tick: impl Fn() + Sync,
) -> ConditionReport {
    let mut m = base.clone();
    m.layout = cond.layout.clone();
    m.cfg.max_episode_steps = usize::MAX;
    let model = Arc::new(m);
    let jobs: Vec<(usize, usize)> = (0..references.len()).flat_map(|i| (0..opt.replicas).map(move |r| (i, r))).collect();
    let start = std::time::Instant::now();
    let obs_dim = crate::observation::dim(&crate::observation::actor_layout(model.body_dof(), model.hand_dof()));
    let residual_dim = model.residual_dim();
    let results: Vec<(usize, EpisodeMetrics, usize)> = jobs
        .par_iter()
        .map_init(
            || {
                (
                    PlantEnv::new(model.clone(), references[0].clone()),
                    vec![0f32; obs_dim],
                    vec![0f32; residual_dim],
                    cond.policy.map(|p| p.scratch()),
                )
            },
            |(env, obs, u, scratch), &(i, r)| {
                env.set_overrides(cond.overrides);
                env.corrupt_observations = opt.randomize;
                let policy = cond.policy.zip(scratch.as_mut());
                let (metrics, steps) =
                    run_episode(env, references[i].clone(), replica_seed(opt.seed, i, r), opt.into(), policy, obs, u, |_, _| {});
                tick();
                (i, metrics, steps)
            },
        )
        .collect();
    let wall_s = start.elapsed().as_secs_f64();
    let mut per_motion: Vec<Vec<EpisodeMetrics>> = vec![Vec::new(); references.len()];
    let mut steps = 0;
    for (i, m, s) in results {
        per_motion[i].push(m);
        steps += s;
    }
    let motions: Vec<MotionResult> = references
        .iter()
        .zip(per_motion)
        .map(|(r, reps)| {
            let aggs: Vec<AggregateMetrics> = reps.iter().map(EpisodeMetrics::to_aggregate).collect();
            MotionResult {
                name: r.name.clone(),
                regime: r.regime.clone().unwrap_or_else(|| "unlabelled".into()),
                metrics: mean_aggregates(&aggs),
                replicas: reps,
            }
        })
        .collect();
    let mut by_regime: BTreeMap<String, Vec<AggregateMetrics>> = BTreeMap::new();
    for mo in &motions {
        by_regime.entry(mo.regime.clone()).or_default().push(mo.metrics.clone());
    }
    let per_regime = by_regime.iter().map(|(k, v)| (k.clone(), mean_aggregates(v))).collect();
    let overall = mean_aggregates(&motions.iter().map(|m| m.metrics.clone()).collect::<Vec<_>>());
    ConditionReport { name: cond.name.clone(), overall, per_regime, motions, episodes: jobs.len(), control_steps: steps, wall_s }
}

fn sat(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.2}")).unwrap_or_else(|| "N/A".into())
}

/// A fingertip column: "n/a" for a robot with no fingertip pair to compare.
fn tips(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.2}")).unwrap_or_else(|| "n/a".into())
}

/// Table III (geometry and saturation) as Markdown: one row per condition, overall or
/// for one regime.
pub fn geometry_table(reports: &[ConditionReport], regime: Option<&str>) -> String {
    let mut s = String::from("| Condition | Root XY (m) | Root ori. (deg) | Wrist dist. (cm) | Wrist rot. (deg) | Inter-hand tips (cm) | Thumb-tips (cm) | Raw sat. (%) | Success (%) |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in reports {
        let m = match regime {
            None => &r.overall,
            Some(k) => match r.per_regime.get(k) {
                Some(m) => m,
                None => continue,
            },
        };
        s += &format!(
            "| {} | {:.3} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {:.1} |\n",
            r.name,
            m.root_xy_m,
            m.root_ori_deg,
            m.wrist_dist_cm,
            m.wrist_rot_deg,
            tips(m.interhand_tips_cm),
            tips(m.thumb_tips_cm),
            sat(m.raw_sat_pct),
            100.0 * m.success_rate
        );
    }
    s
}

/// Table IV (tracking preservation) as Markdown.
pub fn tracking_table(reports: &[ConditionReport]) -> String {
    let mut s = String::from(
        "| Condition | Success (%) | MPJPE global (mm) | MPJPE root-rel. (mm) | Root XY (m) | Falls/min | Ended by root height / distal height / root position | Body pos. err. / height | Root ori. err. (rad) |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in reports {
        let m = &r.overall;
        let t = &m.terminations;
        s += &format!(
            "| {} | {:.1} | {:.1} | {:.1} | {:.3} | {:.2} | {} / {} / {} | {:.4} | {:.4} |\n",
            r.name,
            100.0 * m.tracking_success,
            m.mpjpe_global_mm,
            m.mpjpe_local_mm,
            m.root_xy_m,
            m.falls_per_min,
            t.root_height,
            t.distal_height,
            t.root_position,
            m.body_pos_err_per_height,
            m.root_ori_rad
        );
    }
    s
}

/// The push-recovery table (`eval --pushes`): per condition and horizontal kick size, the
/// kicks dealt and the share an early ending followed within [`RECOVERY_WINDOW_S`]. Empty
/// when no condition met a kick.
pub fn push_recovery_table(reports: &[ConditionReport]) -> String {
    if reports.iter().all(|r| r.overall.kicks.total_kicks() == 0) {
        return String::new();
    }
    let edge = |b: usize| match KICK_BINS_M_S.get(b + 1) {
        Some(hi) => format!("{:.1}-{hi:.1} m/s", KICK_BINS_M_S[b]),
        None => format!("over {:.1} m/s", KICK_BINS_M_S[b]),
    };
    let mut s = format!(
        "Kicks by horizontal size: endings within {RECOVERY_WINDOW_S} s / kicks (%).\n\n| Condition | {} | Endings with no kick in the {RECOVERY_WINDOW_S} s before |\n|---|{}---:|\n",
        (0..KICK_BINS_M_S.len()).map(edge).collect::<Vec<_>>().join(" | "),
        "---:|".repeat(KICK_BINS_M_S.len())
    );
    for r in reports {
        let k = &r.overall.kicks;
        let cells: Vec<String> = (0..KICK_BINS_M_S.len())
            .map(|b| match k.kicks[b] {
                0 => "0 / 0".to_string(),
                n => format!("{} / {n} ({:.1})", k.followed_by_ending[b], 100.0 * k.followed_by_ending[b] as f64 / n as f64),
            })
            .collect();
        s += &format!("| {} | {} | {} |\n", r.name, cells.join(" | "), k.endings_without_kick);
    }
    s
}
