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
    /// The hand-retargeting config; None for a hand-less robot.
    pub hands_cfg: Option<HandsConfig>,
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
    load_setup_with_hands(profile, plant_cfg, gate_cfg, None)
}

/// [`load_setup`] with the hand-retargeting config given (`--hands-config`) instead of
/// the profile's.
pub fn load_setup_with_hands(
    profile: &Path,
    plant_cfg: Option<&Path>,
    gate_cfg: Option<&Path>,
    hands_cfg: Option<&Path>,
) -> Result<PlantSetup, PlantError> {
    let robot = Arc::new(Robot::load(profile)?);
    let hands_cfg = hands_config(&robot, hands_cfg)?;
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
    let model = Arc::new(PlantModel::new(robot, hands_cfg.as_ref(), cfg)?);
    Ok(PlantSetup { model, hands_cfg, gate_cfg: gate, plant_cfg_path, gate_cfg_path })
}

/// The hand-retargeting config of `robot`: `explicit` if given, else the profile's
/// (`[hands] config`, or `hands.toml` next to the profile); None for a robot without
/// hands, which the plant runs with its hand metrics N/A.
pub fn hands_config(robot: &Robot, explicit: Option<&Path>) -> Result<Option<HandsConfig>, PlantError> {
    if robot.hands.is_empty() {
        return Ok(None);
    }
    Ok(Some(HandsConfig::for_robot(robot, explicit)?))
}
