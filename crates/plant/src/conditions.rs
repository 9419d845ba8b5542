//! The benchmark conditions by name (design.md §12.2): `residual-off` needs no training;
//! every other condition is a trained residual run in `<runs>/<name>/`, checked against
//! its folder's name and the robot's residual sizes. In: condition names, the runs
//! folder, the plant model. Out: [`Condition`]s for [`crate::eval::evaluate`], and one
//! episode replayed under each of them ([`replay_episode`]) for a recording or a trace.

use crate::env::{PlantEnv, PlantModel};
use crate::error::PlantError;
use crate::eval::{replica_seed, run_episode, Condition, EvalOptions};
use crate::reference::PlantReference;
use crate::training::{TrainedRun, Variant, CONDITIONS, RESIDUAL_OFF};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Why a named condition cannot be evaluated.
#[derive(Debug, thiserror::Error)]
pub enum ConditionError {
    #[error("unknown condition '{name}' (known: {known})", known = CONDITIONS.join(", "))]
    Unknown { name: String },
    #[error("condition {name}: train it with configs/residual{suffix}.toml into {}", dir.display())]
    Untrained { name: String, suffix: String, dir: PathBuf, source: Box<PlantError> },
    #[error("{}: trained as {trained}, not {name}", dir.display())]
    WrongVariant { dir: PathBuf, trained: String, name: String },
    #[error("{}: policy has {inputs} inputs / {outputs} outputs, this robot's residual needs {needs_inputs} / {needs_outputs}", dir.display())]
    Size { dir: PathBuf, inputs: usize, outputs: usize, needs_inputs: usize, needs_outputs: usize },
}

/// The trained runs of the named conditions (None for residual-off), and the warnings a
/// user should read: a run trained on another body tracker than the one evaluated, whose
/// comparison then changes two things at once.
pub struct LoadedConditions {
    pub runs: Vec<Option<TrainedRun>>,
    pub warnings: Vec<String>,
}

/// The config file a variant trains with, as `configs/residual{suffix}.toml`.
fn config_suffix(v: Variant) -> String {
    if v == Variant::Full {
        String::new()
    } else {
        format!("_{}", v.name().replace('-', "_"))
    }
}

/// Loads the trained run of each named condition from `<runs>/<name>/`; a run trained as
/// another variant than its folder's name, or for another residual size, is refused.
pub fn load_conditions(names: &[String], runs: &Path, model: &PlantModel) -> Result<LoadedConditions, ConditionError> {
    let evaluated = model.tracker.info().source.clone();
    let mut loaded = LoadedConditions { runs: Vec::new(), warnings: Vec::new() };
    for name in names {
        if name == RESIDUAL_OFF {
            loaded.runs.push(None);
            continue;
        }
        let variant = Variant::from_name(name).ok_or_else(|| ConditionError::Unknown { name: name.clone() })?;
        let dir = runs.join(name);
        let run = TrainedRun::load(&dir).map_err(|source| ConditionError::Untrained {
            name: name.clone(),
            suffix: config_suffix(variant),
            dir: dir.clone(),
            source: Box::new(source),
        })?;
        if run.variant != variant {
            return Err(ConditionError::WrongVariant { dir, trained: run.variant.name().to_string(), name: name.clone() });
        }
        let needs_inputs = crate::observation::dim(&crate::observation::actor_layout(model.body_dof(), model.hand_dof()));
        let needs_outputs = model.residual_dim();
        if run.actor.obs_dim != needs_inputs || run.actor.action_dim != needs_outputs {
            return Err(ConditionError::Size {
                dir,
                inputs: run.actor.obs_dim,
                outputs: run.actor.action_dim,
                needs_inputs,
                needs_outputs,
            });
        }
        let trained = (run.tracker != "reference").then(|| PathBuf::from(&run.tracker));
        let same = match (&trained, &evaluated) {
            (Some(a), Some(b)) => a.canonicalize().ok() == b.canonicalize().ok(),
            (a, b) => a == b,
        };
        if !same {
            loaded.warnings.push(format!(
                "{} trained on tracker {}, evaluated on {}",
                dir.display(),
                run.tracker,
                evaluated.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "reference".into())
            ));
        }
        loaded.runs.push(Some(run));
    }
    Ok(loaded)
}

/// The benchmark condition `name` on `model` (its layout, gate overrides and policy).
pub fn condition<'a>(model: &PlantModel, name: &str, learned: &'a Option<TrainedRun>) -> Condition<'a> {
    match learned {
        None => Condition::residual_off(model),
        Some(r) => {
            Condition { name: name.to_string(), layout: r.layout(&model.layout), overrides: r.overrides(), policy: Some(r.actor.as_ref()) }
        }
    }
}

/// Replica 0 of suite motion `motion` (its seed) replayed to its end, without the step
/// limit, under each named condition in turn. `visit` sees (condition index, name,
/// environment, the root kick before this step) after the reset and after every step.
pub fn replay_episode(
    model: &PlantModel,
    reference: &Arc<PlantReference>,
    motion: usize,
    names: &[String],
    learned: &[Option<TrainedRun>],
    opt: &EvalOptions,
    mut visit: impl FnMut(usize, &str, &PlantEnv, Option<&crate::pushes::Kick>),
) {
    for (k, (name, l)) in names.iter().zip(learned).enumerate() {
        let cond = condition(model, name, l);
        let mut m = model.clone();
        m.layout = cond.layout.clone();
        m.cfg.max_episode_steps = usize::MAX;
        let mut env = PlantEnv::new(Arc::new(m), reference.clone());
        env.set_overrides(cond.overrides);
        env.corrupt_observations = opt.randomize;
        let (mut obs, mut u) = (vec![0f32; env.actor_dim()], vec![0f32; model.residual_dim()]);
        let mut scratch = cond.policy.map(|p| p.scratch());
        let policy = cond.policy.zip(scratch.as_mut());
        let seed = replica_seed(opt.seed, motion, 0);
        run_episode(&mut env, reference.clone(), seed, opt.into(), policy, &mut obs, &mut u, |env, kick| visit(k, name, env, kick));
    }
}
