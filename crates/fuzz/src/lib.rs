//! Fuzz targets. In: arbitrary bytes, as a file or datagram from outside would bring them.
//! Out: nothing — a target returns normally for every input, accepted or refused, and
//! panics only when a parser panics or an invariant of what it accepted breaks (a parsed
//! BVH or clip must write and read back; a decoded datagram must re-encode to itself).
//!
//! The same functions run under libFuzzer (`cargo xtask fuzz`, the `fuzz/` crate at the
//! repository root, nightly toolchain) and replay the checked-in corpus
//! (`fuzz/corpus/<target>/`) in the normal test suite on stable.

use std::path::{Path, PathBuf};

pub mod seeds;

/// A named fuzz target.
pub struct Target {
    pub name: &'static str,
    /// Runs the parser on the input; true when it accepts it.
    pub run: fn(&[u8]) -> bool,
}

/// Every target; `fuzz/` builds one libFuzzer binary per entry.
pub const TARGETS: &[Target] = &[
    Target { name: "bvh", run: bvh },
    Target { name: "rig_mapping", run: rig_mapping },
    Target { name: "smpl_npz", run: smpl_npz },
    Target { name: "hclip", run: hclip },
    Target { name: "retarget_npz", run: retarget_npz },
    Target { name: "robot_profile", run: robot_profile },
    Target { name: "train_config", run: train_config },
    Target { name: "teleop_config", run: teleop_config },
    Target { name: "xr_packet", run: xr_packet },
    Target { name: "command_packet", run: command_packet },
    Target { name: "state_packet", run: state_packet },
];

pub fn target(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

/// The checked-in corpus folder of a target.
pub fn corpus_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus").join(name)
}

/// A folder for the file-based parsers' inputs, one per thread (in memory where the
/// system has /dev/shm), holding a copy of the ao29 MJCF for the profile target. Per
/// thread, because the test harness runs the corpus replay and the seed check at once
/// in one process, and each writes its inputs under the same names.
fn scratch() -> PathBuf {
    thread_local! {
        static DIR: tempfile::TempDir = {
            let shm = Path::new("/dev/shm");
            let dir = if shm.is_dir() { tempfile::tempdir_in(shm) } else { tempfile::tempdir() }.expect("a scratch folder");
            let ao29 = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/ao29");
            for f in ["ao29.xml", "hands.toml"] {
                std::fs::copy(ao29.join(f), dir.path().join(f)).expect("the ao29 model files");
            }
            dir
        };
    }
    DIR.with(|d| d.path().to_path_buf())
}

fn as_file(data: &[u8], name: &str) -> PathBuf {
    let p = scratch().join(name);
    std::fs::write(&p, data).expect("scratch file written");
    p
}

/// BVH text. Accepted files run forward kinematics and survive a write/read round trip
/// with the same joints and frame count.
pub fn bvh(data: &[u8]) -> bool {
    use bodyhand_motion::bvh::{Bvh, Fk};
    let Ok(b) = Bvh::parse(data) else { return false };
    let mut fk = Fk::new(&b);
    for f in 0..b.num_frames().min(4) {
        fk.frame(f);
    }
    let back = Bvh::parse(b.to_bvh_string().as_bytes()).expect("a written BVH reads back");
    assert_eq!(back.num_frames(), b.num_frames());
    assert_eq!(back.joints.len(), b.joints.len());
    true
}

/// A rig mapping (TOML).
pub fn rig_mapping(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else { return false };
    bodyhand_motion::rig::RigMapping::parse(text, Path::new("fuzz-rig.toml")).is_ok()
}

/// An AMASS / GRAB parameter file (`.npz`).
pub fn smpl_npz(data: &[u8]) -> bool {
    bodyhand_motion::smpl::SmplParams::load(&as_file(data, "params.npz")).is_ok()
}

/// The canonical clip file (`.hclip`). Accepted clips save and load back.
pub fn hclip(data: &[u8]) -> bool {
    use bodyhand_motion::clipfile::{load_clip, save_clip};
    let Ok(clip) = load_clip(&as_file(data, "clip.hclip")) else { return false };
    let again = scratch().join("again.hclip");
    if save_clip(&clip, &again).is_ok() {
        let back = load_clip(&again).expect("a saved clip loads back");
        assert_eq!(back.frames.len(), clip.frames.len());
    }
    true
}

/// A retargeted clip (`.retarget.npz`).
pub fn retarget_npz(data: &[u8]) -> bool {
    bodyhand_retarget::RetargetedClip::load(&as_file(data, "clip.retarget.npz")).is_ok()
}

/// A robot profile (TOML) next to the ao29 MJCF, loaded and validated against it.
pub fn robot_profile(data: &[u8]) -> bool {
    bodyhand_robot::Robot::load(as_file(data, "profile.toml")).is_ok()
}

/// A training configuration (TOML).
pub fn train_config(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else { return false };
    bodyhand_policy::TrainConfig::parse(text, "fuzz.toml").is_ok()
}

/// The teleop runtime's configuration (TOML).
pub fn teleop_config(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else { return false };
    bodyhand_teleop::TeleopConfig::parse(text).is_ok()
}

/// An XR operator datagram. Accepted unsigned ones re-encode to the same bytes; the tag
/// check runs on every datagram.
pub fn xr_packet(data: &[u8]) -> bool {
    use bodyhand_teleop::protocol::{decode, encode};
    let _ = fuzz_key().verify_datagram(data);
    let Ok(p) = decode(data) else { return false };
    if !p.tagged() {
        assert_eq!(encode(&p, None), data, "an unsigned XR packet re-encodes to itself");
        assert_eq!(decode(&encode(&p, None)).expect("re-decodes"), p);
    }
    true
}

/// A command datagram (runtime to robot bridge).
pub fn command_packet(data: &[u8]) -> bool {
    use bodyhand_teleop::command_stream::{decode, CommandCheck};
    let decoded = decode(data);
    let mut unsigned = CommandCheck::new(None, 0);
    let accepted = unsigned.accept(data);
    if let (Ok(p), Ok(q)) = (&decoded, &accepted) {
        assert_eq!(p.targets.len(), q.targets.len());
    }
    let mut signed = CommandCheck::new(Some(fuzz_key()), 0);
    let _ = signed.accept(data);
    decoded.is_ok()
}

/// A robot state datagram (robot bridge to runtime).
pub fn state_packet(data: &[u8]) -> bool {
    let _ = fuzz_key().verify_datagram(data);
    let Ok(h) = bodyhand_teleop::state_stream::decode_header(data) else { return false };
    assert!(h.time.is_finite());
    assert!(h.base_quat.iter().all(|x| x.is_finite()));
    true
}

fn fuzz_key() -> bodyhand_teleop::LinkKey {
    bodyhand_teleop::LinkKey::from_bytes(b"bodyhand fuzzing key, 32 bytes!!").expect("a 32-byte key")
}
