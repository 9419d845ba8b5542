//! Rerun recordings (`.rrd`, open with `rerun FILE`) of plant episodes and live teleop
//! runs.
//!
//! In: per control frame, the human reference (canonical skeleton and both hands), the
//! robot's body positions with their kinematic tree, and named scalars (the per-frame
//! geometry errors, gates, latency). Out: one `.rrd` file, written under a temporary
//! name and renamed on [`EpisodeRecording::finish`], so a failed run leaves no partial
//! recording behind.
//!
//! Writing `.rrd` needs the `rerun` feature (`cargo build --release --features rerun`):
//! the rerun SDK brings some 290 crates of its own, half of the command's dependency tree,
//! for a viewer aid, so a default build leaves it out and [`EpisodeRecording::create`]
//! refuses with one line saying how to build it in.
//!
//! Entity layout: `world/human/body` (joints + bones), `world/human/hands/{left,right}`,
//! per robot (one per condition, e.g. `residual-off` and `full`, so they play side by
//! side as a synchronized comparison) `world/ROBOT/bodies` (body origins +
//! parent links) and `world/ROBOT/sites/NAME` (named point sets, e.g. fingertips),
//! `errors/ROBOT/NAME` and `signals/NAME` (scalars). Timelines: `frame` (control tick)
//! and `time` (seconds). World Z-up, metres.

use bodyhand_motion::canonical::{HumanFrame, BODY_PARENTS};
use std::path::{Path, PathBuf};

/// Why a recording could not be written. Each names the recording's file; a rerun
/// failure keeps rerun's error as its source.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{}: the folder {} does not exist", file.display(), dir.display())]
    NoFolder { file: PathBuf, dir: PathBuf },
    #[error("{}: not a file path", file.display())]
    NotAFile { file: PathBuf },
    #[error("{}: .rrd recordings need bodyhand built with the `rerun` feature (cargo build --release --features rerun)", file.display())]
    NotBuilt { file: PathBuf },
    #[error("{}: cannot start a rerun recording", file.display())]
    Start { file: PathBuf, source: BoxedError },
    #[error(transparent)]
    Log(BoxedError),
    #[error("{}: flushing the recording", file.display())]
    Flush { file: PathBuf, source: BoxedError },
    #[error("{}: cannot move the recording into place", file.display())]
    Move { file: PathBuf, source: std::io::Error },
}

/// rerun's own error, kept as the source.
pub type BoxedError = Box<dyn std::error::Error + Send + Sync>;

pub type Result<T, E = RecordError> = std::result::Result<T, E>;

#[cfg(feature = "rerun")]
mod rrd;
#[cfg(not(feature = "rerun"))]
#[path = "rrd_unavailable.rs"]
mod rrd;
use rrd::RrdStream;

/// The hand bones of the 21-keypoint hand: each finger chains from the wrist.
const HAND_BONES: [(usize, usize); 20] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 4),
    (0, 5),
    (5, 6),
    (6, 7),
    (7, 8),
    (0, 9),
    (9, 10),
    (10, 11),
    (11, 12),
    (0, 13),
    (13, 14),
    (14, 15),
    (15, 16),
    (0, 17),
    (17, 18),
    (18, 19),
    (19, 20),
];

const HUMAN_RGB: [u8; 3] = [80, 160, 255];
const ROBOT_RGB: [u8; 3] = [255, 140, 40];

/// A recording being written. Every `log_*` call applies to the frame set by the last
/// [`set_frame`](Self::set_frame).
pub struct EpisodeRecording {
    rec: RrdStream,
    tmp: PathBuf,
    path: PathBuf,
    /// Robot body links (child, parent) of the last `robot_tree`.
    links: Vec<(usize, usize)>,
    frames: u64,
}

