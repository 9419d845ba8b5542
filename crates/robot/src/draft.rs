//! Drafting a robot profile from an MJCF (`bodyhand robot init`).
//!
//! In: an MJCF path (the robot or a scene including it) and where the profile will be
//! written. Out: the profile TOML text, a hand-retargeting config when the robot has
//! hands, and two lists for the user: what was guessed and what must be confirmed.
//!
//! Everything is read from the kinematic tree at the home pose, never from fixed
//! names: the feet are the lowest collision bodies on each side, the legs the chains
//! from where the feet's chains meet down to them, the arms the chains from where the
//! left and right non-leg leaves meet down to each side's hand root (the lowest body
//! common to that side's leaves), the hand the joints below it (one finger per child
//! subtree with joints), the waist the joints above the arms' branch point and the
//! head the remaining central joints. Names only settle which finger is which when
//! they say so (thumb, index, middle, ring, little/pinky).

use crate::geometry::{geom_lowest_z, is_collision_geom, subtree_bodies};
use crate::robot::RobotError;
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::{MjtGeomBase, MjtObjBase};
use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

/// A drafted profile.
#[derive(Debug, Clone)]
pub struct Draft {
    pub profile_toml: String,
    /// Hand-retargeting config to write next to the profile (robots with hands).
    pub hands_toml: Option<String>,
    /// What the draft guessed (informational).
    pub guessed: Vec<String>,
    /// What the user must check in the drafted profile before use.
    pub confirm: Vec<String>,
    pub body_dofs: usize,
    pub hand_dofs: usize,
    pub fingers_per_hand: usize,
}

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
fn unit(a: V3) -> V3 {
    scale(a, 1.0 / norm(a).max(1e-12))
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
/// v in the frame of row-major rotation `r` at `p`.
fn to_local(p: V3, r: &[f64; 9], x: V3) -> V3 {
    let d = sub(x, p);
    [r[0] * d[0] + r[3] * d[1] + r[6] * d[2], r[1] * d[0] + r[4] * d[1] + r[7] * d[2], r[2] * d[0] + r[5] * d[1] + r[8] * d[2]]
}

/// Rotation matrix (rows as given) to a unit quaternion (w, x, y, z).
fn mat_to_quat(m: [[f64; 3]; 3]) -> [f64; 4] {
    crate::physics::mat_to_quat(&[m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2]])
}

fn fmt_v(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{:.4}", if x.abs() < 5e-5 { 0.0 } else { *x })).collect();
    format!("[{}]", parts.join(", "))
}

/// `target` relative to directory `from` (both made absolute).
pub fn relative_path(target: &Path, from: &Path) -> PathBuf {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| std::env::current_dir().unwrap_or_default().join(p));
    let (t, f) = (abs(target), abs(from));
    let (tc, fc): (Vec<Component>, Vec<Component>) = (t.components().collect(), f.components().collect());
    let common = tc.iter().zip(&fc).take_while(|(a, b)| a == b).count();
    let mut out = PathBuf::new();
    for _ in common..fc.len() {
        out.push("..");
    }
    for c in &tc[common..] {
        out.push(c.as_os_str());
    }
    out
}

struct Tree<'a> {
    m: &'a MjModel,
    d: MjData<Arc<MjModel>>,
}

impl Tree<'_> {
    fn parent(&self, b: usize) -> usize {
        self.m.body_parentid()[b] as usize
    }
    fn ancestors(&self, mut b: usize) -> Vec<usize> {
        let mut v = vec![b];
        while b != 0 {
            b = self.parent(b);
            v.push(b);
        }
        v
    }
    fn lca(&self, bodies: &[usize]) -> usize {
        let mut common = self.ancestors(bodies[0]);
        for &b in &bodies[1..] {
            let a = self.ancestors(b);
            common.retain(|x| a.contains(x));
        }
        common[0]
    }
    fn children(&self, b: usize) -> Vec<usize> {
        (1..self.m.ffi().nbody as usize).filter(|&c| c != b && self.parent(c) == b).collect()
    }
    fn name(&self, ty: MjtObjBase, id: usize) -> String {
        self.m.id_to_name(ty, id).unwrap_or("").to_string()
    }
    fn body(&self, b: usize) -> String {
        self.name(MjtObjBase::mjOBJ_BODY, b)
    }
    fn joints_of(&self, b: usize) -> std::ops::Range<usize> {
        let a = self.m.body_jntadr()[b].max(0) as usize;
        a..a + self.m.body_jntnum()[b] as usize
    }
    fn xpos(&self, b: usize) -> V3 {
        self.d.xpos()[b]
    }
    /// Farthest extent of body `b`'s geoms along `dir` from the body origin, as a point
    /// on the line through the origin along `dir`.
    fn far_end(&self, b: usize, dir: V3) -> V3 {
        let o = self.xpos(b);
        let mut best = 0.0f64;
        for g in (0..self.m.ffi().ngeom as usize).filter(|&g| self.m.geom_bodyid()[g] as usize == b) {
            let p = self.d.geom_xpos()[g];
            let r = self.d.geom_xmat()[g];
            let reach = if self.m.geom_type()[g] == MjtGeomBase::mjGEOM_MESH && self.m.geom_dataid()[g] >= 0 {
                let mesh = self.m.geom_dataid()[g] as usize;
                let (adr, num) = (self.m.mesh_vertadr()[mesh] as usize, self.m.mesh_vertnum()[mesh] as usize);
                self.m.mesh_vert()[adr..adr + num]
                    .iter()
                    .map(|v| {
                        let v = [v[0] as f64, v[1] as f64, v[2] as f64];
                        let w = [
                            p[0] + r[0] * v[0] + r[1] * v[1] + r[2] * v[2],
                            p[1] + r[3] * v[0] + r[4] * v[1] + r[5] * v[2],
                            p[2] + r[6] * v[0] + r[7] * v[1] + r[8] * v[2],
                        ];
                        dot(sub(w, o), dir)
                    })
                    .fold(f64::NEG_INFINITY, f64::max)
            } else {
                dot(sub(p, o), dir) + self.m.geom_rbound()[g].min(0.5)
            };
            best = best.max(reach);
        }
        add(o, scale(dir, best))
    }
}

