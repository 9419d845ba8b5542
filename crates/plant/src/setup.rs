//! Loading everything a plant needs from files: the robot profile, its hands.toml, the
//! gate configuration (configs/gate.toml) and the plant configuration (configs/plant.toml).

use crate::config::PlantConfig;
use crate::env::PlantModel;
use crate::error::PlantError;
use bodyhand_coordination::GateConfig;
use bodyhand_hands::HandsConfig;
use bodyhand_robot::Robot;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub const DEFAULT_PLANT_CONFIG: &str = "configs/plant.toml";
pub const DEFAULT_GATE_CONFIG: &str = "configs/gate.toml";

pub struct PlantSetup {
    pub model: Arc<PlantModel>,
    pub hands_cfg: HandsConfig,
    pub gate_cfg: GateConfig,
    pub plant_cfg_path: Option<PathBuf>,
    pub gate_cfg_path: Option<PathBuf>,
}

/// `explicit`, else `default` when that file exists, else None (built-in defaults, which
/// equal the bundled files).
fn pick(explicit: Option<&Path>, default: &str) -> Option<PathBuf> {
    explicit.map(Path::to_path_buf).or_else(|| Some(PathBuf::from(default)).filter(|p| p.is_file()))
}

pub fn load_setup(profile: &Path, plant_cfg: Option<&Path>, gate_cfg: Option<&Path>) -> Result<PlantSetup, PlantError> {
    let robot = Arc::new(Robot::load(profile)?);
    require_hands(&robot)?;
    let hands_cfg = HandsConfig::load(&robot.hands_config)?;
    let plant_cfg_path = pick(plant_cfg, DEFAULT_PLANT_CONFIG);
    let gate_cfg_path = pick(gate_cfg, DEFAULT_GATE_CONFIG);
    let cfg = match &plant_cfg_path {
        Some(p) => PlantConfig::load(p)?,
        None => PlantConfig::default(),
    };
    let gate = match &gate_cfg_path {
        Some(p) => GateConfig::load(p)?,
        None => GateConfig::default(),
    };
    let model = Arc::new(PlantModel::new(robot, &hands_cfg, cfg)?);
    Ok(PlantSetup { model, hands_cfg, gate_cfg: gate, plant_cfg_path, gate_cfg_path })
}

/// The plant, its metrics and reward compare the robot's hands with the human's: a
/// robot without hands is refused here, in one line (calibration and retargeting do
/// not need hands).
pub fn require_hands(robot: &Robot) -> Result<(), PlantError> {
    if robot.hands.len() != 2 {
        return Err(PlantError::HandCount { profile: robot.profile_path.clone(), count: robot.hands.len() });
    }
    // The metrics and reward compare all five fingertips with the human's.
    for h in &robot.hands {
        if let Some(f) = h.tip_sites.iter().position(|s| *s == bodyhand_robot::NO_SITE) {
            return Err(PlantError::Fingertip {
                profile: robot.profile_path.clone(),
                side: h.side.to_string(),
                finger: bodyhand_robot::FINGER_NAMES[f],
            });
        }
    }
    Ok(())
}
