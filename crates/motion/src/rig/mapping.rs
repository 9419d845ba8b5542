//! The rig mapping file (TOML). Format:
//!
//! ```toml
//! name = "mixamo"
//! unit = "auto"          # "m" | "cm" | "mm" | "inch" | "auto" | metres per file unit (number)
//! up = "y"               # "y" | "z" | "auto" (detected from the rest pose and reported)
//! rest_pose = "from-geometry"   # or "t-pose"
//! detect = ["Spine1", "Spine2", "LeftUpLeg"]   # names that identify the rig
//! name_prefixes = ["mixamorig:"]   # optional: joint names may carry one of these prefixes
//! head_top = "HeadTop_End"          # optional: the crown, for the subject's height
//! [body]                 # all 22 canonical body joints
//! pelvis = "Hips"
//! spine1 = { between = ["Hips", "Spine"], t = 0.5 }   # a joint the rig lacks
//! [left_hand]            # optional; all 21 keypoints when present
//! wrist = "LeftHand"
//! index4 = "LeftHandIndex3/end"                      # the End Site of a joint
//! ```
//!
//! A source is a BVH joint name, `"Joint/end"` for that joint's End Site, or
//! `{ between = [A, B], t }`: the point `(1-t)·A + t·B` (each A/B a joint or `/end`) whose
//! orientation is the slerp of A's and B's world rotations.
//! `{ between = [A, B], t }` with `t` in 1..2 extrapolates past B (a fingertip the rig lacks).
//! `rest_pose`: what the rig's zero-channel pose is. "t-pose": the canonical T-pose, so the
//! rest orientations are the identity. "from-geometry": limb segments (collar, upper arm,
//! forearm, hand, thigh, shin) get the rest orientation that swings the T-pose direction
//! onto the rest-pose bone direction, so A-pose rigs come out right; torso, head and feet
//! are taken as in the T-pose. "auto" (the default): the rest pose is classified from its
//! geometry (T-pose, A-pose, other); for "other" (bones along their local X, a heap of
//! zero rotations) the joint frames are built from forward kinematics of the motion.
//! Hands are optional, and so is each finger: a finger is its four keypoints
//! (`index1`..`index4`), all or none; a finger that is absent, or names joints the file
//! lacks, becomes the neutral hand's finger and is flagged in the clip's finger mask.