/// Which side a name says, if any.
fn side_of_name(name: &str) -> Option<usize> {
    let lower = name.to_ascii_lowercase();
    let tokens: Vec<&str> = lower.split(|c: char| !c.is_ascii_alphanumeric()).filter(|t| !t.is_empty()).collect();
    if tokens.iter().any(|t| *t == "left" || *t == "l") || lower.starts_with("left") {
        Some(0)
    } else if tokens.iter().any(|t| *t == "right" || *t == "r") || lower.starts_with("right") {
        Some(1)
    } else {
        None
    }
}

fn finger_of_name(name: &str) -> Option<usize> {
    let n = name.to_ascii_lowercase();
    [("thumb", 0), ("index", 1), ("middle", 2), ("ring", 3), ("little", 4), ("pinky", 4)]
        .iter()
        .find(|(k, _)| n.contains(k))
        .map(|&(_, f)| f)
}

const FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];

struct HandDraft {
    group_joints: Vec<String>,
    root: usize,
    fingers: Vec<usize>,
    /// (finger, distal body, tip offset in that body)
    tips: Vec<(usize, usize, V3)>,
    palm_offset: V3,
    palm_quat: [f64; 4],
}

/// Drafts a profile for `mjcf`, to be written at `out` (paths are made relative to it).
pub fn draft_profile(mjcf: &Path, out: &Path) -> Result<Draft, RobotError> {
    let mut guessed = Vec::new();
    let mut confirm = Vec::new();
    let file = |message: String| RobotError { file: mjcf.to_path_buf(), message };
    let mut model = MjModel::from_xml(mjcf).map_err(|e| file(format!("MuJoCo cannot load the MJCF: {e}")))?;
    let mut scene = mjcf.to_path_buf();
    let has_floor =
        |m: &MjModel| (0..m.ffi().ngeom as usize).any(|g| m.geom_bodyid()[g] == 0 && m.geom_type()[g] == MjtGeomBase::mjGEOM_PLANE);
    if !has_floor(&model) {
        // The robot file of a scene/robot pair: use the scene that includes it.
        let dir = mjcf.parent().unwrap_or(Path::new("."));
        let fname = mjcf.file_name().and_then(|f| f.to_str()).unwrap_or("");
        let mut candidates: Vec<PathBuf> =
            std::fs::read_dir(dir).map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect()).unwrap_or_default();
        candidates.retain(|p| {
            p.extension().is_some_and(|e| e == "xml")
                && std::fs::read_to_string(p).is_ok_and(|t| t.contains(&format!("file=\"{fname}\"")) && t.contains("<include"))
        });
        candidates.sort_by_key(|p| (!p.to_string_lossy().contains("scene"), p.clone()));
        match candidates.first() {
            Some(s) => {
                let m2 = MjModel::from_xml(s)
                    .map_err(|e| RobotError { file: s.clone(), message: format!("MuJoCo cannot load the scene: {e}") })?;
                if has_floor(&m2) {
                    guessed.push(format!("{} has no floor; the profile uses the scene {} that includes it", mjcf.display(), s.display()));
                    model = m2;
                    scene = s.clone();
                } else {
                    confirm.push("the MJCF has no floor plane: the plant and `robot lint` need one (point mjcf at a scene)".into());
                }
            }
            None => confirm
                .push("the MJCF has no floor plane and no scene in its folder includes it: point mjcf at a scene with a floor".into()),
        }
    }
    let m = &model;
    let nbody = m.ffi().nbody as usize;
    let root = (0..m.ffi().njnt as usize)
        .find(|&j| m.jnt_type()[j] == MjtJoint::mjJNT_FREE)
        .map(|j| m.jnt_bodyid()[j] as usize)
        .ok_or_else(|| file("no body has a free joint (a floating base)".into()))?;
    let arc = Arc::new(m.clone());
    let mut tree = Tree { m, d: MjData::new(arc.clone()) };

    // Home pose: a keyframe (preferring the usual names), else qpos0.
    let nkey = m.ffi().nkey as usize;
    let nq = m.ffi().nq as usize;
    let key_names: Vec<String> = (0..nkey).map(|k| tree.name(MjtObjBase::mjOBJ_KEY, k)).collect();
    let key = ["home", "stand", "standing", "default", "init"].iter().find_map(|n| key_names.iter().position(|k| k == n)).or(if nkey > 0 {
        Some(0)
    } else {
        None
    });
    let mut q = match key {
        Some(k) => m.key_qpos()[k * nq..(k + 1) * nq].to_vec(),
        None => m.qpos0().to_vec(),
    };
    match key {
        Some(k) => guessed.push(format!("home pose: keyframe '{}'", key_names[k])),
        None => guessed.push("home pose: the model's reference pose qpos0 (the MJCF has no keyframe)".into()),
    }
    let mut default_pose: Vec<(String, f64)> = Vec::new();
    for j in 0..m.ffi().njnt as usize {
        let t = m.jnt_type()[j];
        if !m.jnt_limited()[j] || (t != MjtJoint::mjJNT_HINGE && t != MjtJoint::mjJNT_SLIDE) {
            continue;
        }
        let a = m.jnt_qposadr()[j] as usize;
        let [lo, hi] = m.jnt_range()[j];
        if q[a] < lo || q[a] > hi {
            let v = q[a].clamp(lo, hi);
            confirm.push(format!(
                "the home pose puts joint '{}' at {:.4}, outside its range [{lo:.4}, {hi:.4}]: [robot.default_pose] clamps it to {v:.4}",
                tree.name(MjtObjBase::mjOBJ_JOINT, j),
                q[a]
            ));
            q[a] = v;
            default_pose.push((tree.name(MjtObjBase::mjOBJ_JOINT, j), v));
        }
    }
    tree.d.qpos_mut().copy_from_slice(&q);
    tree.d.forward();

    // Commanded joints: hinge/slide joints driven by a position actuator.
    let mut commanded = vec![false; m.ffi().njnt as usize];
    for a in 0..m.ffi().nu as usize {
        if m.actuator_trntype()[a] != MjtTrn::mjTRN_JOINT {
            continue;
        }
        let j = m.actuator_trnid()[a][0] as usize;
        let gain = m.actuator_gainprm()[a][0];
        let bias = m.actuator_biasprm()[a];
        if gain > 0.0 && (bias[1] + gain).abs() < 1e-9 * gain.max(1.0) {
            commanded[j] = true;
        } else {
            confirm.push(format!(
                "joint '{}' has an actuator that is not a position actuator; it is left out of the profile",
                tree.name(MjtObjBase::mjOBJ_JOINT, j)
            ));
        }
    }
    let robot_bodies = subtree_bodies(m, root);
    let jname = |j: usize| m.id_to_name(MjtObjBase::mjOBJ_JOINT, j).unwrap_or("").to_string();
    let body_side = |t: &Tree, b: usize| -> Option<usize> {
        // the name first, then the home-pose lateral position relative to the root
        side_of_name(&t.body(b)).or_else(|| {
            let y = t.xpos(b)[1] - t.xpos(root)[1];
            if y > 0.02 {
                Some(0)
            } else if y < -0.02 {
                Some(1)
            } else {
                None
            }
        })
    };

    // Feet: per side, the shallowest body whose collision geometry reaches the floor.
    let mut low = vec![f64::INFINITY; nbody];
    for g in 0..m.ffi().ngeom as usize {
        let b = m.geom_bodyid()[g] as usize;
        if b == 0 || !is_collision_geom(m, g) {
            continue;
        }
        low[b] = low[b].min(geom_lowest_z(m, g, tree.d.geom_xpos()[g], tree.d.geom_xmat()[g]));
    }
    let floor = robot_bodies.iter().map(|&b| low[b]).fold(f64::INFINITY, f64::min);
    if !floor.is_finite() {
        return Err(file("the robot has no collision geoms (contype/conaffinity nonzero) to stand on".into()));
    }
    let depth = |t: &Tree, b: usize| t.ancestors(b).len();
    let mut feet = [None, None];
    for &b in &robot_bodies {
        if low[b] > floor + 0.02 {
            continue;
        }
        if let Some(s) = body_side(&tree, b) {
            if feet[s].is_none_or(|f| depth(&tree, b) < depth(&tree, f)) {
                feet[s] = Some(b);
            }
        }
    }
    let [Some(lfoot), Some(rfoot)] = feet else {
        return Err(file("cannot find a left and a right foot (collision bodies reaching the floor on each side)".into()));
    };
    guessed.push(format!("feet: '{}' (left), '{}' (right)", tree.body(lfoot), tree.body(rfoot)));
    let soles = floor;
    let root_z = q[m.jnt_qposadr()[m.body_jntadr()[root] as usize] as usize + 2];
    let mut root_height = None;
    if soles.abs() > 0.002 {
        root_height = Some(root_z - soles);
        confirm.push(format!(
            "the soles are {:.1} mm {} the floor in the home pose: default_root_height = {:.4} m puts them on it",
            soles.abs() * 1e3,
            if soles > 0.0 { "above" } else { "below" },
            root_z - soles
        ));
    }

    let path_joints = |t: &Tree, top: usize, end: usize| -> Vec<usize> {
        let mut bodies: Vec<usize> = t.ancestors(end).into_iter().take_while(|&b| b != top).collect();
        bodies.reverse();
        bodies.into_iter().flat_map(|b| t.joints_of(b)).filter(|&j| commanded[j]).collect()
    };
    let legs_top = tree.lca(&[lfoot, rfoot]);
    let leg_bodies: Vec<usize> = [lfoot, rfoot]
        .iter()
        .flat_map(|&f| tree.ancestors(f).into_iter().take_while(|&b| b != legs_top).chain(subtree_bodies(m, f)))
        .collect();
    let legs: Vec<usize> = [lfoot, rfoot].iter().flat_map(|&f| path_joints(&tree, legs_top, f)).collect();

    // Arms: non-leg leaves by side.
    let leaves: Vec<usize> = robot_bodies.iter().copied().filter(|&b| tree.children(b).is_empty() && !leg_bodies.contains(&b)).collect();
    let mut side_leaves = [vec![], vec![]];
    for &b in &leaves {
        if let Some(s) = body_side(&tree, b) {
            side_leaves[s].push(b);
        }
    }
    if side_leaves.iter().any(|l| l.is_empty()) {
        return Err(file("cannot find a left and a right arm (bodies off the centre line that are not legs)".into()));
    }
    let mut hand_roots = [tree.lca(&side_leaves[0]), tree.lca(&side_leaves[1])];
    // An arm whose side holds unrelated leaves would end at the trunk: keep its longest chain.
    for s in 0..2 {
        if !side_leaves[s].iter().all(|&l| l != hand_roots[s]) || hand_roots[s] == root {
            let deepest = *side_leaves[s].iter().max_by_key(|&&l| depth(&tree, l)).expect("non-empty");
            hand_roots[s] = deepest;
        }
    }
    let arms_top = tree.lca(&hand_roots);
    let arms: Vec<Vec<usize>> = hand_roots.iter().map(|&h| path_joints(&tree, arms_top, h)).collect();
    guessed.push(format!("arms end at '{}' (left), '{}' (right)", tree.body(hand_roots[0]), tree.body(hand_roots[1])));

    // Hands: fingers are the child subtrees of the hand root that carry commanded joints.
    let mut hands: Vec<Option<HandDraft>> = vec![None, None];
    let mut hand_joint_set = vec![false; m.ffi().njnt as usize];
    let mut passive: Vec<(String, String)> = Vec::new();
    for s in 0..2 {
        let h = hand_roots[s];
        let fingers: Vec<usize> = tree
            .children(h)
            .into_iter()
            .filter(|&c| subtree_bodies(m, c).iter().any(|&b| tree.joints_of(b).any(|j| commanded[j])))
            .collect();
        if fingers.len() < 3 {
            continue;
        }
        if fingers.len() > 5 {
            confirm.push(format!(
                "'{}' carries {} finger chains; bodyhand hands have 3 to 5, so no hand is drafted",
                tree.body(h),
                fingers.len()
            ));
            continue;
        }
        // which finger each chain is
        let base: Vec<V3> = fingers.iter().map(|&f| tree.xpos(f)).collect();
        let by_name: Vec<Option<usize>> =
            fingers.iter().map(|&f| subtree_bodies(m, f).iter().find_map(|&b| finger_of_name(&tree.body(b)))).collect();
        let mut slots: Vec<usize>;
        let named = by_name.iter().all(|x| x.is_some()) && {
            let mut v: Vec<usize> = by_name.iter().map(|x| x.expect("checked")).collect();
            v.sort();
            v.dedup();
            v.len() == fingers.len() && v[0] == 0
        };
        if named {
            slots = by_name.iter().map(|x| x.expect("checked")).collect();
            guessed.push(format!(
                "{} hand: fingers {} (from their names)",
                ["left", "right"][s],
                slots.iter().map(|&f| FINGERS[f]).collect::<Vec<_>>().join(", ")
            ));
        } else {
            // thumb: the base farthest from the others; the rest by distance from it
            let thumb = (0..fingers.len())
                .max_by(|&a, &b| {
                    let spread = |i: usize| (0..fingers.len()).map(|k| norm(sub(base[i], base[k]))).sum::<f64>();
                    spread(a).total_cmp(&spread(b))
                })
                .expect("non-empty");
            let mut rest: Vec<usize> = (0..fingers.len()).filter(|&k| k != thumb).collect();
            rest.sort_by(|&a, &b| norm(sub(base[a], base[thumb])).total_cmp(&norm(sub(base[b], base[thumb]))));
            slots = vec![0; fingers.len()];
            slots[thumb] = 0;
            for (k, &i) in rest.iter().enumerate() {
                slots[i] = k + 1;
            }
            confirm.push(format!(
                "{} hand: which chain is which finger was guessed from the geometry (thumb = '{}'); check hands.{}.fingers and tips",
                ["left", "right"][s],
                tree.body(fingers[thumb]),
                ["left", "right"][s]
            ));
        }
        let mut order: Vec<usize> = (0..fingers.len()).collect();
        order.sort_by_key(|&k| slots[k]);
        // tips: far end of each finger's deepest body along its last segment
        let mut tips = Vec::new();
        let mut group_joints = Vec::new();
        for &k in &order {
            let sub_bodies = subtree_bodies(m, fingers[k]);
            let distal = *sub_bodies.iter().max_by_key(|&&b| depth(&tree, b)).expect("non-empty");
            let prev = tree.parent(distal);
            let dir = unit(sub(tree.xpos(distal), if distal == fingers[k] { tree.xpos(h) } else { tree.xpos(prev) }));
            let tip_world = tree.far_end(distal, dir);
            let offset = to_local(tree.xpos(distal), &tree.d.xmat()[distal], tip_world);
            tips.push((slots[k], distal, offset));
            for &b in &sub_bodies {
                for j in tree.joints_of(b) {
                    hand_joint_set[j] = true;
                    if commanded[j] {
                        group_joints.push(j);
                    } else if m.jnt_type()[j] == MjtJoint::mjJNT_HINGE {
                        let coupled =
                            (0..m.ffi().neq as usize).any(|e| m.eq_type()[e] == MjtEq::mjEQ_JOINT && m.eq_obj1id()[e] as usize == j);
                        if !coupled {
                            let src = group_joints.last().map(|&a| jname(a)).unwrap_or_default();
                            passive.push((jname(j), src));
                        }
                    }
                }
            }
        }
        // Palm frame: z wrist → non-thumb finger bases, x the side the fingers curl to.
        let wrist = tree.xpos(h);
        let others: Vec<V3> = order.iter().filter(|&&k| slots[k] != 0).map(|&k| base[k]).collect();
        let mean_base = scale(others.iter().fold([0.0; 3], |a, &b| add(a, b)), 1.0 / others.len() as f64);
        let z = unit(sub(mean_base, wrist));
        let tip_pos = |t: &Tree| -> Vec<V3> {
            tips.iter()
                .filter(|(f, _, _)| *f != 0)
                .map(|&(_, b, o)| {
                    let r = t.d.xmat()[b];
                    let p = t.xpos(b);
                    [
                        p[0] + r[0] * o[0] + r[1] * o[1] + r[2] * o[2],
                        p[1] + r[3] * o[0] + r[4] * o[1] + r[5] * o[2],
                        p[2] + r[6] * o[0] + r[7] * o[1] + r[8] * o[2],
                    ]
                })
                .collect()
        };
        let before = tip_pos(&tree);
        let mut flexed = q.clone();
        for &k in &order {
            if slots[k] == 0 {
                continue;
            }
            for &b in &subtree_bodies(m, fingers[k]) {
                for j in tree.joints_of(b).filter(|&j| commanded[j]) {
                    let [lo, hi] = m.jnt_range()[j];
                    let a = m.jnt_qposadr()[j] as usize;
                    // flexion is the range's larger side
                    let target = if hi - q[a] >= q[a] - lo { q[a] + 0.4 * (hi - q[a]) } else { q[a] - 0.4 * (q[a] - lo) };
                    flexed[a] = target;
                }
            }
        }
        tree.d.qpos_mut().copy_from_slice(&flexed);
        tree.d.forward();
        let after = tip_pos(&tree);
        tree.d.qpos_mut().copy_from_slice(&q);
        tree.d.forward();
        let curl = before.iter().zip(&after).fold([0.0; 3], |a, (b, c)| add(a, sub(*c, *b)));
        let curl_perp = sub(curl, scale(z, dot(curl, z)));
        if norm(curl_perp) < 1e-6 {
            confirm
                .push(format!("{} hand: flexing the fingers does not move their tips; the palm normal is a guess", ["left", "right"][s]));
        }
        let x = unit(if norm(curl_perp) < 1e-6 { cross(z, [0.0, 0.0, 1.0]) } else { curl_perp });
        let y = cross(z, x);
        let r = tree.d.xmat()[h];
        // palm axes in the hand-root body frame (columns x, y, z)
        let local = |v: V3| {
            [r[0] * v[0] + r[3] * v[1] + r[6] * v[2], r[1] * v[0] + r[4] * v[1] + r[7] * v[2], r[2] * v[0] + r[5] * v[1] + r[8] * v[2]]
        };
        let (lx, ly, lz) = (local(x), local(y), local(z));
        let rot = [[lx[0], ly[0], lz[0]], [lx[1], ly[1], lz[1]], [lx[2], ly[2], lz[2]]];
        let palm_world = add(wrist, scale(sub(mean_base, wrist), 0.5));
        hands[s] = Some(HandDraft {
            group_joints: group_joints.iter().map(|&j| jname(j)).collect(),
            root: h,
            fingers: order.iter().map(|&k| slots[k]).collect(),
            tips,
            palm_offset: to_local(wrist, &r, palm_world),
            palm_quat: mat_to_quat(rot),
        });
    }
    if hands.iter().any(|h| h.is_some()) && hands.iter().any(|h| h.is_none()) {
        confirm.push("only one side has a hand chain; no hands are drafted".into());
        hands = vec![None, None];
    }
    let arms: Vec<Vec<usize>> = arms.into_iter().map(|a| a.into_iter().filter(|&j| !hand_joint_set[j]).collect()).collect();

    // Waist and head: the remaining commanded joints.
    // joints at or above where the arms meet, or where the legs meet, are the waist
    let arm_ancestors: Vec<usize> = tree.ancestors(arms_top).into_iter().chain(tree.ancestors(legs_top)).collect();
    let used: Vec<usize> = legs.iter().chain(arms.iter().flatten()).copied().collect();
    let mut waist = Vec::new();
    let mut head = Vec::new();
    for j in 0..m.ffi().njnt as usize {
        if !commanded[j] || used.contains(&j) || hand_joint_set[j] {
            continue;
        }
        let b = m.jnt_bodyid()[j] as usize;
        if arm_ancestors.contains(&b) {
            waist.push(j);
        } else {
            head.push(j);
        }
    }
    let unplaced: Vec<String> =
        head.iter().filter(|&&j| body_side(&tree, m.jnt_bodyid()[j] as usize).is_some()).map(|&j| jname(j)).collect();
    if !unplaced.is_empty() {
        confirm.push(format!("joints {} sit off the centre line but in no limb; they were put in the head group", unplaced.join(", ")));
    }

    // Effectors.
    let head_body = if head.is_empty() {
        arms_top
    } else {
        *head.iter().map(|&j| m.jnt_bodyid()[j] as usize).collect::<Vec<_>>().iter().max_by_key(|&&b| depth(&tree, b)).expect("non-empty")
    };
    // the head point: the centre of the highest geom of the head chain (its subtree),
    // or, without head joints, of the trunk body itself
    let head_bodies = if head.is_empty() { vec![head_body] } else { subtree_bodies(m, head_body) };
    let head_geom = (0..m.ffi().ngeom as usize)
        .filter(|&g| head_bodies.contains(&(m.geom_bodyid()[g] as usize)))
        .max_by(|&a, &b| tree.d.geom_xpos()[a][2].total_cmp(&tree.d.geom_xpos()[b][2]));
    let (head_fbody, head_offset) = match head_geom {
        Some(g) => (head_body, to_local(tree.xpos(head_body), &tree.d.xmat()[head_body], tree.d.geom_xpos()[g])),
        None => (head_body, [0.0; 3]),
    };
    if head.is_empty() {
        guessed.push(format!("no head joints: the head effector sits on '{}' at its highest geom", tree.body(head_body)));
    }
    let mut wrist_frames = Vec::new();
    for s in 0..2 {
        let h = hand_roots[s];
        if hands[s].is_some() || tree.children(h).len() > 1 {
            wrist_frames.push((h, [0.0; 3]));
        } else {
            // a hand-less arm: the far end of its last body along the forearm
            let p = tree.parent(h);
            let dir = unit(sub(tree.xpos(h), tree.xpos(p)));
            let dir = if norm(sub(tree.xpos(h), tree.xpos(p))) < 1e-3 {
                let elbow = *arms[s].iter().rev().nth(1).unwrap_or(&arms[s][0]);
                unit(sub(tree.xpos(h), tree.xpos(m.jnt_bodyid()[elbow] as usize)))
            } else {
                dir
            };
            let end = tree.far_end(h, dir);
            // the wrist: a hand's length (a fifth of the forearm+hand body) short of the end
            let wrist_point = sub(end, scale(dir, 0.0));
            wrist_frames.push((h, to_local(tree.xpos(h), &tree.d.xmat()[h], wrist_point)));
            confirm.push(format!(
                "the {} arm has no hand: its wrist effector is the far end of '{}' (offset {}); move it to the wrist if the body holds a hand shape",
                ["left", "right"][s],
                tree.body(h),
                fmt_v(&wrist_frames[s].1)
            ));
        }
    }

    // Home-pose self-contacts become excluded pairs.
    tree.d.collision();
    let mut exclude: Vec<(usize, usize)> = Vec::new();
    for (b1, b2, _) in crate::physics::self_penetrations(m, &tree.d) {
        let pair = (b1.min(b2), b1.max(b2));
        if !exclude.contains(&pair) {
            exclude.push(pair);
        }
    }
    if !exclude.is_empty() {
        confirm.push(format!(
            "{} body pairs touch in the home pose ({}); they are excluded from self-collision in [contacts]",
            exclude.len(),
            exclude.iter().map(|&(a, b)| format!("{}/{}", tree.body(a), tree.body(b))).collect::<Vec<_>>().join(", ")
        ));
    }
    if !passive.is_empty() {
        confirm.push(format!(
            "passive finger joints without a joint equality ({}) are coupled 1:1 to the finger's previous active joint in the hand config",
            passive.iter().map(|p| p.0.clone()).collect::<Vec<_>>().join(", ")
        ));
    }

    // Write the TOML.
    let out_dir = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let mjcf_rel = relative_path(&scene, out_dir);
    let name = out.file_stem().and_then(|s| s.to_str()).unwrap_or("robot").to_string();
    let mut t = String::new();
    let _ = writeln!(t, "# Robot profile drafted by `bodyhand robot init {}`.", mjcf.display());
    let _ = writeln!(
        t,
        "# Check every line marked in the command's \"confirm\" list, then run `bodyhand robot lint --robot {}`.\n",
        out.display()
    );
    let _ = writeln!(t, "[robot]\nname = \"{name}\"\nmjcf = \"{}\"\nroot_body = \"{}\"", mjcf_rel.display(), tree.body(root));
    if let Some(k) = key {
        let _ = writeln!(t, "default_keyframe = \"{}\"", key_names[k]);
    }
    if let Some(h) = root_height {
        let _ = writeln!(t, "default_root_height = {h:.4}");
    }
    if !default_pose.is_empty() {
        let _ = writeln!(t, "\n# joints the keyframe puts outside their limits, clamped into range\n[robot.default_pose]");
        for (j, v) in &default_pose {
            let _ = writeln!(t, "{j} = {v:.6}");
        }
    }
    let _ = writeln!(
        t,
        "\n# The MJCF's own position-actuator gains are used (policy \"check\" or \"apply\" with\n# natural_frequency_hz and damping_ratio follows the armature rule Kp = armature*w^2 instead).\n# The action scale is 0.25 * effort_limit / Kp either way.\n[pd]\npolicy = \"keep\""
    );
    let group = |t: &mut String, name: &str, kind: &str, bound: f64, gate: &str, joints: &[String]| {
        if joints.is_empty() {
            return;
        }
        let _ = writeln!(t, "\n[[group]]\nname = \"{name}\"\nkind = \"{kind}\"\nresidual_bound = {bound}\ngate = \"{gate}\"\njoints = [");
        for j in joints {
            let _ = writeln!(t, "  \"{j}\",");
        }
        let _ = writeln!(t, "]");
    };
    let names = |v: &[usize]| v.iter().map(|&j| jname(j)).collect::<Vec<_>>();
    group(&mut t, "legs", "body", 0.3, "locomotion", &names(&legs));
    group(&mut t, "waist", "body", 0.8, "manipulation", &names(&waist));
    group(&mut t, "head", "body", 0.0, "manipulation", &names(&head));
    let arm_names: Vec<String> = arms.iter().flat_map(|a| names(a)).collect();
    group(&mut t, "arms", "body", 0.8, "manipulation", &arm_names);
    for (s, h) in hands.iter().enumerate() {
        if let Some(h) = h {
            group(&mut t, &format!("{}_hand", ["left", "right"][s]), "hand", 0.15, "manipulation", &h.group_joints);
        }
    }
    let frame = |b: usize, o: V3| format!("{{ body = \"{}\", offset = {} }}", tree.body(b), fmt_v(&o));
    let eff = |t: &mut String, name: &str, site: String, human: &str, pw: f64, ow: f64, ground: bool| {
        let _ = writeln!(t, "\n[[effector]]\nname = \"{name}\"\nsite = {site}\nhuman_joint = \"{human}\"\nposition_weight = {pw}\norientation_weight = {ow}");
        if ground {
            let _ = writeln!(t, "ground_contact = true");
        }
    };
    eff(&mut t, "root", frame(root, [0.0; 3]), "pelvis", 2.0, 0.5, false);
    eff(&mut t, "head", frame(head_fbody, head_offset), "head", 0.3, 0.1, false);
    eff(&mut t, "left_wrist", frame(wrist_frames[0].0, wrist_frames[0].1), "l_wrist", 1.0, 0.3, false);
    eff(&mut t, "right_wrist", frame(wrist_frames[1].0, wrist_frames[1].1), "r_wrist", 1.0, 0.3, false);
    eff(&mut t, "left_ankle", frame(lfoot, [0.0; 3]), "l_ankle", 1.0, 0.3, true);
    eff(&mut t, "right_ankle", frame(rfoot, [0.0; 3]), "r_ankle", 1.0, 0.3, true);
    let mut fingers_per_hand = 0;
    let mut hands_toml = None;
    if hands.iter().all(|h| h.is_some()) {
        let _ = writeln!(t, "\n# Hands: palm frame (x palm normal, z wrist -> middle finger), wrist frame, fingertips at\n# the far ends of the distal bodies, in the order of `fingers`.\n[hands]\nconfig = \"{name}_hands.toml\"");
        for (s, h) in hands.iter().enumerate() {
            let h = h.as_ref().expect("all present");
            fingers_per_hand = h.fingers.len();
            let side = ["left", "right"][s];
            let _ = writeln!(t, "\n[hands.{side}]\ngroup = \"{side}_hand\"");
            let _ = writeln!(
                t,
                "palm_site = {{ body = \"{}\", offset = {}, quat = {} }}",
                tree.body(h.root),
                fmt_v(&h.palm_offset),
                fmt_v(&h.palm_quat)
            );
            let _ = writeln!(t, "wrist_site = {}", frame(h.root, [0.0; 3]));
            let _ = writeln!(t, "fingers = [{}]", h.fingers.iter().map(|&f| format!("\"{}\"", FINGERS[f])).collect::<Vec<_>>().join(", "));
            let _ = writeln!(t, "tips = [");
            for &(_, b, o) in &h.tips {
                let _ = writeln!(t, "  {},", frame(b, o));
            }
            let _ = writeln!(t, "]");
        }
        let mut ht = HANDS_TEMPLATE.to_string();
        for (j, src) in &passive {
            let _ = writeln!(ht, "\n[[coupling]]\njoint = \"{j}\"\nsource = \"{src}\"\nratio = 1.0");
        }
        hands_toml = Some(ht);
        guessed.push(format!("hands: {} fingers each, tips at the far ends of the distal bodies", fingers_per_hand));
    }
    if !exclude.is_empty() {
        let _ = writeln!(t, "\n# Body pairs touching in the home pose (not self-collisions).\n[contacts]\nexclude_pairs = [");
        for (a, b) in &exclude {
            let _ = writeln!(t, "  [\"{}\", \"{}\"],", tree.body(*a), tree.body(*b));
        }
        let _ = writeln!(t, "]");
    }
    confirm
        .push("residual bounds are the reference robot's (legs 0.3, waist 0.8, head 0, arms 0.8 in action units; hands 0.15 rad)".into());
    let hand_dofs = hands.iter().flatten().map(|h| h.group_joints.len()).sum();
    Ok(Draft {
        profile_toml: t,
        hands_toml,
        guessed,
        confirm,
        body_dofs: legs.len() + waist.len() + head.len() + arm_names.len(),
        hand_dofs,
        fingers_per_hand,
    })
}

