//! The residual training task (design.md §11): the `[task]` table of configs/residual*.toml
//! in, a vectorized plant over the training corpus out, with the ablation variant
//! applied (design.md §12.2) and the constant gates computed from the training corpus.

use crate::env::GateOverrides;
use crate::error::PlantError;
use crate::reference::PlantReference;
use crate::setup::{load_setup, PlantSetup};
use crate::suite::{load_references, SuiteManifest};
use crate::vec_env::{Curriculum, PlantVecEnv};
use bodyhand_coordination::{GateMultipliers, RewardGates};
use bodyhand_policy::config::TaskConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub const TASK: &str = "residual";

/// The conditions of Table III that are trained (Residual Off is not).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    Full,
    ConstRewardGate,
    ConstActionGate,
    SingleHead,
    UpperBodyOnly,
}

impl Variant {
    /// Every trained variant, in Table III's order.
    pub const ALL: [Variant; 5] =
        [Variant::Full, Variant::ConstRewardGate, Variant::ConstActionGate, Variant::SingleHead, Variant::UpperBodyOnly];

    /// The variant's name in configs, run folders and reports (serde writes the same
    /// kebab-case names).
    pub const fn name(self) -> &'static str {
        match self {
            Variant::Full => "full",
            Variant::ConstRewardGate => "const-reward-gate",
            Variant::ConstActionGate => "const-action-gate",
            Variant::SingleHead => "single-head",
            Variant::UpperBodyOnly => "upper-body-only",
        }
    }

    pub fn from_name(name: &str) -> Option<Variant> {
        Variant::ALL.into_iter().find(|v| v.name() == name)
    }
}

/// The condition evaluated without a residual (nothing to train).
pub const RESIDUAL_OFF: &str = "residual-off";

/// Table III's rows (design.md §12.2): residual-off, then every trained variant.
pub const CONDITIONS: [&str; 6] =
    [RESIDUAL_OFF, Variant::ALL[0].name(), Variant::ALL[1].name(), Variant::ALL[2].name(), Variant::ALL[3].name(), Variant::ALL[4].name()];

pub(crate) fn default_robot() -> PathBuf {
    PathBuf::from("assets/robots/ao29/ao29.toml")
}
fn default_variant() -> Variant {
    Variant::Full
}
fn default_tracker() -> String {
    "reference".into()
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResidualTaskConfig {
    /// Training corpus: a directory with suite.json (`bodyhand suite build`).
    pub corpus: PathBuf,
    #[serde(default = "default_robot")]
    pub robot: PathBuf,
    #[serde(default)]
    pub plant_config: Option<PathBuf>,
    #[serde(default)]
    pub gate_config: Option<PathBuf>,
    #[serde(default = "default_variant")]
    pub variant: Variant,
    /// The frozen body tracker the residual corrects: `reference` (PD targets at the
    /// retargeted posture) or a learned tracker's `policy.onnx` (as `eval --tracker`).
    /// The support harness comes from the plant config (`[harness] strength`).
    #[serde(default = "default_tracker")]
    pub tracker: String,
    #[serde(default)]
    pub curriculum: Curriculum,
}

/// Gates fixed to their training-corpus means (the constant-gate ablations), written to
/// the run directory as `constant_gates.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConstantGates {
    /// Frame-weighted means of m^M and m^L.
    pub action_manip: f64,
    pub action_loco: f64,
    /// Frame means of the three reward gates.
    pub interhand_tips: f64,
    pub inter_wrist: f64,
    pub wrist_dir_far: f64,
    pub frames: usize,
}

impl ConstantGates {
    pub fn of(refs: &[Arc<PlantReference>]) -> ConstantGates {
        let mut sum =
            ConstantGates { action_manip: 0.0, action_loco: 0.0, interhand_tips: 0.0, inter_wrist: 0.0, wrist_dir_far: 0.0, frames: 0 };
        for r in refs {
            for (g, rg) in r.gate.iter().zip(&r.reward_gates) {
                sum.action_manip += g.manip;
                sum.action_loco += g.loco;
                sum.interhand_tips += rg.interhand_tips;
                sum.inter_wrist += rg.inter_wrist;
                sum.wrist_dir_far += rg.wrist_dir_far;
                sum.frames += 1;
            }
        }
        let n = sum.frames.max(1) as f64;
        ConstantGates {
            action_manip: sum.action_manip / n,
            action_loco: sum.action_loco / n,
            interhand_tips: sum.interhand_tips / n,
            inter_wrist: sum.inter_wrist / n,
            wrist_dir_far: sum.wrist_dir_far / n,
            frames: sum.frames,
        }
    }