use crate::canonical::{BODY_JOINTS, HAND_KEYPOINTS};
use crate::error::{MotionError, Result};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LengthUnit {
    Auto,
    /// Metres per file unit.
    Scale(f64),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpAxis {
    Auto,
    Y,
    Z,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RestPose {
    TPose,
    FromGeometry,
    Auto,
}

/// Where a canonical joint or keypoint comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    Joint { name: String, end_site: bool },
    Between { a: Box<Source>, b: Box<Source>, t: f64 },
}

impl Source {
    fn parse(s: &str) -> Source {
        match s.strip_suffix("/end") {
            Some(n) => Source::Joint { name: n.to_string(), end_site: true },
            None => Source::Joint { name: s.to_string(), end_site: false },
        }
    }

    /// Every BVH joint name this source reads.
    pub fn joint_names(&self) -> Vec<&str> {
        match self {
            Source::Joint { name, .. } => vec![name.as_str()],
            Source::Between { a, b, .. } => {
                let mut v = a.joint_names();
                v.extend(b.joint_names());
                v
            }
        }
    }
}

#[derive(Debug, Clone)]
pub struct RigMapping {
    pub name: String,
    /// The file it was loaded from (for error messages and provenance).
    pub path: PathBuf,
    pub unit: LengthUnit,
    pub up: UpAxis,
    pub rest_pose: RestPose,
    pub detect: Vec<String>,
    /// Prefixes a file's joint names may carry (e.g. "mixamorig:").
    pub name_prefixes: Vec<String>,
    /// The top of the head (subject height = its rest height above the lowest rest point);
    /// without it, the head joint's height / 0.93.
    pub head_top: Option<Source>,
    /// Canonical body joints in SMPL order.
    pub body: Vec<Source>,
    /// Left, right: per finger (thumb, index, middle, ring, little) its keypoints 1..4 in
    /// MANO order, or `None` where the rig lacks that finger. The wrist keypoint is the
    /// body's wrist.
    pub hands: [[Option<[Source; 4]>; 5]; 2],
}

/// Finger names in MANO order, as the keypoint names spell them.
pub const FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMapping {
    name: String,
    #[serde(default)]
    description: Option<String>,
    unit: toml::Value,
    up: String,
    #[serde(default = "default_rest")]
    rest_pose: String,
    #[serde(default)]
    detect: Vec<String>,
    #[serde(default)]
    name_prefixes: Vec<String>,
    #[serde(default)]
    head_top: Option<toml::Value>,
    body: toml::Table,
    #[serde(default)]
    left_hand: Option<toml::Table>,
    #[serde(default)]
    right_hand: Option<toml::Table>,
}

fn default_rest() -> String {
    "auto".into()
}

impl RigMapping {
    pub fn load(path: &Path) -> Result<RigMapping> {
        let text = std::fs::read_to_string(path).map_err(|e| MotionError::io(path, e))?;
        RigMapping::parse(&text, path)
    }

    /// Parses mapping text; `path` is only used in messages and provenance.
    pub fn parse(text: &str, path: &Path) -> Result<RigMapping> {
        let bad = |m: String| MotionError::file(path, m);
        let raw: RawMapping = toml::from_str(text).map_err(|e| bad(format!("invalid rig mapping: {}", e.message())))?;
        let _ = raw.description;
        let unit = match &raw.unit {
            toml::Value::String(s) => match s.as_str() {
                "auto" => LengthUnit::Auto,
                "m" => LengthUnit::Scale(1.0),
                "cm" => LengthUnit::Scale(0.01),
                "mm" => LengthUnit::Scale(0.001),
                "inch" => LengthUnit::Scale(0.0254),
                _ => return Err(bad(format!("unit {s:?}: expected m, cm, mm, inch, auto or metres per unit"))),
            },
            toml::Value::Float(f) if *f > 0.0 && f.is_finite() => LengthUnit::Scale(*f),
            toml::Value::Integer(i) if *i > 0 => LengthUnit::Scale(*i as f64),
            v => return Err(bad(format!("unit {v}: expected m, cm, mm, inch, auto or a positive number"))),
        };
        let up = match raw.up.as_str() {
            "y" | "Y" => UpAxis::Y,
            "z" | "Z" => UpAxis::Z,
            "auto" => UpAxis::Auto,
            s => return Err(bad(format!("up {s:?}: expected y, z or auto"))),
        };
        let rest_pose = match raw.rest_pose.as_str() {
            "t-pose" => RestPose::TPose,
            "from-geometry" => RestPose::FromGeometry,
            "auto" => RestPose::Auto,
            s => return Err(bad(format!("rest_pose {s:?}: expected t-pose, from-geometry or auto"))),
        };
        let entry = |e: EntryError| bad(e.to_string());
        let body = read_table(&raw.body, &BODY_JOINTS, "body").map_err(entry)?;
        let left = raw.left_hand.as_ref().map(|t| read_hand(t, "left_hand")).transpose().map_err(entry)?.unwrap_or_default();
        let right = raw.right_hand.as_ref().map(|t| read_hand(t, "right_hand")).transpose().map_err(entry)?.unwrap_or_default();
        let head_top = raw.head_top.as_ref().map(|v| read_source(v, "head_top")).transpose().map_err(entry)?;
        Ok(RigMapping {
            name: raw.name,
            path: path.to_path_buf(),
            unit,
            up,
            rest_pose,
            detect: raw.detect,
            name_prefixes: raw.name_prefixes,
            head_top,
            body,
            hands: [left, right],
        })
    }

    /// Writes the mapping as a mapping file (the format above) that reads back to it.
    pub fn to_toml(&self, header_comment: &str) -> String {
        let q = |s: &str| toml::Value::String(s.to_string()).to_string();
        let mut out = String::new();
        for l in header_comment.lines() {
            out += &format!("# {l}\n");
        }
        out += &format!("name = {}\n", q(&self.name));
        out += &match self.unit {
            LengthUnit::Auto => "unit = \"auto\"\n".to_string(),
            LengthUnit::Scale(s) => format!("unit = {s:?}\n"),
        };
        out += &format!(
            "up = \"{}\"\n",
            match self.up {
                UpAxis::Auto => "auto",
                UpAxis::Y => "y",
                UpAxis::Z => "z",
            }
        );
        out += &format!(
            "rest_pose = \"{}\"\n",
            match self.rest_pose {
                RestPose::Auto => "auto",
                RestPose::TPose => "t-pose",
                RestPose::FromGeometry => "from-geometry",
            }
        );
        if !self.name_prefixes.is_empty() {
            out += &format!("name_prefixes = [{}]\n", self.name_prefixes.iter().map(|p| q(p)).collect::<Vec<_>>().join(", "));
        }
        if let Some(h) = &self.head_top {
            out += &format!("head_top = {}\n", h.to_toml());
        }
        out += "\n[body]\n";
        for (n, s) in BODY_JOINTS.iter().zip(&self.body) {
            out += &format!("{n} = {}\n", s.to_toml());
        }
        for (side, hand) in self.hands.iter().enumerate() {
            if hand.iter().all(|f| f.is_none()) {
                continue;
            }
            out += &format!("\n[{}_hand]\n", ["left", "right"][side]);
            for (f, finger) in hand.iter().enumerate() {
                match finger {
                    Some(srcs) => {
                        for (k, s) in srcs.iter().enumerate() {
                            out += &format!("{}{} = {}\n", FINGERS[f], k + 1, s.to_toml());
                        }
                    }
                    None => out += &format!("# {}: not in the source (neutral hand)\n", FINGERS[f]),
                }
            }
        }
        out
    }

    /// True when every BVH joint the body section names exists (`has` asks by exact name).
    pub fn body_matches(&self, has: impl Fn(&str) -> bool) -> bool {
        self.body.iter().all(|s| s.joint_names().into_iter().all(|n| self.find(n, &has).is_some()))
    }

    /// The file's spelling of mapping joint `name`: as is, or with one of the name prefixes.
    pub fn find(&self, name: &str, has: impl Fn(&str) -> bool) -> Option<String> {
        if has(name) {
            return Some(name.to_string());
        }
        self.name_prefixes.iter().map(|p| format!("{p}{name}")).find(|n| has(n))
    }
}

impl Source {
    /// The source as a mapping-file value.
    pub fn to_toml(&self) -> String {
        match self {
            Source::Joint { name, end_site } => {
                toml::Value::String(if *end_site { format!("{name}/end") } else { name.clone() }).to_string()
            }
            Source::Between { a, b, t } => format!("{{ between = [{}, {}], t = {t:?} }}", a.to_toml(), b.to_toml()),
        }
    }

    /// A short human-readable form ("Hips", "Head/end", "between Spine1 and Neck1 at 0.5").
    pub fn describe(&self) -> String {
        match self {
            Source::Joint { name, end_site: false } => name.clone(),
            Source::Joint { name, end_site: true } => format!("{name}/end (End Site)"),
            Source::Between { a, b, t } if *t > 1.0 => format!("{} extended past {} by {:.2}", a.describe(), b.describe(), t - 1.0),
            Source::Between { a, b, t } => format!("between {} and {} at {t:.2}", a.describe(), b.describe()),
        }
    }
}

/// A hand section: per finger all four keypoints or none; `wrist` may be given (it is the
/// body's wrist) and is otherwise ignored.
/// An entry of a rig mapping's tables that cannot be read.
#[derive(Debug, thiserror::Error)]
enum EntryError {
    #[error("[{section}] names {name:?}, which is not a canonical name (expected one of {expected})")]
    NotCanonical { section: String, name: String, expected: String },
    #[error("[{section}] names part of the {finger} ({missing} missing): give all four of {finger}1..4 or none")]
    PartialFinger { section: String, finger: &'static str, missing: String },
    #[error("[{section}] lacks {name:?} (every one of the {count} entries is required)")]
    Missing { section: String, name: String, count: usize },
    #[error("{what}: expected {{ between = [\"A\", \"B\"], t = 0..2 }}")]
    Between { what: String },
    #[error("{what}: expected a BVH joint name, \"Joint/end\" or {{ between = [A, B], t }}")]
    Source { what: String },
}

fn read_hand(t: &toml::Table, section: &str) -> std::result::Result<[Option<[Source; 4]>; 5], EntryError> {
    for k in t.keys() {
        if !HAND_KEYPOINTS.contains(&k.as_str()) {
            return Err(EntryError::NotCanonical { section: section.to_string(), name: k.clone(), expected: HAND_KEYPOINTS.join(", ") });
        }
    }
    let mut out: [Option<[Source; 4]>; 5] = Default::default();
    for (f, finger) in FINGERS.iter().enumerate() {
        let keys: Vec<String> = (1..=4).map(|k| format!("{finger}{k}")).collect();
        let present: Vec<&String> = keys.iter().filter(|k| t.contains_key(k.as_str())).collect();
        if present.is_empty() {
            continue;
        }
        if present.len() != 4 {
            let missing: Vec<&str> = keys.iter().filter(|k| !t.contains_key(k.as_str())).map(|k| k.as_str()).collect();
            return Err(EntryError::PartialFinger { section: section.to_string(), finger, missing: missing.join(", ") });
        }
        let srcs: Vec<Source> =
            keys.iter().map(|k| read_source(&t[k.as_str()], &format!("[{section}] {k}"))).collect::<std::result::Result<_, _>>()?;
        out[f] = Some(srcs.try_into().expect("four keys"));
    }
    Ok(out)
}

fn read_source(v: &toml::Value, what: &str) -> std::result::Result<Source, EntryError> {
    match v {
        toml::Value::String(s) if !s.trim().is_empty() => Ok(Source::parse(s)),
        toml::Value::Table(t) => {
            let between = t.get("between").and_then(|b| b.as_array()).filter(|a| a.len() == 2);
            let tt = t.get("t").and_then(|x| x.as_float().or(x.as_integer().map(|i| i as f64)));
            match (between, tt, t.len()) {
                (Some(ab), Some(tv), 2) if (0.0..=2.0).contains(&tv) => {
                    Ok(Source::Between { a: Box::new(read_source(&ab[0], what)?), b: Box::new(read_source(&ab[1], what)?), t: tv })
                }
                _ => Err(EntryError::Between { what: what.to_string() }),
            }
        }
        _ => Err(EntryError::Source { what: what.to_string() }),
    }
}

fn read_table(t: &toml::Table, names: &[&str], section: &str) -> std::result::Result<Vec<Source>, EntryError> {
    for k in t.keys() {
        if !names.contains(&k.as_str()) {
            return Err(EntryError::NotCanonical { section: section.to_string(), name: k.clone(), expected: names.join(", ") });
        }
    }
    names
        .iter()
        .map(|n| match t.get(*n) {
            Some(v) => read_source(v, &format!("[{section}] {n}")),
            None => Err(EntryError::Missing { section: section.to_string(), name: n.to_string(), count: names.len() }),
        })
        .collect()
}

/// Loads every `*.toml` mapping in `dir`, sorted by file name.
pub fn load_rig_dir(dir: &Path) -> Result<Vec<RigMapping>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| MotionError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    paths.sort();
    paths.iter().map(|p| RigMapping::load(p)).collect()
}

/// The mapping whose body joints all exist in `joint_names`; among several, the one with
/// the most of its `detect` names present (then the most joints named).
pub fn detect_rig<'m>(mappings: &'m [RigMapping], joint_names: &[&str]) -> Option<&'m RigMapping> {
    let has = |n: &str| joint_names.contains(&n);
    mappings.iter().filter(|m| m.body_matches(has)).max_by_key(|m| {
        let d = m.detect.iter().filter(|n| m.find(n, has).is_some()).count();
        let hands = m.hands.iter().flatten().flatten().flatten().flat_map(|s| s.joint_names()).filter(|n| m.find(n, has).is_some()).count();
        (d, hands)
    })
}
