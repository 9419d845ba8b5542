//! What the live loop's controller is built from. In: the robot profile, an optional
//! trained residual run, the body tracker, and configuration files (explicit first, then
//! the run's own, then the built-in defaults). Out: a [`LiveSetup`] that makes the live
//! command source ([`ControlledSource`]) for a calibration and says what ran
//! ([`LiveSetup::describe`]).

use crate::live_control::ControlledSource;
use bodyhand_calibrate::Calibration;
use bodyhand_coordination::{GateConfig, GateConfigError};
use bodyhand_curate::CurateConfig;
use bodyhand_hands::HandsConfig;
use bodyhand_plant::control::{PolicySizeError, ResidualPolicy};
use bodyhand_plant::training::TrainedRun;
use bodyhand_plant::{LiveReference, PlantConfig, PlantConfigError, PlantError, PlantModel};
use bodyhand_robot::{Robot, RobotError};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where the live controller's parts come from.
#[derive(Debug, Clone, Default)]
pub struct LiveOptions<'a> {
    /// A trained residual run folder (its policy, variant and configurations).
    pub policy: Option<&'a Path>,
    /// `reference` or an ONNX tracker file.
    pub tracker: &'a str,
    pub plant_config: Option<&'a Path>,
    pub gate_config: Option<&'a Path>,
    pub hands_config: Option<&'a Path>,
    /// Support harness strength, overriding the plant configuration's.
    pub harness: Option<f64>,
}

/// Why the live controller could not be put together.
#[derive(Debug, thiserror::Error)]
pub enum LiveSetupError {
    #[error(transparent)]
    Robot(#[from] RobotError),
    #[error(transparent)]
    Plant(#[from] PlantError),
    #[error(transparent)]
    PlantConfig(#[from] PlantConfigError),
    #[error(transparent)]
    GateConfig(#[from] GateConfigError),
    #[error("--harness must be a non-negative number, got {0}")]
    Harness(f64),
    #[error("{dir}: {problem}")]
    PolicySize { dir: String, problem: PolicySizeError },
}

/// Everything the live controller is built from: the robot, its plant model (tracker,
/// merge layout of the policy's variant), the configurations and where each came from,
/// and the policy.
pub struct LiveSetup {
    pub robot: Arc<Robot>,
    pub model: PlantModel,
    /// None for a hand-less robot.
    pub hands_cfg: Option<HandsConfig>,
    pub gate_cfg: GateConfig,
    pub run: Option<TrainedRun>,
    pub plant_config: Option<PathBuf>,
    pub gate_config: Option<PathBuf>,
    pub hands_config: Option<PathBuf>,
    /// The curation settings the live floor alignment uses, and their file; None: the
    /// built-in ones.
    pub curate: Option<(PathBuf, CurateConfig)>,
}

/// Where a configuration came from, for a `--json` summary.
pub fn provenance(path: &Option<PathBuf>) -> serde_json::Value {
    match path {
        Some(p) => json!(p.display().to_string()),
        None => json!("built-in defaults"),
    }
}

impl LiveSetup {
    /// Resolves the live setup of `robot` under `opt`; a named file that does not exist
    /// is an error.
    pub fn load(robot: &Path, opt: &LiveOptions) -> Result<LiveSetup, LiveSetupError> {
        let robot = Arc::new(Robot::load(robot)?);
        let run = opt.policy.map(TrainedRun::load).transpose()?;
        let plant_config = opt.plant_config.map(Path::to_path_buf).or_else(|| run.as_ref().and_then(|r| r.plant_config.clone()));
        let gate_config = opt.gate_config.map(Path::to_path_buf).or_else(|| run.as_ref().and_then(|r| r.gate_config.clone()));
        let mut plant_cfg = match &plant_config {
            Some(p) => PlantConfig::load(p)?,
            None => PlantConfig::default(),
        };
        if let Some(h) = opt.harness {
            if !(h >= 0.0 && h.is_finite()) {
                return Err(LiveSetupError::Harness(h));
            }
            plant_cfg.harness.strength = h;
        }
        let gate_cfg = match &gate_config {
            Some(p) => GateConfig::load(p)?,
            None => GateConfig::default(),
        };
        let hands_cfg = bodyhand_plant::setup::hands_config(&robot, opt.hands_config)?;
        let hands_config =
            hands_cfg.as_ref().map(|_| opt.hands_config.map(Path::to_path_buf).unwrap_or_else(|| robot.hands_config.clone()));
        let mut model = PlantModel::new(robot.clone(), hands_cfg.as_ref(), plant_cfg)?
            .with_tracker(bodyhand_plant::control::tracker::load(opt.tracker, &robot)?);
        if let Some(r) = &run {
            model.layout = r.layout(&model.layout);
        }
        Ok(LiveSetup { robot, model, hands_cfg, gate_cfg, run, plant_config, gate_config, hands_config, curate: None })
    }

    /// Aligns the live reference to the floor with the settings of `cfg` (loaded from
    /// `path`) instead of curation's built-in ones.
    pub fn with_curate_config(mut self, path: &Path, cfg: CurateConfig) -> LiveSetup {
        self.curate = Some((path.to_path_buf(), cfg.for_robot(&self.robot)));
        self
    }

    /// The live command source for `calibration`: the reference builder, the controller
    /// (with the run's constant gates where its variant fixes them) and the policy.
    pub fn source(&self, calibration: &Calibration) -> Result<ControlledSource, LiveSetupError> {
        let mut reference = LiveReference::new(self.robot.clone(), calibration, self.hands_cfg.as_ref(), &self.gate_cfg)?;
        if let Some((_, c)) = &self.curate {
            reference.set_floor_alignment(Some((&c.robot, &c.align)));
        }
        let mut controller = self.model.controller();
        controller.gate_override = self.run.as_ref().and_then(|r| r.overrides().action);
        let policy = self.run.as_ref().map(|r| ResidualPolicy::new(r.actor.clone()));
        ControlledSource::new(reference, controller, policy).map_err(|problem| LiveSetupError::PolicySize {
            dir: self.run.as_ref().map(|r| r.dir.display().to_string()).unwrap_or_default(),
            problem,
        })
    }

    /// The `--json` fields naming what ran.
    pub fn describe(&self) -> serde_json::Value {
        json!({
            "tracker": self.model.tracker.info(),
            "harness_strength": self.model.cfg.harness.strength,
            "policy": self.run.as_ref().map(|r| json!({"dir": r.dir.display().to_string(), "variant": r.variant.name()})),
            "plant_config": provenance(&self.plant_config),
            "gate_config": provenance(&self.gate_config),
            "hands_config": self.hands_config.as_ref().map(|p| p.display().to_string()),
            "curate_config": self.curate.as_ref().map(|(p, _)| p.display().to_string()),
        })
    }
}