    pub fn overrides(&self, variant: Variant) -> GateOverrides {
        match variant {
            Variant::ConstActionGate => {
                GateOverrides { action: Some(GateMultipliers { manip: self.action_manip, loco: self.action_loco }), reward: None }
            }
            Variant::ConstRewardGate => GateOverrides {
                action: None,
                reward: Some(RewardGates {
                    interhand_tips: self.interhand_tips,
                    inter_wrist: self.inter_wrist,
                    wrist_dir_far: self.wrist_dir_far,
                }),
            },
            _ => GateOverrides::default(),
        }
    }

    pub fn load(run_dir: &Path) -> Result<ConstantGates, PlantError> {
        let p = run_dir.join("constant_gates.json");
        let text = std::fs::read_to_string(&p).map_err(|source| PlantError::Read { file: p.clone(), source })?;
        serde_json::from_str(&text).map_err(|source| PlantError::ConstantGates { file: p, source })
    }
}

/// Applies a variant to the plant model: Upper-Body Only zeroes the leg residual bounds
/// and the lower-body penalty; the others leave the plant as it is.
pub fn apply_variant(setup: &PlantSetup, variant: Variant) -> crate::env::PlantModel {
    let mut m = (*setup.model).clone();
    m.layout = variant_layout(&m.layout, variant);
    if variant == Variant::UpperBodyOnly {
        m.cfg.reward.l_lower_body = 0.0;
    }
    m
}

/// The merge layout a variant trains and evaluates with (Upper-Body Only: leg bounds 0).
pub fn variant_layout(layout: &bodyhand_coordination::MergeLayout, variant: Variant) -> bodyhand_coordination::MergeLayout {
    let mut l = layout.clone();
    if variant == Variant::UpperBodyOnly {
        for (b, g) in l.body_bound.iter_mut().zip(&l.body_gate) {
            if *g == bodyhand_coordination::GateChannel::Locomotion {
                *b = 0.0;
            }
        }
    }
    l
}

pub struct ResidualTask {
    pub env: PlantVecEnv,
    pub setup: PlantSetup,
    pub task: ResidualTaskConfig,
    pub constant_gates: ConstantGates,
    pub references: Vec<Arc<PlantReference>>,
}

pub fn parse_task(task: &TaskConfig) -> Result<ResidualTaskConfig, PlantError> {
    toml::Value::Table(task.params.clone()).try_into().map_err(|e| PlantError::TaskTable { task: TASK, source: Box::new(e) })
}

/// The plant a training task runs on and its training corpus (a `suite build` folder),
/// made ready as plant references; `task` names the task in errors.
pub(crate) fn load_training_corpus(
    robot: &Path,
    plant_config: Option<&Path>,
    gate_config: Option<&Path>,
    corpus: &Path,
    task: &'static str,
) -> Result<(PlantSetup, Vec<Arc<PlantReference>>), PlantError> {
    let setup = load_setup(robot, plant_config, gate_config)?;
    let suite = SuiteManifest::load(corpus).map_err(|e| PlantError::TrainingCorpus { task, source: Box::new(e) })?;
    let refs =
        load_references(&setup.model, setup.hands_cfg.as_ref(), &setup.gate_cfg, corpus, &suite)?.into_iter().map(Arc::new).collect();
    Ok((setup, refs))
}

/// Builds the residual task's environments from its `[task]` table.
pub fn make_residual_task(task: &TaskConfig) -> Result<ResidualTask, PlantError> {
    let cfg = parse_task(task)?;
    let (mut setup, refs) =
        load_training_corpus(&cfg.robot, cfg.plant_config.as_deref(), cfg.gate_config.as_deref(), &cfg.corpus, "residual")?;
    setup.model = Arc::new(with_task_tracker(&setup, &cfg)?);
    let constant_gates = ConstantGates::of(&refs);
    let model = Arc::new(apply_variant(&setup, cfg.variant));
    let mut env = PlantVecEnv::new(model, refs.clone(), task.num_envs, constant_gates.overrides(cfg.variant));
    env.curriculum = cfg.curriculum;
    env.schedule = cfg.curriculum.at(0.0);
    Ok(ResidualTask { env, setup, task: cfg, constant_gates, references: refs })
}

/// The setup's plant with the frozen body tracker the task names.
pub fn with_task_tracker(setup: &PlantSetup, cfg: &ResidualTaskConfig) -> Result<crate::env::PlantModel, PlantError> {
    let tracker = crate::control::tracker::load(&cfg.tracker, &setup.model.robot)?;
    Ok((*setup.model).clone().with_tracker(tracker))
}

