//! Exporters for downstream trackers: BeyondMimic-style motion `.npz` and a
//! SOMA-retargeter-style CSV.

use crate::clip::RetargetedClip;
use bodyhand_fileio::npz::NpzOut;
use bodyhand_robot::Robot;
use std::path::Path;

/// BeyondMimic motion file at 50 Hz: `fps`, `joint_pos`/`joint_vel` (T×J, the profile's
/// body joints in order), `body_pos_w`/`body_quat_w`/`body_lin_vel_w`/`body_ang_vel_w`
/// (T×B×·, every MuJoCo body but the world, in model order; velocities by central
/// differences). Joint and body names are in `joint_names` / `body_names` (UTF-8,
/// newline-separated).
pub fn export_beyondmimic(robot: &Robot, clip: &RetargetedClip, path: &Path) -> std::io::Result<()> {
    let q = &clip.qpos_50hz;
    let t = q.len();
    let fps = bodyhand_motion::timing::CONTROL_HZ;
    let dt = 1.0 / fps;
    let nb = robot.model.ffi().nbody as usize - 1;
    let nj = robot.body_joints.len();
    let mut d = robot.make_data();
    let mut bpos = vec![[0.0; 3]; t * nb];
    let mut bquat = vec![[0.0; 4]; t * nb];
    for (f, qf) in q.iter().enumerate() {
        d.qpos_mut().copy_from_slice(qf);
        d.kinematics();
        for b in 0..nb {
            bpos[f * nb + b] = d.xpos()[b + 1];
            bquat[f * nb + b] = d.xquat()[b + 1];
        }
    }
    let span = |f: usize| (f.saturating_sub(1), (f + 1).min(t.saturating_sub(1)));
    let mut jpos = Vec::with_capacity(t * nj);
    let mut jvel = Vec::with_capacity(t * nj);
    let mut lin = Vec::with_capacity(t * nb * 3);
    let mut ang = Vec::with_capacity(t * nb * 3);
    for f in 0..t {
        let (a, b) = span(f);
        let h = ((b - a) as f64 * dt).max(dt);
        for j in &robot.body_joints {
            jpos.push(q[f][j.qpos_adr]);
            jvel.push(if b > a { (q[b][j.qpos_adr] - q[a][j.qpos_adr]) / h } else { 0.0 });
        }
        for k in 0..nb {
            let (pa, pb) = (bpos[a * nb + k], bpos[b * nb + k]);
            for c in 0..3 {
                lin.push(if b > a { (pb[c] - pa[c]) / h } else { 0.0 });
            }
            // ω = 2·vec(q_b ⊗ q_a⁻¹)/h in the world frame
            let (qa, qb) = (bquat[a * nb + k], bquat[b * nb + k]);
            let qa_inv = [qa[0], -qa[1], -qa[2], -qa[3]];
            let mut r = [
                qb[0] * qa_inv[0] - qb[1] * qa_inv[1] - qb[2] * qa_inv[2] - qb[3] * qa_inv[3],
                qb[0] * qa_inv[1] + qb[1] * qa_inv[0] + qb[2] * qa_inv[3] - qb[3] * qa_inv[2],
                qb[0] * qa_inv[2] - qb[1] * qa_inv[3] + qb[2] * qa_inv[0] + qb[3] * qa_inv[1],
                qb[0] * qa_inv[3] + qb[1] * qa_inv[2] - qb[2] * qa_inv[1] + qb[3] * qa_inv[0],
            ];
            if r[0] < 0.0 {
                r.iter_mut().for_each(|v| *v = -*v);
            }
            for c in 1..4 {
                ang.push(if b > a { 2.0 * r[c] / h } else { 0.0 });
            }
        }
    }
    let body_names: Vec<String> =
        (1..=nb).map(|b| robot.model.id_to_name(bodyhand_robot::mj::MjtObjBase::mjOBJ_BODY, b).unwrap_or("").to_string()).collect();
    let joint_names: Vec<&str> = robot.body_joints.iter().map(|j| j.name.as_str()).collect();
    let mut out = NpzOut::new();
    out.f64("fps", &[1], vec![fps])
        .f64("joint_pos", &[t, nj], jpos)
        .f64("joint_vel", &[t, nj], jvel)
        .f64("body_pos_w", &[t, nb, 3], bpos.into_iter().flatten().collect())
        .f64("body_quat_w", &[t, nb, 4], bquat.into_iter().flatten().collect())
        .f64("body_lin_vel_w", &[t, nb, 3], lin)
        .f64("body_ang_vel_w", &[t, nb, 3], ang)
        .bytes("joint_names", joint_names.join("\n").into_bytes())
        .bytes("body_names", body_names.join("\n").into_bytes());
    out.write_atomic(path)
}

/// SOMA-retargeter-style CSV at the source fps: frame, time, root position and
/// quaternion (w,x,y,z), then every body joint by name (rad).
pub fn export_soma_csv(robot: &Robot, clip: &RetargetedClip, path: &Path) -> std::io::Result<()> {
    use std::fmt::Write;
    let mut s = String::from("frame,time,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz");
    for j in &robot.body_joints {
        s.push(',');
        s.push_str(&j.name);
    }
    s.push('\n');
    let a = robot.root_qpos_adr;
    for (f, q) in clip.qpos.iter().enumerate() {
        let _ = write!(s, "{f},{:.6}", f as f64 / clip.meta.fps);
        for v in &q[a..a + 7] {
            let _ = write!(s, ",{v:.7}");
        }
        for j in &robot.body_joints {
            let _ = write!(s, ",{:.7}", q[j.qpos_adr]);
        }
        s.push('\n');
    }
    bodyhand_fileio::write_atomic(path, s.as_bytes())
}
