//! BVH motion files of any rig. In: BVH text (HIERARCHY + MOTION). Out: a [`Bvh`] — the
//! joint tree with offsets, channels in file order (6-channel joints anywhere, End Sites),
//! the frame time and every frame's channel values — plus world joint frames by forward
//! kinematics ([`fk`]) and a writer whose output reads back to the same world positions.
//!
//! Conventions kept from the file, not converted: lengths in the file's unit, the file's
//! up axis, rotation channels in degrees composed in channel order (intrinsic: the local
//! rotation is `R(c1) * R(c2) * R(c3)`). Position channels replace the matching offset
//! component (a joint with position channels is placed by them, as MotionBuilder and
//! Blender write them); axes without a position channel keep the offset.
//! Conversion to the canonical frame is [`crate::rig::to_canonical`].
//!
//! Building a clip in code (the synthesizer does this): make [`BvhJoint`]s with
//! [`BvhJoint::new`] in depth-first file order (each joint's parent is the previous
//! joint or one of its ancestors), then [`Bvh::new`] with the flat frame values
//! (frame-major, each frame's channels in joint order then channel order), then
//! [`Bvh::save`] or [`Bvh::write_to`].

pub(crate) mod fk;
pub mod generate;
mod parse;
mod write;

pub use fk::{Fk, JointFrames};
pub use parse::BvhError;

use crate::error::MotionError;
use std::path::Path;

/// One animation channel of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    pub fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }

    /// Case-insensitive, as several exporters write `XPOSITION` or `xrotation`.
    pub fn from_name(s: &str) -> Option<Channel> {
        const ALL: [Channel; 6] =
            [Channel::Xposition, Channel::Yposition, Channel::Zposition, Channel::Xrotation, Channel::Yrotation, Channel::Zrotation];
        ALL.into_iter().find(|c| c.name().eq_ignore_ascii_case(s))
    }

    /// Axis index 0..3 (x, y, z).
    pub fn axis(self) -> usize {
        match self {
            Channel::Xposition | Channel::Xrotation => 0,
            Channel::Yposition | Channel::Yrotation => 1,
            Channel::Zposition | Channel::Zrotation => 2,
        }
    }

    pub fn is_rotation(self) -> bool {
        matches!(self, Channel::Xrotation | Channel::Yrotation | Channel::Zrotation)
    }
}

/// One joint of the hierarchy.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    pub name: String,
    /// Index of the parent joint in [`Bvh::joints`]; `None` for the root.
    pub parent: Option<usize>,
    /// Rest translation from the parent joint, in the parent's frame (file units).
    pub offset: [f64; 3],
    /// Channels in file order.
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel within a frame (set by [`Bvh::new`] / the parser).
    pub first_channel: usize,
    /// End Site offset in this joint's frame, when the joint ends in one.
    pub end_site: Option<[f64; 3]>,
}

impl BvhJoint {
    pub fn new(name: impl Into<String>, parent: Option<usize>, offset: [f64; 3], channels: Vec<Channel>) -> BvhJoint {
        BvhJoint { name: name.into(), parent, offset, channels, first_channel: 0, end_site: None }
    }

    pub fn with_end_site(mut self, offset: [f64; 3]) -> BvhJoint {
        self.end_site = Some(offset);
        self
    }
}

/// A parsed (or built) BVH clip.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    /// Joints in depth-first file order; `joints[0]` is the root.
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Frame-major channel values: frame `f`, channel `c` at `f * num_channels + c`.
    pub frames: Vec<f64>,
    num_channels: usize,
}

/// Deeper hierarchies than this are rejected (no real rig comes near; it bounds the
/// parser's work on hostile input).
pub const MAX_DEPTH: usize = 256;