impl EpisodeRecording {
    /// Starts a recording that will be saved at `path` (its folder must exist).
    pub fn create(path: &Path, application: &'static str) -> Result<EpisodeRecording> {
        let tmp = Self::check_target(path)?;
        let rec = RrdStream::create(path, &tmp, application)?;
        Ok(EpisodeRecording { rec, tmp, path: path.to_path_buf(), links: Vec::new(), frames: 0 })
    }

    /// Checks, before any work is done, that a recording can be started at `path` (its
    /// folder exists, it names a file, this build writes `.rrd`); returns the temporary
    /// path it is written under.
    pub fn check_target(path: &Path) -> Result<PathBuf> {
        let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        if !dir.is_dir() {
            return Err(RecordError::NoFolder { file: path.to_path_buf(), dir: dir.to_path_buf() });
        }
        let name = path.file_name().ok_or_else(|| RecordError::NotAFile { file: path.to_path_buf() })?;
        if !cfg!(feature = "rerun") {
            return Err(RecordError::NotBuilt { file: path.to_path_buf() });
        }
        Ok(dir.join(format!(".{}.tmp{}", name.to_string_lossy(), std::process::id())))
    }

    /// The robot's kinematic tree: `parents[b]` is body `b`'s parent (None for the
    /// world body and for bodies attached to it). Call once before `log_robot`.
    pub fn robot_tree(&mut self, parents: &[Option<usize>]) {
        self.links = parents.iter().enumerate().filter_map(|(b, p)| p.map(|p| (b, p))).collect();
    }

    /// Moves to control frame `frame` at `time_s` seconds.
    pub fn set_frame(&mut self, frame: i64, time_s: f64) {
        self.rec.set_frame(frame, time_s.max(0.0));
        self.frames += 1;
    }

    /// The human reference of this frame: skeleton and both hands.
    pub fn log_human(&mut self, human: &HumanFrame) -> Result<()> {
        let joints: Vec<[f32; 3]> = human.body_pos.iter().map(|p| f32x3(*p)).collect();
        let bones: Vec<[[f32; 3]; 2]> = BODY_PARENTS.iter().enumerate().filter_map(|(j, p)| p.map(|p| [joints[j], joints[p]])).collect();
        self.rec.points("world/human/body/joints", &joints, 0.02, HUMAN_RGB)?;
        self.rec.lines("world/human/body/bones", &bones, HUMAN_RGB)?;
        for (side, hand) in ["left", "right"].iter().zip(&human.hands) {
            let kp: Vec<[f32; 3]> = hand.keypoints.iter().map(|p| f32x3(*p)).collect();
            let bones: Vec<[[f32; 3]; 2]> = HAND_BONES.iter().map(|&(a, b)| [kp[a], kp[b]]).collect();
            self.rec.points(&format!("world/human/hands/{side}/keypoints"), &kp, 0.005, HUMAN_RGB)?;
            self.rec.lines(&format!("world/human/hands/{side}/bones"), &bones, HUMAN_RGB)?;
        }
        Ok(())
    }

    /// Robot `robot`'s body origins (world, one per body of the tree given to `robot_tree`).
    pub fn log_robot(&mut self, robot: &str, body_pos: &[[f64; 3]]) -> Result<()> {
        let pts: Vec<[f32; 3]> = body_pos.iter().map(|p| f32x3(*p)).collect();
        let links: Vec<[[f32; 3]; 2]> =
            self.links.iter().filter(|(b, p)| *b < pts.len() && *p < pts.len()).map(|&(b, p)| [pts[b], pts[p]]).collect();
        self.rec.points(&format!("world/{robot}/bodies/origins"), &pts, 0.015, ROBOT_RGB)?;
        self.rec.lines(&format!("world/{robot}/bodies/links"), &links, ROBOT_RGB)?;
        Ok(())
    }

    /// A named set of robot `robot`'s points (e.g. `fingertips`), drawn as small spheres.
    pub fn log_robot_points(&mut self, robot: &str, name: &str, points: &[[f64; 3]]) -> Result<()> {
        let pts: Vec<[f32; 3]> = points.iter().map(|p| f32x3(*p)).collect();
        self.rec.points(&format!("world/{robot}/sites/{name}"), &pts, 0.008, ROBOT_RGB)?;
        Ok(())
    }

