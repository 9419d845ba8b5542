//! Geometry queries every stage shares: which geoms collide (contype or conaffinity
//! nonzero; visual meshes do not), a geom's lowest world point (mesh vertices for
//! meshes, not their bounding spheres), and the collision geoms of a body's subtree.

use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::MjtGeomBase;

/// True for geoms that take part in contacts.
pub fn is_collision_geom(m: &MjModel, g: usize) -> bool {
    m.geom_contype()[g] != 0 || m.geom_conaffinity()[g] != 0
}

/// Half the vertical extent of a primitive geom (sphere, capsule, cylinder, box,
/// ellipsoid) of MuJoCo size `s` at world orientation `r` (row-major; row 2 gives the world
/// z of each local axis); None for meshes and other types.
pub fn primitive_half_height(ty: MjtGeomBase, s: [f64; 3], r: &[f64; 9]) -> Option<f64> {
    Some(match ty {
        MjtGeomBase::mjGEOM_SPHERE => s[0],
        MjtGeomBase::mjGEOM_CAPSULE => s[0] + s[1] * r[8].abs(),
        MjtGeomBase::mjGEOM_CYLINDER => s[0] * (1.0 - r[8] * r[8]).max(0.0).sqrt() + s[1] * r[8].abs(),
        MjtGeomBase::mjGEOM_BOX => s[0] * r[6].abs() + s[1] * r[7].abs() + s[2] * r[8].abs(),
        MjtGeomBase::mjGEOM_ELLIPSOID => ((s[0] * r[6]).powi(2) + (s[1] * r[7]).powi(2) + (s[2] * r[8]).powi(2)).sqrt(),
        _ => return None,
    })
}

/// Lowest world z of geom `g` at world pose (`pos`, row-major `xmat`).
pub fn geom_lowest_z(m: &MjModel, g: usize, pos: [f64; 3], r: [f64; 9]) -> f64 {
    if let Some(ext) = primitive_half_height(m.geom_type()[g], m.geom_size()[g], &r) {
        return pos[2] - ext;
    }
    if m.geom_type()[g] == MjtGeomBase::mjGEOM_MESH {
        let mesh = m.geom_dataid()[g];
        if mesh < 0 {
            return pos[2] - m.geom_rbound()[g];
        }
        let (adr, num) = (m.mesh_vertadr()[mesh as usize] as usize, m.mesh_vertnum()[mesh as usize] as usize);
        // compiled mesh vertices are in the geom frame
        let low = m.mesh_vert()[adr..adr + num]
            .iter()
            .map(|v| r[6] * v[0] as f64 + r[7] * v[1] as f64 + r[8] * v[2] as f64)
            .fold(f64::INFINITY, f64::min);
        return pos[2] + low;
    }
    pos[2] - m.geom_rbound()[g]
}

/// Bodies of the subtree rooted at `body` (itself first).
pub fn subtree_bodies(m: &MjModel, body: usize) -> Vec<usize> {
    let mut out = vec![body];
    for b in body + 1..m.ffi().nbody as usize {
        // bodies are numbered depth-first, so a subtree is contiguous
        let mut p = m.body_parentid()[b] as usize;
        while p > body {
            p = m.body_parentid()[p] as usize;
        }
        if p == body {
            out.push(b);
        } else {
            break;
        }
    }
    out
}

/// Collision geoms of `body`'s subtree.
pub fn subtree_collision_geoms(m: &MjModel, body: usize) -> Vec<usize> {
    let bodies = subtree_bodies(m, body);
    (0..m.ffi().ngeom as usize).filter(|&g| bodies.contains(&(m.geom_bodyid()[g] as usize)) && is_collision_geom(m, g)).collect()
}

/// Lowest world z over `geoms` in `d`'s current kinematics.
pub fn lowest_z<M: mujoco_rs::wrappers::mj_model::traits::ModelType>(m: &MjModel, d: &MjData<M>, geoms: &[usize]) -> f64 {
    geoms.iter().map(|&g| geom_lowest_z(m, g, d.geom_xpos()[g], d.geom_xmat()[g])).fold(f64::INFINITY, f64::min)
}
