//! `bodyhand teleop replay` as a user runs it: a clip streamed over localhost UDP as
//! valid XR packets with seeded loss, JSON counts that match what arrived, and
//! one-line errors for bad input.

use bodyhand_motion::canonical::{ClipFlags, HumanClip};
use bodyhand_motion::synth::{synthesize_clip, Regime, SYNTH_FPS};
use bodyhand_teleop::protocol::decode;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn bodyhand() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_bodyhand"));
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
    c
}

/// configs/teleop.toml with the loop ending 0.5 s after the stream does (tests end quickly).
fn short_stream_end_config(dir: &Path) -> PathBuf {
    let cfg = dir.join("teleop.toml");
    let base = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/teleop.toml")).unwrap();
    std::fs::write(&cfg, base.replace("stream_end_s = 3.0", "stream_end_s = 0.5")).unwrap();
    cfg
}

fn write_clip(dir: &Path) -> PathBuf {
    let s = synthesize_clip(Regime::LowActivity, 2.0, 8).unwrap();
    let clip = HumanClip {
        name: "replay-test".into(),
        fps: SYNTH_FPS,
        frames: s.canonical_frames(),
        subject_height: s.subject.height,
        source: "synth".into(),
        mapping: "synth".into(),
        regime: Some("low-activity".into()),
        flags: ClipFlags::default(),
        mirror_of: None,
    };
    let p = dir.join("clip.hclip");
    bodyhand_motion::clipfile::save_clip(&clip, &p).unwrap();
    p
}

