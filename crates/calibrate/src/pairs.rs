//! The paired-pose file: each entry a canonical human frame next to the robot pose a
//! person matched to it (design.md §5.8; `assets/calibration/ao29_pairs.json`).

use crate::error::PoseError;
use bodyhand_motion::canonical::HumanFrame;
use bodyhand_robot::Robot;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The robot side of a pair: floating base pose and joint angles by name (joints not
/// listed keep the default pose).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RobotPose {
    pub root_pos: [f64; 3],
    pub root_quat: [f64; 4],
    pub joints: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PosePair {
    pub name: String,
    pub human: HumanFrame,
    pub robot: RobotPose,
}

/// Both sides of every pair are authored in one world frame (Z-up, both facing +X).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PairSet {
    pub robot: String,
    /// Standing height of the human subject of the pairs (m).
    pub subject_height: f64,
    pub poses: Vec<PosePair>,
}

impl PairSet {
    pub fn load(path: &Path) -> Result<PairSet, crate::CalibError> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::CalibError::new(path, format!("cannot read: {e}")))?;
        let set: PairSet = serde_json::from_str(&text).map_err(|e| crate::CalibError::new(path, format!("invalid pair file: {e}")))?;
        if set.poses.is_empty() {
            return Err(crate::CalibError::new(path, "the pair file has no poses"));
        }
        for p in &set.poses {
            let finite = p.human.body_pos.iter().flatten().chain(p.human.body_quat.iter().flatten()).all(|v| v.is_finite())
                && p.robot.joints.values().all(|v| v.is_finite());
            if !finite {
                return Err(crate::CalibError::new(path, format!("pose '{}' has a non-finite value", p.name)));
            }
        }
        Ok(set)
    }
}

/// A robot pose evaluated by MuJoCo: world pose of every profile effector site.
pub struct RobotPoseFk {
    pub site_pos: Vec<Vector3<f64>>,
    pub site_rot: Vec<Matrix3<f64>>,
}

impl RobotPose {
    /// Full qpos for this pose (validated joint names).
    pub fn qpos(&self, robot: &Robot) -> Result<Vec<f64>, PoseError> {
        let mut q = robot.default_qpos.clone();
        let a = robot.root_qpos_adr;
        q[a..a + 3].copy_from_slice(&self.root_pos);
        let n = self.root_quat.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(n > 1e-9) {
            return Err(PoseError::ZeroRootQuat);
        }
        for k in 0..4 {
            q[a + 3 + k] = self.root_quat[k] / n;
        }
        for (name, &v) in &self.joints {
            let j = robot
                .body_joints
                .iter()
                .chain(&robot.hand_joints)
                .find(|j| &j.name == name)
                .ok_or_else(|| PoseError::UnknownJoint { joint: name.clone(), robot: robot.name.clone() })?;
            if v < j.range[0] - 1e-9 || v > j.range[1] + 1e-9 {
                return Err(PoseError::OutOfRange { joint: name.clone(), value: v, lo: j.range[0], hi: j.range[1] });
            }
            q[j.qpos_adr] = v;
        }
        Ok(q)
    }

    pub fn forward(&self, robot: &Robot) -> Result<RobotPoseFk, PoseError> {
        let q = self.qpos(robot)?;
        let mut d = robot.make_data();
        d.qpos_mut().copy_from_slice(&q);
        d.kinematics();
        let site_pos = robot.effectors.iter().map(|e| Vector3::from(d.site_xpos()[e.site_id])).collect();
        let site_rot = robot.effectors.iter().map(|e| crate::rotation::mat_from_mj(&d.site_xmat()[e.site_id])).collect();
        Ok(RobotPoseFk { site_pos, site_rot })
    }
}

impl RobotPoseFk {
    /// A canonical human frame whose calibrated effectors are this robot pose's own,
    /// seen through known morphology differences: root-relative positions divided by
    /// `stretch` (per human-root axis, the root upright) and the root height divided by
    /// `height_ratio`. Calibrating pairs made this way must recover `stretch`, zero
    /// offsets and `height_ratio` exactly — a self-check for a new robot profile.
    /// Canonical joints that are not effectors stay at the root.
    pub fn as_stretched_human(&self, robot: &Robot, stretch: [f64; 3], height_ratio: f64) -> HumanFrame {
        use bodyhand_motion::canonical::{body_joint_index, HandFrame};
        let root = robot.effectors.iter().position(|e| e.name == "root").expect("profiles used for calibration have a root effector");
        let rp = self.site_pos[root];
        let hroot = Vector3::new(rp.x / height_ratio, rp.y / height_ratio, rp.z / height_ratio);
        let mut f = HumanFrame {
            body_pos: [hroot.into(); 22],
            body_quat: [[1.0, 0.0, 0.0, 0.0]; 22],
            hands: [HandFrame { keypoints: [hroot.into(); 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] }; 2],
        };
        for (i, e) in robot.effectors.iter().enumerate() {
            let Some(j) = body_joint_index(&e.human_joint) else { continue };
            let rel = (self.site_pos[i] - rp).component_div(&Vector3::from(stretch));
            f.body_pos[j] = if i == root { hroot.into() } else { (hroot + rel).into() };
            f.body_quat[j] = crate::rotation::mat_to_quat(&self.site_rot[i]);
        }
        f
    }
}
