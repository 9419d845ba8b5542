//! Kinematic replay of a robot trajectory in MuJoCo: sole heights and positions from the
//! foot collision geoms (the feet's subtrees, collision geoms only, mesh soles from their
//! vertices), self-contacts between robot collision geoms (excluded body pairs aside),
//! and effector errors.

use crate::config::RobotParts;
use crate::error::CurateError;
use bodyhand_robot::geometry::{geom_lowest_z, subtree_collision_geoms};
use bodyhand_robot::mj::MjtObjBase;
use bodyhand_robot::mj::*;
use bodyhand_robot::physics::mat_to_quat;
use bodyhand_robot::Robot;
use std::sync::Arc;

/// One worker's MuJoCo state; rebuild one per thread.
pub struct Replay {
    model: Arc<MjModel>,
    data: MjData<Arc<MjModel>>,
    /// Per foot, its collision geoms.
    foot_geoms: Vec<Vec<usize>>,
    /// Body pairs (low, high) whose contacts are not self-collisions.
    excluded: Vec<(usize, usize)>,
}

/// Per foot and frame: the lowest point of the foot's collision geometry (z) and the
/// centre of its first geom (for speeds).
#[derive(Debug, Clone)]
pub struct FootTrace {
    pub low: Vec<Vec<f64>>,
    pub centre: Vec<Vec<[f64; 3]>>,
}

impl FootTrace {
    /// Speed of foot `k` at frame `f` (central differences), `horizontal` ignores z.
    pub fn speed(&self, k: usize, f: usize, fps: f64, horizontal: bool) -> f64 {
        let c = &self.centre[k];
        let n = c.len();
        if n < 2 {
            return 0.0;
        }
        let (a, b) = (f.saturating_sub(1), (f + 1).min(n - 1));
        let dt = (b - a) as f64 / fps;
        let d = [c[b][0] - c[a][0], c[b][1] - c[a][1], if horizontal { 0.0 } else { c[b][2] - c[a][2] }];
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() / dt
    }
}

impl Replay {
    pub fn new(robot: &Robot, parts: &RobotParts) -> Result<Replay, CurateError> {
        let model = robot.model.clone();
        let body = |name: &str| {
            model
                .name_to_id(MjtObjBase::mjOBJ_BODY, name)
                .ok_or_else(|| CurateError::UnknownBody { body: name.to_string(), robot: robot.name.clone() })
        };
        let feet: Vec<usize> = if parts.foot_bodies.is_empty() {
            robot.foot_bodies()
        } else {
            parts.foot_bodies.iter().map(|n| body(n)).collect::<Result<_, _>>()?
        };
        if feet.is_empty() {
            return Err(CurateError::NoFeet { robot: robot.name.clone() });
        }
        let mut foot_geoms = Vec::new();
        for b in feet {
            let geoms = subtree_collision_geoms(&model, b);
            if geoms.is_empty() {
                let name = model.id_to_name(MjtObjBase::mjOBJ_BODY, b).unwrap_or("?");
                return Err(CurateError::FootWithoutGeom { body: name.to_string(), robot: robot.name.clone() });
            }
            foot_geoms.push(geoms);
        }
        let mut excluded = robot.contacts.excluded_body_pairs.clone();
        for [a, b] in &parts.exclude_pairs {
            let (a, b) = (body(a)?, body(b)?);
            excluded.push((a.min(b), a.max(b)));
        }
        Ok(Replay { data: robot.make_data(), model, foot_geoms, excluded })
    }

    pub fn feet(&self) -> usize {
        self.foot_geoms.len()
    }

    fn set(&mut self, q: &[f64]) {
        self.data.qpos_mut().copy_from_slice(q);
        self.data.kinematics();
    }

    /// Sole heights and centres over a whole trajectory.
    pub fn foot_trace(&mut self, qpos: &[Vec<f64>]) -> FootTrace {
        let nf = self.feet();
        let mut tr = FootTrace { low: vec![Vec::with_capacity(qpos.len()); nf], centre: vec![Vec::with_capacity(qpos.len()); nf] };
        let (mut low, mut centre) = (vec![0.0; nf], vec![[0.0; 3]; nf]);
        for q in qpos {
            self.foot_sample(q, &mut low, &mut centre);
            for k in 0..nf {
                tr.low[k].push(low[k]);
                tr.centre[k].push(centre[k]);
            }
        }
        tr
    }

    /// One frame of [`FootTrace`] at pose `q`: per foot, the sole height and centre.
    pub fn foot_sample(&mut self, q: &[f64], low: &mut [f64], centre: &mut [[f64; 3]]) {
        self.set(q);
        for k in 0..self.feet() {
            let mut l = f64::INFINITY;
            for &g in &self.foot_geoms[k] {
                l = l.min(geom_lowest_z(&self.model, g, self.data.geom_xpos()[g], self.data.geom_xmat()[g]));
            }
            low[k] = l;
            centre[k] = self.data.geom_xpos()[self.foot_geoms[k][0]];
        }
    }

    /// Deepest penetration (m, ≥ 0) between two robot collision geoms at pose `q`; the
    /// floor and other world geoms are left out, so are the excluded body pairs, and
    /// MuJoCo's own filters (parent–child, excluded pairs, contype/conaffinity) apply.
    pub fn self_penetration(&mut self, q: &[f64]) -> f64 {
        self.set(q);
        self.data.collision();
        let bodies = self.model.geom_bodyid();
        let mut deepest = 0.0f64;
        for c in self.data.contact() {
            let (g1, g2) = (c.geom[0] as usize, c.geom[1] as usize);
            let (b1, b2) = (bodies[g1] as usize, bodies[g2] as usize);
            if b1 == 0 || b2 == 0 || self.excluded.contains(&(b1.min(b2), b1.max(b2))) {
                continue;
            }
            deepest = deepest.max(-c.dist);
        }
        deepest
    }

    /// Position (m) and orientation (rad) errors of `sites` against one frame's targets
    /// (`target_pos[k]`, `target_quat[k]` for site k), written into `pe` and `oe`.
    pub fn effector_errors(
        &mut self,
        q: &[f64],
        sites: &[usize],
        target_pos: &[[f64; 3]],
        target_quat: &[[f64; 4]],
        pe: &mut [f64],
        oe: &mut [f64],
    ) {
        self.set(q);
        for (k, &s) in sites.iter().enumerate() {
            let p = self.data.site_xpos()[s];
            let t = target_pos[k];
            pe[k] = ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2)).sqrt();
            let quat = mat_to_quat(&self.data.site_xmat()[s]);
            let tq = target_quat[k];
            let n = (tq.iter().map(|x| x * x).sum::<f64>()).sqrt().max(1e-12);
            let dot = (quat[0] * tq[0] + quat[1] * tq[1] + quat[2] * tq[2] + quat[3] * tq[3]).abs() / n;
            oe[k] = 2.0 * dot.min(1.0).acos();
        }
    }

    /// World positions of `sites` at pose `q`.
    pub fn site_positions(&mut self, q: &[f64], sites: &[usize], out: &mut [[f64; 3]]) {
        self.set(q);
        for (o, &s) in out.iter_mut().zip(sites) {
            *o = self.data.site_xpos()[s];
        }
    }
}