fn replay_into_socket(clip: &Path, seed: &str) -> (serde_json::Value, Vec<u32>) {
    let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
    rx.set_read_timeout(Some(Duration::from_millis(300))).unwrap();
    let to = format!("udp://{}", rx.local_addr().unwrap());
    let child = bodyhand()
        .args(["teleop", "replay", clip.to_str().unwrap(), "--to", &to, "--drop", "0.2", "--jitter", "30", "--seed", seed, "--speed", "4", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut seqs = Vec::new();
    let mut buf = vec![0u8; 65536];
    while let Ok(n) = rx.recv(&mut buf) {
        let p = decode(&buf[..n]).expect("replay sends valid packets");
        assert!(p.body_valid() && p.hand_valid(0) && p.hand_valid(1));
        seqs.push(p.seq);
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    (serde_json::from_slice(&out.stdout).unwrap(), seqs)
}

/// Starts `teleop --sim --json` with `args` on a free localhost port, replays `clip` into
/// it in real time, and returns its JSON summary once the stream has ended.
fn replay_into_sim(clip: &Path, args: &[&str]) -> serde_json::Value {
    let listen = UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap(); // a free port
    let teleop = bodyhand()
        .arg("teleop")
        .args(args)
        .args(["--listen", &format!("udp://{listen}"), "--sim", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let replay = bodyhand().args(["teleop", "replay", clip.to_str().unwrap(), "--to", &format!("udp://{listen}")]).output().unwrap();
    assert!(replay.status.success(), "{}", String::from_utf8_lossy(&replay.stderr));
    let out = teleop.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn replay_streams_valid_packets_with_seeded_loss() {
    let dir = tempfile::tempdir().unwrap();
    let clip = write_clip(dir.path());
    let (v, seqs) = replay_into_socket(&clip, "3");
    let samples = v["samples"].as_u64().unwrap();
    assert_eq!(samples, 121, "2 s at 60 Hz");
    let sent = v["packets_sent"].as_u64().unwrap();
    let dropped = v["packets_dropped"].as_u64().unwrap();
    assert_eq!(sent + dropped, samples);
    assert!(dropped > 5 && dropped < 50, "about 20% dropped: {dropped}");
    assert_eq!(seqs.len() as u64, sent, "every sent packet arrived on localhost");
    // 30 ms jitter at 4x speed (packets 4 ms apart) reorders packets.
    assert!(v["packets_reordered"].as_u64().unwrap() > 0);
    assert!(seqs.windows(2).any(|w| w[1] < w[0]), "arrival order differs from sequence order");
    // Same seed, same loss pattern.
    let (v2, seqs2) = replay_into_socket(&clip, "3");
    assert_eq!(v2["packets_dropped"], v["packets_dropped"]);
    let (mut a, mut b) = (seqs.clone(), seqs2);
    a.sort();
    b.sort();
    assert_eq!(a, b);
}

#[test]
fn bad_input_gives_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let clip = write_clip(dir.path());
    for (args, needle) in [
        (vec!["teleop", "replay", "missing.hclip", "--to", "udp://127.0.0.1:9"], "missing.hclip"),
        (vec!["teleop", "replay", clip.to_str().unwrap(), "--to", "tcp://127.0.0.1:9"], "--to"),
        (vec!["teleop", "replay", clip.to_str().unwrap(), "--to", "udp://127.0.0.1:9", "--drop", "1.5"], "drop"),
        (vec!["teleop", "--listen", "nonsense", "--send", "udp://127.0.0.1:9"], "--listen"),
        (vec!["teleop", "--listen", "udp://127.0.0.1:0", "--send", "udp://127.0.0.1:9", "--config", "missing.toml"], "missing.toml"),
    ] {
        let out = bodyhand().args(&args).output().unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<_> = err.lines().collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(lines[0].contains(needle), "{args:?}: {err}");
        assert!(out.stdout.is_empty());
    }
}

#[test]
fn live_teleop_sends_safe_commands_for_a_replayed_stream() {
    let dir = tempfile::tempdir().unwrap();
    let clip = write_clip(dir.path());
    let calib = dir.path().join("calib.json");
    let out = bodyhand().args(["calibrate", "--out", calib.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let cfg = short_stream_end_config(dir.path());

    let robot_rx = UdpSocket::bind("127.0.0.1:0").unwrap();
    robot_rx.set_read_timeout(Some(Duration::from_millis(500))).unwrap();
    let listen = UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap(); // a free port
    let teleop = bodyhand()
        .args(["teleop", "--calib", calib.to_str().unwrap(), "--config", cfg.to_str().unwrap(), "--listen", &format!("udp://{listen}")])
        .args(["--send", &format!("udp://{}", robot_rx.local_addr().unwrap()), "--duration", "20", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The loop sends from its first tick (holding the default pose until the stream is live).
    let mut buf = vec![0u8; 4096];
    let n = robot_rx.recv(&mut buf).expect("command stream started");
    let first = bodyhand_teleop::command_stream::decode(&buf[..n]).unwrap();
    assert_eq!(first.targets.len(), 61);
    assert_eq!(first.state, 2, "lost until the stream arrives");
    let replay = bodyhand().args(["teleop", "replay", clip.to_str().unwrap(), "--to", &format!("udp://{listen}"), "--drop", "0.1", "--jitter", "20", "--seed", "2"]).output().unwrap();
    assert!(replay.status.success(), "{}", String::from_utf8_lossy(&replay.stderr));
    let mut cmds = vec![first];
    while let Ok(n) = robot_rx.recv(&mut buf) {
        cmds.push(bodyhand_teleop::command_stream::decode(&buf[..n]).unwrap());
    }
    let out = teleop.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["ticks", "deadline_misses", "packets_dropped", "limit_violations", "rate_violations"] {
        assert!(v[key].is_u64(), "{key} missing: {v}");
    }
    assert!(v["packets_accepted"].as_u64().unwrap() > 80);
    assert_eq!(v["final_state"], "lost", "the loop ended because the stream ended");
    assert!(v["latency_us"]["p99"].as_f64().unwrap() > 0.0);
    // What the robot side received: live commands, one hash, within the joint limits.
    assert!(cmds.iter().any(|c| c.state == 0));
    let hash = u64::from_str_radix(v["joint_names_hash"].as_str().unwrap(), 16).unwrap();
    assert!(cmds.iter().all(|c| c.names_hash == hash && c.targets.iter().all(|t| t.is_finite())));
    let robot = bodyhand_robot::Robot::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/ao29/ao29.toml")).unwrap();
    let limits: Vec<[f64; 2]> = robot.body_joints.iter().chain(&robot.hand_joints).map(|j| j.range).collect();
    for c in &cmds {
        for (t, r) in c.targets.iter().zip(&limits) {
            assert!(*t >= r[0] && *t <= r[1]);
        }
    }
    assert!(cmds.windows(2).all(|w| w[1].seq == w[0].seq + 1 || w[1].seq > w[0].seq), "ticks in order on localhost");
}

#[test]
fn live_teleop_steps_the_plant_with_sim() {
    let dir = tempfile::tempdir().unwrap();
    let clip = write_clip(dir.path());
    let calib = dir.path().join("calib.json");
    assert!(bodyhand().args(["calibrate", "--out", calib.to_str().unwrap()]).output().unwrap().status.success());
    let cfg = short_stream_end_config(dir.path());
    let rrd = dir.path().join("run.rrd");
    let args = ["--calib", calib.to_str().unwrap(), "--config", cfg.to_str().unwrap(), "--duration", "20", "--record", rrd.to_str().unwrap()];
    let v = replay_into_sim(&clip, &args);
    assert_eq!(v["output"], "sim");
    assert_eq!(v["sim"]["control_steps"], v["ticks"]);
    assert_eq!(v["sim"]["diverged"], false);
    assert!(v["packets_accepted"].as_u64().unwrap() > 100);
    assert!(v["sim"]["root_height_min_m"].as_f64().unwrap() > 0.4, "the harnessed robot stays up: {}", v["sim"]);
    // One recorded frame per tick.
    assert_eq!(v["recording"]["frames"], v["ticks"]);
    assert_eq!(&std::fs::read(&rrd).unwrap()[..4], b"RRF2");
}

/// A held-out suite motion replayed over localhost UDP into `teleop --sim` is scored with
/// the eval metrics, and they agree with `bodyhand eval` of the same motion within 10%:
/// for Residual Off, for a residual policy whose output heads are not zero (so any
/// difference between the offline and the live observation or merge shows), and with a
/// learned tracker loaded from an ONNX file another tool wrote.
#[test]
fn live_sim_metrics_match_the_offline_eval_of_the_same_clip() {
    let dir = tempfile::tempdir().unwrap();
    let suite = dir.path().join("suite");
    let out = bodyhand()
        .args(["suite", "build", "--out", suite.to_str().unwrap(), "--per-regime", "1", "--regimes", "close-bimanual", "--spare", "3", "--seed", "9001", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let manifest: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(suite.join("suite.json")).unwrap()).unwrap();
    let name = manifest["motions"][0]["name"].as_str().unwrap().to_string();
    let bvh = suite.join("corpus").join(format!("{name}.bvh"));

    // An untrained residual run with randomly initialized output projections.
    let runs = dir.path().join("runs");
    let base = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/residual.toml")).unwrap();
    let cfg_text = base
        .replace("corpus = \"runs/train_corpus\"", &format!("corpus = \"{}\"", suite.display()))
        .replace("num_envs = 128", "num_envs = 4")
        .replace("max_iterations = 1000", "max_iterations = 0")
        .replace("zero_init_actor_output = true", "zero_init_actor_output = false");
    assert!(cfg_text.contains("max_iterations = 0") && cfg_text.contains("zero_init_actor_output = false"));
    let train_cfg = dir.path().join("full.toml");
    std::fs::write(&train_cfg, cfg_text).unwrap();
    let out = bodyhand().args(["train", "--config", train_cfg.to_str().unwrap(), "--out", runs.join("full").to_str().unwrap(), "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(runs.join("full/plant.toml").is_file() && runs.join("full/gate.toml").is_file(), "the run keeps its configurations");

    let tracker = Path::new(env!("CARGO_MANIFEST_DIR")).join("../plant/tests/data/tracker_ao29.onnx");
    let eval = |extra: &[&str]| -> serde_json::Value {
        let out = bodyhand().args(["eval", "--suite", suite.to_str().unwrap(), "--replicas", "1", "--no-randomize", "--runs", runs.to_str().unwrap(), "--json"]).args(extra).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let offline = eval(&["--conditions", "residual-off,full"]);
    assert_eq!(offline["tracker"]["name"], "reference");
    assert_eq!(offline["harness_strength"], 1.0);
    let off = offline["conditions"]["residual-off"].clone();
    let full = offline["conditions"]["full"].clone();
    let moved = |k: &str| (full[k].as_f64().unwrap() - off[k].as_f64().unwrap()).abs() / off[k].as_f64().unwrap();
    assert!(moved("wrist_dist_cm") > 0.02 || moved("wrist_rot_deg") > 0.02, "the random heads change the motion: off {off}, full {full}");
    let with_tracker = eval(&["--conditions", "residual-off", "--tracker", tracker.to_str().unwrap()]);
    assert_eq!(with_tracker["tracker"]["name"], "tracker_ao29");

    let out = bodyhand().args(["motion", "inspect", bvh.to_str().unwrap(), "--json"]).output().unwrap();
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let height = info["subject_height_m"].as_f64().unwrap().to_string();

    let cfg = short_stream_end_config(dir.path());
    let calib = suite.join("calibration.json");
    let common = ["--calib", calib.to_str().unwrap(), "--subject-height", &height, "--config", cfg.to_str().unwrap(), "--duration", "40"];
    let full_dir = runs.join("full");
    let cases: [(&str, &serde_json::Value, Vec<&str>); 3] = [
        ("residual-off", &off, vec![]),
        ("full", &full, vec!["--policy", full_dir.to_str().unwrap()]),
        ("residual-off, learned tracker", &with_tracker["conditions"]["residual-off"], vec!["--tracker", tracker.to_str().unwrap()]),
    ];
    for (label, offline, extra) in cases {
        let args: Vec<&str> = common.iter().copied().chain(extra).collect();
        let v = replay_into_sim(&bvh, &args);
        let live = &v["sim"]["metrics"];
        eprintln!("{label}: offline: {offline}\nlive: {live}\nmeasured ticks: {}, deadline misses: {}, latency: {}", v["sim"]["measured_ticks"], v["deadline_misses"], v["latency_us"]);
        assert_eq!(live["success_rate"], offline["success_rate"], "{label}");
        assert!(v["sim"]["measured_ticks"].as_u64().unwrap() > 500, "12 s at 50 Hz, less the buffer: {}", v["sim"]);
        assert_eq!(v["harness_strength"], 1.0);
        // Relative 10%; the root errors of a standing motion are a millimetre and a few
        // tenths of a degree, so they may also agree to within 2 mm / 0.25 deg.
        for (key, floor) in [("wrist_dist_cm", 0.0), ("wrist_rot_deg", 0.0), ("interhand_tips_cm", 0.0), ("thumb_tips_cm", 0.0), ("root_xy_m", 0.002), ("root_ori_deg", 0.25)] {
            let (a, b) = (live[key].as_f64().unwrap(), offline[key].as_f64().unwrap());
            assert!((a - b).abs() <= (0.10 * b.abs()).max(floor), "{label}: {key}: live {a} vs offline {b}");
        }
    }

    // A tracker made for another robot is refused with one line naming a joint it lacks.
    let other = Path::new(env!("CARGO_MANIFEST_DIR")).join("../plant/tests/data/tracker_other_robot.onnx");
    let out = bodyhand().args(["eval", "--suite", suite.to_str().unwrap(), "--replicas", "1", "--tracker", other.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("left_hip_pitch_joint"), "{err}");
}