impl Bvh {
    /// Assembles a clip, numbering the channels and checking the tree (depth-first order,
    /// unique names, no duplicate channels), the frame time and the values (finite, a whole
    /// number of frames, at least one frame).
    pub fn new(mut joints: Vec<BvhJoint>, frame_time: f64, frames: Vec<f64>) -> Result<Bvh, MotionError> {
        let bad = |m: String| Err(MotionError::Invalid(format!("BVH clip: {m}")));
        if joints.is_empty() {
            return bad("no joints".into());
        }
        let mut names = std::collections::HashSet::new();
        let mut ancestors: Vec<usize> = Vec::new();
        let mut next = 0;
        for (i, j) in joints.iter_mut().enumerate() {
            if !names.insert(j.name.clone()) {
                return bad(format!("joint name {:?} appears twice", j.name));
            }
            if j.name.trim().is_empty() || j.name.contains(['\n', '\r', '{', '}']) {
                return bad(format!("joint {i} has an unusable name {:?}", j.name));
            }
            match (i, j.parent) {
                (0, None) => {}
                (0, Some(_)) => return bad("the first joint must be the root (no parent)".into()),
                (_, None) => return bad(format!("joint {:?} has no parent but is not the first joint", j.name)),
                (_, Some(p)) => {
                    while ancestors.last().is_some_and(|&a| a != p) {
                        ancestors.pop();
                    }
                    if ancestors.is_empty() {
                        return bad(format!(
                            "joint {:?}: parent {p} is not an ancestor of the previous joint (joints must be in depth-first order)",
                            j.name
                        ));
                    }
                }
            }
            ancestors.push(i);
            if ancestors.len() > MAX_DEPTH {
                return bad(format!("hierarchy deeper than {MAX_DEPTH} joints"));
            }
            let mut seen = [false; 6];
            for c in &j.channels {
                let k = c.axis() + if c.is_rotation() { 3 } else { 0 };
                if seen[k] {
                    return bad(format!("joint {:?} lists channel {} twice", j.name, c.name()));
                }
                seen[k] = true;
            }
            if !j.offset.iter().chain(j.end_site.iter().flatten()).all(|v| v.is_finite()) {
                return bad(format!("joint {:?} has a non-finite offset", j.name));
            }
            j.first_channel = next;
            next += j.channels.len();
        }
        if !(frame_time.is_finite() && frame_time > 0.0) {
            return bad(format!("frame time {frame_time} is not a positive number"));
        }
        let nc = next;
        if nc == 0 {
            return bad("no channels".into());
        }
        if frames.is_empty() || !frames.len().is_multiple_of(nc) {
            return bad(format!("{} values are not a whole, non-zero number of {nc}-channel frames", frames.len()));
        }
        if let Some(k) = frames.iter().position(|v| !v.is_finite()) {
            return bad(format!("frame {} channel {} is not finite", k / nc, k % nc));
        }
        Ok(Bvh { joints, frame_time, frames, num_channels: nc })
    }

    /// Reads and parses a BVH file; errors name the file, line and column.
    pub fn load(path: &Path) -> Result<Bvh, MotionError> {
        let bytes = std::fs::read(path).map_err(|e| MotionError::io(path, e))?;
        Bvh::parse(&bytes).map_err(|e| MotionError::Bvh { path: path.display().to_string(), error: e })
    }

    /// Parses BVH text (UTF-8 or ASCII; joint names are the only free text).
    pub fn parse(text: &[u8]) -> Result<Bvh, BvhError> {
        parse::parse(text)
    }

    /// Writes the clip atomically (a killed run leaves no partial file).
    pub fn save(&self, path: &Path) -> Result<(), MotionError> {
        bodyhand_fileio::write_atomic_with(path, |f| {
            let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
            self.write_to(&mut w)?;
            std::io::Write::flush(&mut w)
        })
        .map_err(|e| MotionError::io(path, e))
    }

    pub fn num_channels(&self) -> usize {
        self.num_channels
    }

    pub fn num_frames(&self) -> usize {
        self.frames.len() / self.num_channels
    }

    pub fn fps(&self) -> f64 {
        1.0 / self.frame_time
    }

    /// The channel values of frame `f`.
    pub fn frame(&self, f: usize) -> &[f64] {
        &self.frames[f * self.num_channels..(f + 1) * self.num_channels]
    }

    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Children of each joint, in file order.
    pub fn children(&self) -> Vec<Vec<usize>> {
        let mut ch = vec![Vec::new(); self.joints.len()];
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(p) = j.parent {
                ch[p].push(i);
            }
        }
        ch
    }
}
