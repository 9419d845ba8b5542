//! Profile checks beyond loading (`bodyhand robot lint`).
//!
//! In: a loaded [`Robot`]. Out: one [`LintCheck`] per check, each passed or failed with
//! the figure behind it: the default pose against joint limits, feet on the floor in
//! the home pose, self-contacts in the home pose (the profile's excluded pairs aside),
//! and per hand the palm-frame conventions found by flexing the fingers (tips move to
//! +x, the palm normal; they lie toward +z, wrist → middle finger; y runs from the
//! outer fingers toward the index on a right hand and away from it on a left one, as the
//! human palm frame's knuckle line does) and fingertips beyond their distal joints.

use crate::geometry::{lowest_z, subtree_collision_geoms};
use crate::Robot;

#[derive(Debug, Clone, serde::Serialize)]
pub struct LintCheck {
    pub check: String,
    pub ok: bool,
    pub message: String,
}

fn check(name: impl Into<String>, ok: bool, message: impl Into<String>) -> LintCheck {
    LintCheck { check: name.into(), ok, message: message.into() }
}

/// Point of site `s` in the frame of site `frame` (data's current kinematics).
fn in_site_frame<M: mujoco_rs::wrappers::mj_model::traits::ModelType>(
    d: &mujoco_rs::prelude::MjData<M>,
    frame: usize,
    p: [f64; 3],
) -> [f64; 3] {
    let o = d.site_xpos()[frame];
    let r = d.site_xmat()[frame];
    let v = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
    [r[0] * v[0] + r[3] * v[1] + r[6] * v[2], r[1] * v[0] + r[4] * v[1] + r[7] * v[2], r[2] * v[0] + r[5] * v[1] + r[8] * v[2]]
}

