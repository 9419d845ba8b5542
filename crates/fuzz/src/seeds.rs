//! Seed inputs: one or more well-formed inputs per target, made from the project's own
//! data (a synthesized clip, the ao29 profile, the bundled configs and rig mappings,
//! packets as the senders encode them), so fuzzing starts past the parsers' first
//! checks. `cargo run --release --example write_fuzz_seeds` writes them into
//! `fuzz/corpus/<target>/seed-*`.

use bodyhand_motion::canonical::HumanClip;
use bodyhand_motion::synth::{synthesize_clip, Regime, SYNTH_FPS};
use std::path::Path;

/// (target, file name, bytes)
pub type Seed = (&'static str, String, Vec<u8>);

fn repo(rel: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(rel)
}

fn read(rel: &str) -> Vec<u8> {
    std::fs::read(repo(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// Keeps the first `n` frames of a BVH text (the header's frame count updated).
fn trim_bvh(text: &str, n: usize) -> String {
    let mut out = String::new();
    let mut motion_rows = None;
    for line in text.lines() {
        match motion_rows {
            None => {
                if line.trim_start().starts_with("Frames:") {
                    out.push_str(&format!("Frames: {n}\n"));
                    continue;
                }
                if line.trim_start().starts_with("Frame Time:") {
                    motion_rows = Some(0);
                }
                out.push_str(line);
                out.push('\n');
            }
            Some(k) if k < n => {
                out.push_str(line);
                out.push('\n');
                motion_rows = Some(k + 1);
            }
            Some(_) => break,
        }
    }
    out
}

fn short_clip(frames: usize) -> HumanClip {
    let synth = synthesize_clip(Regime::Manipulation, Regime::Manipulation.min_seconds(), 7).expect("a synthesized clip");
    let mut f = synth.canonical_frames();
    f.truncate(frames);
    HumanClip {
        name: "seed".into(),
        fps: SYNTH_FPS,
        frames: f,
        subject_height: synth.subject.height,
        source: "synthesized".into(),
        mapping: "soma".into(),
        regime: Some("manipulation".into()),
        flags: Default::default(),
        mirror_of: None,
    }
}

fn bytes_of(file: &str, write: impl FnOnce(&Path)) -> Vec<u8> {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let p = dir.path().join(file);
    write(&p);
    std::fs::read(&p).expect("the written seed")
}

fn bvh_seeds() -> Vec<Seed> {
    let synth = synthesize_clip(Regime::Locomotion, Regime::Locomotion.min_seconds(), 3).expect("a synthesized clip");
    let text = synth.to_bvh().expect("BVH").to_bvh_string();
    vec![("bvh", "seed-soma-3frames.bvh".into(), trim_bvh(&text, 3).into_bytes())]
}

fn smpl_seed() -> Seed {
    let t = 3;
    let mut z = bodyhand_fileio::npz::NpzOut::new();
    z.f64("poses", &[t, 156], (0..t * 156).map(|i| 0.01 * (i % 7) as f64).collect());
    z.f64("trans", &[t, 3], vec![0.0, 0.0, 0.9, 0.01, 0.0, 0.9, 0.02, 0.0, 0.9]);
    z.f64("betas", &[16], vec![0.0; 16]);
    z.f64("mocap_framerate", &[], vec![120.0]);
    z.bytes("gender", b"neutral".to_vec());
    ("smpl_npz", "seed-amass-3frames.npz".into(), z.to_bytes().expect("npz bytes"))
}

fn retarget_seed(clip: &HumanClip) -> Seed {
    use bodyhand_calibrate::{calibrate, Mode, PairSet};
    let robot = bodyhand_robot::Robot::load(repo("assets/robots/ao29/ao29.toml")).expect("ao29");
    let pairs_path = repo("assets/calibration/ao29_pairs.json");
    let pairs = PairSet::load(&pairs_path).expect("ao29 pairs");
    let cal = calibrate(&robot, &pairs, Mode::Triaxial, &pairs_path).expect("a calibration");
    let rt = bodyhand_retarget::Retargeter::new(&robot, &cal, Default::default()).expect("a retargeter");
    let out = rt.retarget(&mut rt.solver(), clip);
    ("retarget_npz", "seed-ao29-2frames.retarget.npz".into(), bytes_of("seed.retarget.npz", |p| out.save(p).expect("saved")))
}

fn packet_seeds() -> Vec<Seed> {
    use bodyhand_teleop::protocol::{encode, OperatorMode, XrPacket, FLAG_BODY, FLAG_LEFT_HAND, FLAG_RIGHT_HAND};
    let key = super::fuzz_key();
    let mut xr = XrPacket {
        seq: 7,
        time: 1.25,
        flags: FLAG_BODY | FLAG_LEFT_HAND | FLAG_RIGHT_HAND,
        stream_id: 3,
        mode: OperatorMode::default(),
        ..Default::default()
    };
    xr.body[0].pos = [0.0, 0.0, 0.95];
    let body_only = XrPacket { flags: FLAG_BODY, ..xr };
    let mut v: Vec<Seed> = vec![
        ("xr_packet", "seed-full.bin".into(), encode(&xr, None)),
        ("xr_packet", "seed-body-only.bin".into(), encode(&body_only, None)),
        ("xr_packet", "seed-signed.bin".into(), encode(&xr, Some(&key))),
    ];
    let targets: Vec<f64> = (0..61).map(|i| 0.01 * i as f64).collect();
    let cmd = bodyhand_teleop::CommandOut {
        seq: 9,
        time: 0.5,
        state: 0,
        tracking: true,
        engaged: true,
        estop: false,
        authority: 1.0,
        targets: &targets,
    };
    for (name, k) in [("seed-unsigned.bin", None), ("seed-signed.bin", Some(&key))] {
        let mut out = Vec::new();
        bodyhand_teleop::command_stream::encode_into(&cmd, 0, 1, k, &mut out);
        v.push(("command_packet", name.into(), out));
    }
    let state = bodyhand_teleop::state_stream::StatePacket {
        seq: 4,
        stream_id: 2,
        time: 3.0,
        names_hash: 0,
        base_quat: [1.0, 0.0, 0.0, 0.0],
        base_ang_vel: [0.0; 3],
        base_pos: Some([0.0, 0.0, 0.8]),
        joint_pos: vec![0.1; 29],
        joint_vel: vec![0.0; 29],
    };
    v.push(("state_packet", "seed-unsigned.bin".into(), bodyhand_teleop::state_stream::encode(&state, None)));
    v.push(("state_packet", "seed-signed.bin".into(), bodyhand_teleop::state_stream::encode(&state, Some(&key))));
    v
}

/// Every seed, in target order.
pub fn all() -> Vec<Seed> {
    let mut v = bvh_seeds();
    for rig in ["cmu", "mixamo", "soma"] {
        v.push(("rig_mapping", format!("seed-{rig}.toml"), read(&format!("assets/rigs/{rig}.toml"))));
    }
    v.push(smpl_seed());
    let clip = short_clip(2);
    v.push((
        "hclip",
        "seed-2frames.hclip".into(),
        bytes_of("seed.hclip", |p| bodyhand_motion::clipfile::save_clip(&clip, p).expect("saved")),
    ));
    v.push(retarget_seed(&clip));
    v.push(("robot_profile", "seed-ao29.toml".into(), read("assets/robots/ao29/ao29.toml")));
    for c in ["residual", "tracker", "cartpole"] {
        v.push(("train_config", format!("seed-{c}.toml"), read(&format!("configs/{c}.toml"))));
    }
    v.push(("teleop_config", "seed-teleop.toml".into(), read("configs/teleop.toml")));
    v.extend(packet_seeds());
    v
}

/// Whether `target`'s parser accepts `data` (a seed must be accepted).
pub fn accepted(target: &str, data: &[u8]) -> bool {
    super::target(target).is_some_and(|t| (t.run)(data))
}
