//! Side-by-side pictures of each paired pose (front and side views of the human
//! skeleton and of the robot's bodies), so a person can check the pairing.

use crate::error::RenderError;
use crate::pairs::PairSet;
use bodyhand_motion::canonical::{BODY_PARENTS, FINGERTIPS};
use bodyhand_robot::Robot;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

type Seg = ([f64; 3], [f64; 3]);

fn human_segments(f: &bodyhand_motion::canonical::HumanFrame) -> Vec<Seg> {
    let mut s: Vec<Seg> = BODY_PARENTS.iter().enumerate().filter_map(|(j, p)| p.map(|p| (f.body_pos[p], f.body_pos[j]))).collect();
    for h in &f.hands {
        for &t in &FINGERTIPS {
            for k in t - 3..t {
                let a = if k == t - 3 { 0 } else { k };
                s.push((h.keypoints[a], h.keypoints[k + 1]));
            }
        }
    }
    s
}

fn robot_segments(robot: &Robot, qpos: &[f64]) -> Vec<Seg> {
    let mut d = robot.make_data();
    d.qpos_mut().copy_from_slice(qpos);
    d.kinematics();
    let m = &robot.model;
    let mut s = Vec::new();
    for b in 2..m.ffi().nbody as usize {
        let p = m.body_parentid()[b] as usize;
        if p >= 1 {
            s.push((d.xpos()[p], d.xpos()[b]));
        }
    }
    for site in 0..m.ffi().nsite as usize {
        let b = m.site_bodyid()[site] as usize;
        s.push((d.xpos()[b], d.site_xpos()[site]));
    }
    s
}

/// Writes `DIR/<pose>.png` for every pair; returns the files written.
pub fn render_pairs(robot: &Robot, pairs: &PairSet, dir: &Path) -> Result<Vec<PathBuf>, RenderError> {
    std::fs::create_dir_all(dir).map_err(|source| RenderError::Write { path: dir.to_path_buf(), source })?;
    let mut files = Vec::new();
    for p in &pairs.poses {
        let q = p.robot.qpos(robot).map_err(|source| RenderError::Pose { pair: p.name.clone(), source })?;
        let views =
            [("human", human_segments(&p.human), RGBColor(200, 60, 40)), ("robot", robot_segments(robot, &q), RGBColor(40, 90, 200))];
        let path = dir.join(format!("{}.png", p.name.replace(['/', ' '], "_")));
        let tmp = dir.join(format!(".tmp-{}.png", p.name.replace(['/', ' '], "_")));
        let draw = |e: &dyn std::fmt::Display| RenderError::Draw { path: path.clone(), message: e.to_string() };
        {
            let root = BitMapBackend::new(&tmp, (1200, 640)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| draw(&e))?;
            let root = root
                .titled(&format!("pair '{}': human (red) and robot (blue), front and side views", p.name), ("sans-serif", 22))
                .map_err(|e| draw(&e))?;
            let panels = root.split_evenly((1, 4));
            for (k, area) in panels.iter().enumerate() {
                let (who, segs, color) = &views[k / 2];
                let side = k % 2 == 1;
                let title = format!("{who} {}", if side { "side (x-z)" } else { "front (y-z)" });
                let mut chart = ChartBuilder::on(area)
                    .caption(title, ("sans-serif", 16))
                    .margin(8)
                    .x_label_area_size(24)
                    .y_label_area_size(32)
                    .build_cartesian_2d(-1.0f64..1.0, -0.05f64..2.1)
                    .map_err(|e| draw(&e))?;
                chart.configure_mesh().x_labels(5).y_labels(6).draw().map_err(|e| draw(&e))?;
                // front view: the viewer stands at +x facing the subject, so the subject's
                // left (+y) is on screen right, as in the strips
                let proj = |v: &[f64; 3]| if side { (v[0], v[2]) } else { (v[1], v[2]) };
                for (a, b) in segs {
                    chart.draw_series(LineSeries::new([proj(a), proj(b)], color.stroke_width(2))).map_err(|e| draw(&e))?;
                }
            }
            root.present().map_err(|e| draw(&e))?;
        }
        std::fs::rename(&tmp, &path).map_err(|source| RenderError::Write { path: path.clone(), source })?;
        files.push(path);
    }
    Ok(files)
}

/// One column of a strip: a moment of a clip, the human there and the robot's qpos.
pub struct StripFrame<'a> {
    pub time_s: f64,
    pub human: &'a bodyhand_motion::canonical::HumanFrame,
    pub qpos: &'a [f64],
}

