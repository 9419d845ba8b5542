//! Whole-robot measurements: standing height, raw stepping speed, PD hold check.

use crate::Robot;
use std::time::Instant;

/// Height of the highest point of the robot's collision geometry above the floor
/// (z = 0) at the default pose.
pub fn standing_height(robot: &Robot) -> f64 {
    let d = robot.make_data();
    let m = &robot.model;
    let mut top = f64::NEG_INFINITY;
    for g in 0..m.ffi().ngeom as usize {
        if m.geom_bodyid()[g] == 0 {
            continue; // world geoms (the floor)
        }
        let p = d.geom_xpos()[g];
        let r = d.geom_xmat()[g];
        let ext = crate::geometry::primitive_half_height(m.geom_type()[g], m.geom_size()[g], &r).unwrap_or(m.geom_rbound()[g]);
        top = top.max(p[2] + ext);
    }
    top
}

/// Seconds per `mj_step` over `n` calls from the default pose (actuators holding it).
pub fn step_timing(robot: &Robot, n: usize) -> f64 {
    let mut d = robot.make_data();
    let t = Instant::now();
    for _ in 0..n {
        d.step();
    }
    t.elapsed().as_secs_f64() / n as f64
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct HoldCheck {
    pub seconds: f64,
    pub pelvis_start: [f64; 3],
    pub pelvis_end: [f64; 3],
    /// Distance between the start and end pelvis positions (m).
    pub pelvis_drift_m: f64,
    /// Lowest pelvis height reached, as a fraction of its start height.
    pub min_height_ratio: f64,
    pub stayed_standing: bool,
}

/// Holds the default pose with the PD actuators alone for `seconds` of simulated
/// time, no support, and reports how far the pelvis moved.
pub fn hold_pose_check(robot: &Robot, seconds: f64) -> HoldCheck {
    let mut d = robot.make_data();
    let mut ctrl = d.ctrl().to_vec();
    // Command the default pose on every profile joint (the keyframe's ctrl may be unset).
    for j in robot.body_joints.iter().chain(&robot.hand_joints) {
        ctrl[j.actuator_id] = j.default_pos;
    }
    d.ctrl_mut().copy_from_slice(&ctrl);
    let start = d.xpos()[robot.root_body];
    let dt = robot.model.opt().timestep;
    let steps = (seconds / dt).round() as usize;
    let mut min_z = start[2];
    for _ in 0..steps {
        d.step();
        min_z = min_z.min(d.xpos()[robot.root_body][2]);
    }
    let end = d.xpos()[robot.root_body];
    let drift = ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2) + (end[2] - start[2]).powi(2)).sqrt();
    let ratio = min_z / start[2];
    HoldCheck {
        seconds,
        pelvis_start: start,
        pelvis_end: end,
        pelvis_drift_m: drift,
        min_height_ratio: ratio,
        stayed_standing: ratio > 0.8 && drift < 0.05,
    }
}