pub fn lint(robot: &Robot) -> Vec<LintCheck> {
    let m = &robot.model;
    let mut out = Vec::new();
    let mut d = robot.make_data();

    // 1. default pose within limits (the loader refuses otherwise; the margin is shown)
    let mut tightest = (f64::INFINITY, String::new());
    for j in robot.body_joints.iter().chain(&robot.hand_joints) {
        let margin = (j.default_pos - j.range[0]).min(j.range[1] - j.default_pos);
        if margin < tightest.0 {
            tightest = (margin, j.name.clone());
        }
    }
    out.push(check(
        "default_pose_limits",
        tightest.0 >= 0.0,
        format!("every commanded joint is within its range; the closest to a limit is '{}' ({:.4})", tightest.1, tightest.0),
    ));

    // 2. feet on the floor
    let feet = robot.foot_bodies();
    if feet.is_empty() {
        out.push(check("feet_on_floor", false, "no effector has ground_contact = true"));
    }
    for b in feet {
        let name = m.id_to_name(mujoco_rs::wrappers::mj_model::MjtObjBase::mjOBJ_BODY, b).unwrap_or("?").to_string();
        let geoms = subtree_collision_geoms(m, b);
        if geoms.is_empty() {
            out.push(check(format!("feet_on_floor:{name}"), false, format!("foot body '{name}' has no collision geom")));
            continue;
        }
        let z = lowest_z(m, &d, &geoms);
        out.push(check(
            format!("feet_on_floor:{name}"),
            z.abs() <= 0.005,
            format!("the sole of '{name}' is at z = {:+.1} mm in the home pose (limit 5 mm; default_root_height moves it)", z * 1e3),
        ));
    }

    // 3. home-pose self-contacts
    d.collision();
    let mut touching = Vec::new();
    for (b1, b2, depth) in crate::physics::self_penetrations(m, &d) {
        if robot.contacts.excludes(b1, b2) {
            continue;
        }
        let n = |b: usize| m.id_to_name(mujoco_rs::wrappers::mj_model::MjtObjBase::mjOBJ_BODY, b).unwrap_or("?").to_string();
        let pair = format!("{}/{} ({:.1} mm)", n(b1), n(b2), depth * 1e3);
        if !touching.contains(&pair) {
            touching.push(pair);
        }
    }
    out.push(check(
        "home_self_contacts",
        touching.is_empty(),
        if touching.is_empty() {
            "no robot collision geoms touch in the home pose".to_string()
        } else {
            format!("touching in the home pose (add to [contacts] exclude_pairs if by design): {}", touching.join(", "))
        },
    ));

    // 4. hands: flex the fingers and read the motion in the palm frame
    for h in &robot.hands {
        let side = &h.side;
        let joints = &robot.hand_joints[h.joints.clone()];
        let mut base = robot.make_data();
        base.kinematics();
        let tip_sites: Vec<usize> = h.tips().into_iter().map(|(_, s)| s).collect();
        let tips0: Vec<[f64; 3]> = tip_sites.iter().map(|&s| in_site_frame(&base, h.palm_site, base.site_xpos()[s])).collect();
        let wrist = in_site_frame(&base, h.palm_site, base.site_xpos()[h.wrist_site]);
        let mut q = robot.default_qpos.clone();
        for j in joints {
            // flexion is toward the range's larger side
            let [lo, hi] = j.range;
            let v = j.default_pos;
            q[j.qpos_adr] = if hi - v >= v - lo { v + 0.4 * (hi - v) } else { v - 0.4 * (v - lo) };
        }
        let mut flex = robot.make_data();
        flex.qpos_mut().copy_from_slice(&q);
        flex.kinematics();
        // the palm frame is rigid in the hand; read flexed tips in the unflexed palm frame
        let tips1: Vec<[f64; 3]> = tip_sites.iter().map(|&s| in_site_frame(&flex, h.palm_site, flex.site_xpos()[s])).collect();
        let non_thumb: Vec<usize> = (0..h.fingers.len()).filter(|&k| h.fingers[k] != 0).collect();
        let mean_dx = non_thumb.iter().map(|&k| tips1[k][0] - tips0[k][0]).sum::<f64>() / non_thumb.len().max(1) as f64;
        out.push(check(
            format!("palm_normal:{side}"),
            mean_dx > 0.0,
            format!("flexing the {side} fingers moves their tips {:+.1} mm along the palm x axis (the palm normal must point where fingers curl)", mean_dx * 1e3),
        ));
        let mean_z = non_thumb.iter().map(|&k| tips0[k][2] - wrist[2]).sum::<f64>() / non_thumb.len().max(1) as f64;
        out.push(check(
            format!("palm_z:{side}"),
            mean_z > 0.0,
            format!(
                "the {side} fingertips lie {:+.1} mm from the wrist along the palm z axis (z points wrist -> middle finger)",
                mean_z * 1e3
            ),
        ));
        // the knuckle line: y runs little -> index on a right hand, index -> little on a left one
        if let (Some(i), Some(o)) = (h.fingers.iter().position(|&f| f == 1), h.fingers.iter().rposition(|&f| f > 1)) {
            let dy = tips0[i][1] - tips0[o][1];
            let want_positive = side == "right";
            out.push(check(
                format!("palm_y:{side}"),
                if want_positive { dy > 0.0 } else { dy < 0.0 },
                format!(
                    "the {side} index tip is {:+.1} mm along the palm y axis from the {} tip (y runs toward the index finger on a right hand, away from it on a left one)",
                    dy * 1e3,
                    crate::FINGER_NAMES[h.fingers[o]]
                ),
            ));
        }
        // tips beyond their distal joints (frames at the far ends of the distal bodies)
        let mut short = Vec::new();
        for (k, &s) in tip_sites.iter().enumerate() {
            let b = m.site_bodyid()[s] as usize;
            let jadr = m.body_jntadr()[b];
            if jadr < 0 {
                continue;
            }
            let anchor = base.xanchor()[jadr as usize];
            let dw = |p: [f64; 3]| {
                let w = base.site_xpos()[h.wrist_site];
                ((p[0] - w[0]).powi(2) + (p[1] - w[1]).powi(2) + (p[2] - w[2]).powi(2)).sqrt()
            };
            if dw(base.site_xpos()[s]) <= dw(anchor) + 1e-3 {
                short.push(crate::FINGER_NAMES[h.fingers[k]]);
            }
        }
        out.push(check(
            format!("fingertips:{side}"),
            short.is_empty(),
            if short.is_empty() {
                format!("every {side} fingertip lies beyond its distal joint")
            } else {
                format!("{side} fingertips {} lie no farther from the wrist than their distal joints", short.join(", "))
            },
        ));
    }
    out
}
