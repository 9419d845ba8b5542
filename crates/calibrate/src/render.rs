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
                // front view looks along -x: screen right is -y
                let proj = |v: &[f64; 3]| if side { (v[0], v[2]) } else { (-v[1], v[2]) };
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