/// Yaw (rad) of a (w, x, y, z) quaternion's x axis about world z.
fn yaw(q: [f64; 4]) -> f64 {
    let [w, x, y, z] = q;
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// Segments relative to a root: shifted so the root is over the origin and turned so
/// the root faces +x, which keeps a walking or turning subject in view, front and side.
fn facing_root(segs: &[Seg], root: [f64; 3], heading: f64) -> Vec<Seg> {
    let (s, c) = heading.sin_cos();
    let f = |p: &[f64; 3]| {
        let (dx, dy) = (p[0] - root[0], p[1] - root[1]);
        [c * dx + s * dy, -s * dx + c * dy, p[2]]
    };
    segs.iter().map(|(a, b)| (f(a), f(b))).collect()
}

/// A picture of a retargeted clip: one column per frame, the front view (looking at the
/// subject's face) in the top row and the side view (subject facing right) below; in each
/// cell the human skeleton (red, left) beside the robot (blue, right) as MuJoCo's
/// forward kinematics places its bodies. Each is drawn relative to its own root and
/// heading; heights are world heights above the floor (grey line).
pub fn render_strip(robot: &Robot, title: &str, frames: &[StripFrame], path: &Path) -> Result<(), RenderError> {
    let fail = |m: String| RenderError::Draw { path: path.to_path_buf(), message: m };
    if frames.is_empty() {
        return Err(RenderError::NoFrames { path: path.to_path_buf() });
    }
    let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "strip.png".into());
    let tmp = path.with_file_name(format!(".tmp-{name}"));
    let root_site = robot.effector("root").map(|e| e.site_id);
    let cells: Vec<(Vec<Seg>, Vec<Seg>)> = frames
        .iter()
        .map(|f| {
            let h = facing_root(&human_segments(f.human), f.human.body_pos[0], yaw(f.human.body_quat[0]));
            let a = robot.root_qpos_adr;
            let rq = [f.qpos[a + 3], f.qpos[a + 4], f.qpos[a + 5], f.qpos[a + 6]];
            let mut d = robot.make_data();
            d.qpos_mut().copy_from_slice(f.qpos);
            d.kinematics();
            let root = root_site.map(|s| d.site_xpos()[s]).unwrap_or([f.qpos[a], f.qpos[a + 1], f.qpos[a + 2]]);
            (h, facing_root(&robot_segments(robot, f.qpos), root, yaw(rq)))
        })
        .collect();
    let (cols, cell_w, cell_h) = (frames.len() as u32, 340u32, 340u32);
    {
        let area = BitMapBackend::new(&tmp, (cols * cell_w, 2 * cell_h + 40)).into_drawing_area();
        area.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let area = area.titled(title, ("sans-serif", 20)).map_err(|e| fail(e.to_string()))?;
        let panels = area.split_evenly((2, frames.len()));
        let (red, blue) = (RGBColor(200, 60, 40), RGBColor(40, 90, 200));
        for (k, panel) in panels.iter().enumerate() {
            let (side, col) = (k / frames.len() == 1, k % frames.len());
            let (human, robot_segs) = &cells[col];
            let caption = format!("t = {:.2} s, {}", frames[col].time_s, if side { "side" } else { "front" });
            let mut chart = ChartBuilder::on(panel)
                .caption(caption, ("sans-serif", 15))
                .margin(6)
                .x_label_area_size(18)
                .y_label_area_size(30)
                .build_cartesian_2d(-1.5f64..1.5, -0.05f64..2.1)
                .map_err(|e| fail(e.to_string()))?;
            chart.configure_mesh().x_labels(3).y_labels(5).disable_x_mesh().draw().map_err(|e| fail(e.to_string()))?;
            chart.draw_series(LineSeries::new([(-1.5, 0.0), (1.5, 0.0)], RGBColor(150, 150, 150))).map_err(|e| fail(e.to_string()))?;
            // front: the viewer faces the subject (subject's left on screen right); side:
            // the subject faces screen right.
            let proj = |v: &[f64; 3], dx: f64| if side { (v[0] + dx, v[2]) } else { (v[1] + dx, v[2]) };
            for (segs, color, dx) in [(human, red, -0.75), (robot_segs, blue, 0.75)] {
                for (a, b) in segs {
                    chart
                        .draw_series(LineSeries::new([proj(a, dx), proj(b, dx)], color.stroke_width(2)))
                        .map_err(|e| fail(e.to_string()))?;
                }
            }
        }
        area.present().map_err(|e| fail(e.to_string()))?;
    }
    std::fs::rename(&tmp, path).map_err(|source| RenderError::Write { path: path.to_path_buf(), source })
}