    /// A per-frame error of robot `robot` (plotted under `errors/ROBOT/`).
    pub fn log_error(&mut self, robot: &str, name: &str, value: f64) -> Result<()> {
        self.log_scalar(&format!("errors/{robot}/{name}"), value)
    }

    /// Any other per-frame signal (gates, authority, latency), under `signals/`.
    pub fn log_signal(&mut self, name: &str, value: f64) -> Result<()> {
        self.log_scalar(&format!("signals/{name}"), value)
    }

    fn log_scalar(&mut self, path: &str, value: f64) -> Result<()> {
        if value.is_finite() {
            self.rec.scalar(path, value)?;
        }
        Ok(())
    }

    /// Frames set so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Flushes the recording and moves it to its final path.
    pub fn finish(mut self) -> Result<PathBuf> {
        self.rec.close(&self.path)?;
        std::fs::rename(&self.tmp, &self.path).map_err(|source| RecordError::Move { file: self.path.clone(), source })?;
        Ok(self.path.clone())
    }
}

impl Drop for EpisodeRecording {
    fn drop(&mut self) {
        // After `finish` the temporary is gone; on an error path it is removed.
        let _ = std::fs::remove_file(&self.tmp);
    }
}

fn f32x3(p: [f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

#[cfg(test)]
mod tests {
    use super::*;
    #[cfg(feature = "rerun")]
    use bodyhand_motion::canonical::HandFrame;

    #[cfg(feature = "rerun")]
    fn frame(x: f64) -> HumanFrame {
        let mut body_pos = [[0.0; 3]; 22];
        for (j, p) in body_pos.iter_mut().enumerate() {
            *p = [x, 0.01 * j as f64, 0.05 * j as f64];
        }
        let hand = HandFrame { keypoints: [[x, 0.2, 1.0]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] };
        HumanFrame { body_pos, body_quat: [[1.0, 0.0, 0.0, 0.0]; 22], hands: [hand; 2] }
    }

    #[cfg(feature = "rerun")]
    #[test]
    fn writes_a_readable_rrd_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episode.rrd");
        let mut r = EpisodeRecording::create(&path, "bodyhand_test").unwrap();
        r.robot_tree(&[None, Some(0), Some(1)]);
        for k in 0..10 {
            r.set_frame(k, k as f64 * 0.02);
            r.log_human(&frame(k as f64 * 0.01)).unwrap();
            r.log_robot("residual-off", &[[0.0; 3], [0.0, 0.0, 0.5], [0.0, 0.1, 0.9]]).unwrap();
            r.log_error("residual-off", "wrist_dist_cm", 1.0 + k as f64).unwrap();
            r.log_signal("gate_manip", 0.5).unwrap();
        }
        assert_eq!(r.frames(), 10);
        let out = r.finish().unwrap();
        let bytes = std::fs::read(&out).unwrap();
        assert!(bytes.len() > 1000, "{} bytes", bytes.len());
        assert_eq!(&bytes[..4], b"RRF2", "rerun file magic");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "only the recording: {names:?}");
    }

    #[test]
    fn a_missing_folder_is_one_clear_error() {
        let err = EpisodeRecording::create(Path::new("/nonexistent-dir/x.rrd"), "t").err().unwrap().to_string();
        assert!(err.contains("/nonexistent-dir"), "{err}");
    }

    #[cfg(not(feature = "rerun"))]
    #[test]
    fn without_the_rerun_feature_create_refuses_in_one_line_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episode.rrd");
        let err = EpisodeRecording::create(&path, "bodyhand_test").err().unwrap().to_string();
        assert!(err.starts_with(&path.display().to_string()) && err.contains("--features rerun") && !err.contains('\n'), "{err}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing written");
    }
}
