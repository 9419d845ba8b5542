//! A frame-by-frame trace of one episode, as CSV: what the termination tests see
//! (root error, its along/across-track split in the reference's heading, distal height
//! errors, tilt) and how fast robot and reference move, so a failing walk shows whether
//! the robot lags, leads or drifts aside before the test ends it.
//!
//! In: a [`PlantEnv`] after its reset and after every step (`eval::run_episode`'s
//! `observe`). Out: one row per call; [`EpisodeTrace::csv`] writes the rows with a header.

use crate::config::{TerminationCause, TerminationErrors};
use crate::env::PlantEnv;
use crate::geometry::V3;
use crate::pushes::Kick;
use crate::reward::CONTROL_DT;
use std::fmt::Write;

/// Columns of [`EpisodeTrace::csv`], in order.
pub const COLUMNS: [&str; 21] = [
    "condition",
    "frame",
    "time_s",
    "root_x",
    "root_y",
    "root_z",
    "ref_root_x",
    "ref_root_y",
    "ref_root_z",
    "root_err_m",
    "along_track_m",
    "cross_track_m",
    "root_height_err_m",
    "distal_height_err_m",
    "tilt_deg",
    "speed_m_s",
    "ref_speed_m_s",
    "push_m_s",
    "root_limit_m",
    "distal_limit_m",
    "termination",
];

/// One frame of the trace.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceRow {
    pub frame: usize,
    pub root: V3,
    pub ref_root: V3,
    /// Root error, and its horizontal part along the reference root's heading (positive:
    /// the robot is ahead) and across it (positive: to the reference's left).
    pub root_err: f64,
    pub along: f64,
    pub cross: f64,
    pub root_height_err: f64,
    /// The largest of head, wrists and ankles.
    pub distal_height_err: f64,
    /// Angle between the robot's and the reference's root up axes.
    pub tilt_deg: f64,
    /// Horizontal root speeds (robot: its measured velocity; reference: the frame
    /// difference).
    pub speed: f64,
    pub ref_speed: f64,
    /// Horizontal size of the root kick (`eval --pushes`) applied just before this
    /// frame's step; 0 without one.
    pub push: f64,
    pub termination: Option<TerminationCause>,
}

/// The rows of one or more episodes, each tagged with its condition.
#[derive(Debug, Clone, Default)]
pub struct EpisodeTrace {
    /// Condition names; each row holds the index of its own.
    conditions: Vec<String>,
    rows: Vec<(usize, TraceRow)>,
    root_limit: f64,
    distal_limit: f64,
}

impl TraceRow {
    pub fn of(env: &PlantEnv, kick: Option<&Kick>) -> TraceRow {
        let t = env.t;
        let reference = &env.reference.geometry;
        let (robot, goal) = (&env.robot_geometry, &reference[t]);
        let d = crate::geometry::sub(robot.root_pos, goal.root_pos);
        // Heading of the reference root: its x axis projected on the floor.
        let (fx, fy) = (goal.root_rot[(0, 0)], goal.root_rot[(1, 0)]);
        let n = fx.hypot(fy).max(1e-9);
        let (fx, fy) = (fx / n, fy / n);
        let up = |m: &crate::geometry::Mat3| m.column(2).into_owned();
        let errors = TerminationErrors::of(robot, goal);
        let prev = &reference[t.saturating_sub(1)];
        let ref_speed =
            if t == 0 { 0.0 } else { (goal.root_pos[0] - prev.root_pos[0]).hypot(goal.root_pos[1] - prev.root_pos[1]) / CONTROL_DT };
        let qvel = env.sim.qvel();
        let v = env.model.robot.root_dof_adr;
        TraceRow {
            frame: t,
            root: robot.root_pos,
            ref_root: goal.root_pos,
            root_err: errors.root,
            along: d[0] * fx + d[1] * fy,
            cross: -d[0] * fy + d[1] * fx,
            root_height_err: errors.root_height,
            distal_height_err: errors.distal_height,
            tilt_deg: up(&robot.root_rot).angle(&up(&goal.root_rot)).to_degrees(),
            speed: qvel[v].hypot(qvel[v + 1]),
            ref_speed,
            push: kick.map_or(0.0, Kick::horizontal_size),
            termination: env.termination,
        }
    }
}

impl EpisodeTrace {
    /// An empty trace for `env`'s robot (its termination limits go in every row).
    pub fn new(env: &PlantEnv) -> EpisodeTrace {
        let (cfg, h) = (&env.model.cfg.termination, env.model.height);
        EpisodeTrace {
            conditions: Vec::new(),
            rows: Vec::new(),
            root_limit: cfg.root_error_per_height * h,
            distal_limit: cfg.distal_height_error_per_height * h,
        }
    }

    pub fn push(&mut self, condition: &str, env: &PlantEnv, kick: Option<&Kick>) {
        if self.conditions.last().is_none_or(|c| c != condition) {
            self.conditions.push(condition.to_string());
        }
        self.rows.push((self.conditions.len() - 1, TraceRow::of(env, kick)));
    }

    /// (condition, row) in the order they were pushed.
    pub fn rows(&self) -> impl Iterator<Item = (&str, &TraceRow)> {
        self.rows.iter().map(|(c, r)| (self.conditions[*c].as_str(), r))
    }

    /// The trace as CSV text, header first.
    pub fn csv(&self) -> String {
        let mut s = COLUMNS.join(",");
        s.push('\n');
        for (c, r) in self.rows() {
            let cause =
                r.termination.map(|c| serde_json::to_value(c).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default());
            let _ = writeln!(
                s,
                "{c},{},{:.2},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.2},{:.3},{:.3},{:.3},{:.4},{:.4},{}",
                r.frame,
                r.frame as f64 * CONTROL_DT,
                r.root[0],
                r.root[1],
                r.root[2],
                r.ref_root[0],
                r.ref_root[1],
                r.ref_root[2],
                r.root_err,
                r.along,
                r.cross,
                r.root_height_err,
                r.distal_height_err,
                r.tilt_deg,
                r.speed,
                r.ref_speed,
                r.push,
                self.root_limit,
                self.distal_limit,
                cause.unwrap_or_default()
            );
        }
        s
    }
}