/// Sizes the residual policy's output heads for the robot the task trains on. The
/// bundled configs write ao29's sizes (29 body, 32 hand joints); a two-head policy gets
/// the profile's body and hand command joint counts (the hand head dropped for a robot
/// without hand joints), a single head their sum. Any other head list is left as written
/// for the runner to check against the action size.
pub fn fit_policy_heads(cfg: &mut bodyhand_policy::TrainConfig) -> Result<(), PlantError> {
    if cfg.task.name != TASK || cfg.policy.actor_heads.is_empty() {
        return Ok(());
    }
    let task = parse_task(&cfg.task)?;
    // The variant names the ablation; the architecture is [policy]'s, so the two must agree.
    if task.variant == Variant::SingleHead && cfg.policy.actor_heads.len() != 1 {
        return Err(PlantError::TaskInvalid {
            task: TASK,
            source: bodyhand_fileio::InvalidSetting::new(
                "variant",
                "single-head",
                format!("needs exactly one [[policy.actor_heads]], the config has {}", cfg.policy.actor_heads.len()),
            ),
        });
    }
    let robot = bodyhand_robot::Robot::load(&task.robot)?;
    let (nb, nh) = (robot.body_joints.len(), robot.hand_joints.len());
    let heads = &mut cfg.policy.actor_heads;
    match heads.len() {
        1 => heads[0].size = nb + nh,
        2 => {
            heads[0].size = nb;
            heads[1].size = nh;
            if nh == 0 {
                heads.pop();
            }
        }
        _ => {}
    }
    Ok(())
}

/// A trained residual run folder as `eval` and `teleop --policy` use it: the exported
/// actor, the variant it was trained as, the constant gates of its corpus, and the
/// resolved plant and gate configurations it trained with (`plant.toml`, `gate.toml`,
/// written by `bodyhand train`).
pub struct TrainedRun {
    pub dir: PathBuf,
    pub actor: Arc<bodyhand_policy::inference::DeployedActor>,
    pub variant: Variant,
    /// The body tracker it trained on (its config's `tracker`).
    pub tracker: String,
    pub gates: ConstantGates,
    pub plant_config: Option<PathBuf>,
    pub gate_config: Option<PathBuf>,
}

/// File names of the resolved configurations inside a run folder.
pub const RUN_PLANT_CONFIG: &str = "plant.toml";
pub const RUN_GATE_CONFIG: &str = "gate.toml";

impl TrainedRun {
    pub fn load(dir: &Path) -> Result<TrainedRun, PlantError> {
        let actor = bodyhand_policy::inference::DeployedActor::load(&dir.join("policy.onnx"))?;
        let cfg = bodyhand_policy::checkpoint::run_config(dir)
            .map_err(|e| PlantError::NotARun { dir: dir.to_path_buf(), source: Box::new(e) })?;
        if cfg.task.name != TASK {
            return Err(PlantError::NotResidual { dir: dir.to_path_buf(), task: cfg.task.name });
        }
        let task = parse_task(&cfg.task).map_err(|e| PlantError::RunTask { dir: dir.to_path_buf(), source: Box::new(e) })?;
        let gates = ConstantGates::load(dir)?;
        let file = |name: &str| Some(dir.join(name)).filter(|p| p.is_file());
        Ok(TrainedRun {
            dir: dir.to_path_buf(),
            actor: Arc::new(actor),
            variant: task.variant,
            tracker: task.tracker,
            gates,
            plant_config: file(RUN_PLANT_CONFIG),
            gate_config: file(RUN_GATE_CONFIG),
        })
    }

    /// The merge layout this run's variant applies on `layout`.
    pub fn layout(&self, layout: &bodyhand_coordination::MergeLayout) -> bodyhand_coordination::MergeLayout {
        variant_layout(layout, self.variant)
    }

    pub fn overrides(&self) -> GateOverrides {
        self.gates.overrides(self.variant)
    }
}

/// Writes the resolved plant and gate configurations a run trains with into its folder.
pub fn write_run_configs(dir: &Path, setup: &PlantSetup) -> Result<(), PlantError> {
    let plant = toml::to_string(&setup.model.cfg).map_err(|source| PlantError::Serialize { what: "plant", source })?;
    let gate = toml::to_string(&setup.gate_cfg).map_err(|source| PlantError::Serialize { what: "gate", source })?;
    bodyhand_fileio::write_atomic(&dir.join(RUN_PLANT_CONFIG), plant.as_bytes())?;
    bodyhand_fileio::write_atomic(&dir.join(RUN_GATE_CONFIG), gate.as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod variant_names {
    use super::Variant;

    #[test]
    fn serde_and_reports_use_one_name_per_variant() {
        for v in Variant::ALL {
            assert_eq!(serde_json::to_string(&v).unwrap(), format!("\"{}\"", v.name()));
            assert_eq!(Variant::from_name(v.name()), Some(v));
        }
        assert_eq!(super::CONDITIONS[1..], Variant::ALL.map(Variant::name));
    }
}