/// The DexPilot settings a drafted hand config starts from (the reference robot's).
const HANDS_TEMPLATE: &str = r#"# Hand retargeting config drafted by `bodyhand robot init` (DexPilot, Handa et al. 2019;
# assets/robots/ao29/hands.toml documents every key). Vectors naming a finger the hand
# lacks are left out by the retargeter.

[vectors]
palm_to_tip = ["thumb", "index", "middle", "ring", "little"]
thumb_to_finger = ["index", "middle", "ring", "little"]
finger_to_finger = [
  ["index", "middle"], ["index", "ring"], ["index", "little"],
  ["middle", "ring"], ["middle", "little"], ["ring", "little"],
]

[weights]
far = 1.0
palm_to_tip = 1.0
thumb_close = 200.0
finger_close = 400.0

[thresholds]
enter_m = 0.03
exit_m = 0.05
thumb_target_m = 1.0e-4
finger_target_m = 0.03

[scaling]
# "reference": beta = robot hand size / reference_hand_length_m (an average adult hand)
mode = "reference"
reference_hand_length_m = 0.1698
beta = 1.0

[regularization]
gamma = 2.0e-4
rest = 1.0e-4

[solver]
max_iterations = 12
relative_tolerance = 1.0e-3
initial_damping = 1.0e-3

[filter]
alpha = 0.7
"#;
