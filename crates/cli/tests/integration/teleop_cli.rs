//! `bodyhand teleop` and `bodyhand teleop replay` as a user runs them: a clip streamed
//! over localhost UDP as valid (signed) XR packets with seeded loss, JSON counts that
//! match what arrived, one-line errors for bad input and a missing or short link key;
//! the live loop on `--send` against a robot on localhost that answers with its signed
//! state, whose every command is checked against each group's rate limit across a
//! sender restart and a backwards clock step; and on `--sim`. The loops that are checked tick
//! by the operator's stream (`--clock stream`), so a loaded machine delays ticks instead of
//! skipping them. The tests wait on
//! readiness (the "listening on" line, the first packet, a process's exit), never on
//! sleeps or wall-clock deadlines.

use bodyhand_motion::canonical::{ClipFlags, HumanClip};
use bodyhand_motion::ops::sample;
use bodyhand_motion::synth::{synthesize_clip, Regime, SYNTH_FPS};
use bodyhand_teleop::command_stream::{names_hash, CommandCheck, CommandPacket};
use bodyhand_teleop::convert::CanonicalToXr;
use bodyhand_teleop::protocol::{decode, encode, XrPacket};
use bodyhand_teleop::state_stream::StatePacket;
use bodyhand_teleop::LinkKey;
use std::io::BufRead;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use crate::common;
use common::bodyhand;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// configs/teleop.toml with the loop ending 0.5 s after the stream does (tests end quickly).
fn short_stream_end_config(dir: &Path) -> PathBuf {
    let cfg = dir.join("teleop.toml");
    let base = std::fs::read_to_string(root().join("configs/teleop.toml")).unwrap();
    std::fs::write(&cfg, base.replace("stream_end_s = 3.0", "stream_end_s = 0.5")).unwrap();
    cfg
}

const KEY_HEX: &str = "8f1c2a9e4b7d6035f0e1d2c3b4a59687a1b2c3d4e5f60718293a4b5c6d7e8f90";

/// A link key file (hex), and the same key.
fn write_key(dir: &Path) -> (PathBuf, LinkKey) {
    let p = dir.join("link.key");
    std::fs::write(&p, format!("{KEY_HEX}\n")).unwrap();
    (p, LinkKey::parse_file_contents(KEY_HEX.as_bytes()).unwrap())
}

fn synth_clip(seconds: f64, regime: Regime, seed: u64) -> HumanClip {
    let s = synthesize_clip(regime, seconds, seed).unwrap();
    HumanClip {
        name: "replay-test".into(),
        fps: SYNTH_FPS,
        frames: s.canonical_frames(),
        subject_height: s.subject.height,
        source: "synth".into(),
        mapping: "synth".into(),
        regime: Some(regime.name().into()),
        flags: ClipFlags::default(),
        mirror_of: None,
    }
}

fn write_clip(dir: &Path) -> PathBuf {
    let p = dir.join("clip.hclip");
    bodyhand_motion::clipfile::save_clip(&synth_clip(2.0, Regime::LowActivity, 8), &p).unwrap();
    p
}

fn calibrate(dir: &Path) -> PathBuf {
    let calib = dir.join("calib.json");
    let out = bodyhand().args(["calibrate", "--out", calib.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    calib
}

/// Reads UDP datagrams on `sock` while `child` runs; returns them and the child's output
/// once it has exited and the socket is empty. The read timeout is only how often the
/// loop looks whether the child has exited.
fn receive_while_running(sock: &UdpSocket, child: Child) -> (Vec<Vec<u8>>, Output) {
    let done = Arc::new(AtomicBool::new(false));
    let waiter = {
        let done = done.clone();
        std::thread::spawn(move || {
            let out = child.wait_with_output().unwrap();
            done.store(true, Ordering::SeqCst);
            out
        })
    };
    sock.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
    let mut got = Vec::new();
    let mut buf = vec![0u8; 65536];
    loop {
        // Read the flag before the receive: a timeout after the child exited means empty.
        let exited = done.load(Ordering::SeqCst);
        match sock.recv(&mut buf) {
            Ok(n) => got.push(buf[..n].to_vec()),
            Err(_) if exited => break,
            Err(_) => {}
        }
    }
    (got, waiter.join().unwrap())
}

/// A running `bodyhand teleop` whose stderr is read on a thread; `addr` is the address of
/// its "listening on" line (it was started with `--listen udp://127.0.0.1:0`).
struct Teleop {
    child: Child,
    addr: SocketAddr,
    stderr: Arc<Mutex<String>>,
    reader: std::thread::JoinHandle<()>,
    /// Every stderr line after the "listening on" one, as it is printed.
    lines: mpsc::Receiver<String>,
}

impl Teleop {
    fn spawn(args: &[&str]) -> Teleop {
        let mut child = bodyhand()
            .arg("teleop")
            .args(args)
            .args(["--listen", "udp://127.0.0.1:0", "--json"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = Arc::new(Mutex::new(String::new()));
        let (tx, rx) = mpsc::channel();
        let (line_tx, lines) = mpsc::channel();
        let reader = {
            let (pipe, stderr) = (child.stderr.take().unwrap(), stderr.clone());
            std::thread::spawn(move || {
                for line in std::io::BufReader::new(pipe).lines().map_while(Result::ok) {
                    if let Some(rest) = line.split("listening on udp://").nth(1) {
                        let addr: SocketAddr = rest.split([',', ' ']).next().unwrap().parse().unwrap();
                        let _ = tx.send(addr);
                    } else {
                        let _ = line_tx.send(line.clone());
                    }
                    let mut s = stderr.lock().unwrap();
                    s.push_str(&line);
                    s.push('\n');
                }
            })
        };
        // Ready when it says so; if it exits first the channel closes.
        let addr = match rx.recv() {
            Ok(a) => a,
            Err(_) => {
                let out = child.wait_with_output().unwrap();
                reader.join().unwrap();
                panic!("teleop exited before listening ({}): {}", out.status, stderr.lock().unwrap());
            }
        };
        Teleop { child, addr, stderr, reader, lines }
    }

    /// Blocks until a stderr line contains `needle` (panics if teleop exits first).
    fn wait_for(&self, needle: &str) -> String {
        loop {
            match self.lines.recv() {
                Ok(l) if l.contains(needle) => return l,
                Ok(_) => {}
                Err(_) => panic!("teleop ended before printing {needle:?}: {}", self.stderr.lock().unwrap()),
            }
        }
    }

    fn signal(&self, sig: &str) {
        let ok = Command::new("kill").args([sig, &self.child.id().to_string()]).status().unwrap();
        assert!(ok.success(), "kill {sig}");
    }

    /// Waits for the exit; the JSON summary and everything it printed on stderr.
    fn finish(self) -> (serde_json::Value, String) {
        let out = self.child.wait_with_output().unwrap();
        self.reader.join().unwrap();
        let err = self.stderr.lock().unwrap().clone();
        assert!(out.status.success(), "{err}");
        (serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout))), err)
    }
}

fn ao29() -> bodyhand_robot::Robot {
    bodyhand_robot::Robot::load(root().join("assets/robots/ao29/ao29.toml")).unwrap()
}

/// A robot on localhost: answers every command datagram with its signed state (it
/// reaches each command at once; before the first target it stands at `start`), checks
/// every command's tag and order, and calls `on_command` (a sender clocked by the loop's
/// ticks). Runs until `done` is set and the socket is empty.
fn fake_robot(
    sock: UdpSocket,
    key: LinkKey,
    start: Vec<f64>,
    done: Arc<AtomicBool>,
    mut on_command: impl FnMut(usize, &CommandPacket) + Send + 'static,
) -> std::thread::JoinHandle<Vec<CommandPacket>> {
    let robot = ao29();
    let names: Vec<String> = robot.body_joints.iter().chain(&robot.hand_joints).map(|j| j.name.clone()).collect();
    let hash = names_hash(&names);
    std::thread::spawn(move || {
        let mut check = CommandCheck::new(Some(key.clone()), hash);
        sock.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        let mut pose = start;
        let mut cmds = Vec::new();
        let mut buf = vec![0u8; 65536];
        loop {
            let finished = done.load(Ordering::SeqCst);
            let (n, from) = match sock.recv_from(&mut buf) {
                Ok(r) => r,
                Err(_) if finished => break,
                Err(_) => continue,
            };
            let c = check.accept(&buf[..n]).unwrap_or_else(|e| panic!("command {}: {e}", cmds.len()));
            if !c.targets.is_empty() {
                pose.clone_from(&c.targets);
            }
            let state = StatePacket {
                seq: c.seq,
                stream_id: 77,
                time: c.time,
                names_hash: hash,
                base_quat: [1.0, 0.0, 0.0, 0.0],
                base_ang_vel: [0.0; 3],
                base_pos: None,
                joint_pos: pose.iter().map(|x| *x as f32).collect(),
                joint_vel: vec![0.0; pose.len()],
            };
            sock.send_to(&bodyhand_teleop::state_stream::encode(&state, Some(&key)), from).unwrap();
            on_command(cmds.len(), &c);
            cmds.push(c);
        }
        cmds
    })
}

/// Per-joint rate limits (rad per tick) read from configs/teleop.toml and the robot's
/// groups, independently of the safety filter.
fn rate_limits_per_tick() -> Vec<f64> {
    let robot = ao29();
    let cfg: toml::Value = toml::from_str(&std::fs::read_to_string(root().join("configs/teleop.toml")).unwrap()).unwrap();
    let safety = &cfg["safety"];
    let default = safety["default_rate_rad_per_s"].as_float().unwrap();
    let nb = robot.body_joints.len();
    let mut rate = vec![default; nb + robot.hand_joints.len()];
    // The config's table for a group, else the profile's rate for it, else the default.
    for g in &robot.groups {
        let from_config = safety.get("group_rate_rad_per_s").and_then(|t| t.get(&g.name)).and_then(|v| v.as_float());
        if let Some(r) = from_config.or(g.max_rate_rad_per_s) {
            let offset = if g.kind == bodyhand_robot::GroupKind::Body { 0 } else { nb };
            for i in g.range.clone() {
                rate[offset + i] = r;
            }
        }
    }
    rate.iter().map(|r| r * 0.02).collect()
}

/// A start pose away from the default one, inside the limits.
fn start_pose() -> Vec<f64> {
    let robot = ao29();
    robot.body_joints.iter().chain(&robot.hand_joints).map(|j| j.default_pos + 0.25 * (j.range[1] - j.default_pos)).collect()
}

/// Checks every consecutive pair of commands with targets against the rate limits (the
/// first one against the robot's start pose; a lost datagram allows its ticks). Returns
/// the pairs checked and the worst step as a fraction of its limit.
fn check_rates(cmds: &[CommandPacket], start: &[f64], limits: &[f64]) -> (usize, f64) {
    let mut prev: (u32, &[f64]) = (0, start);
    let mut first = true;
    let (mut pairs, mut worst) = (0, 0.0f64);
    for c in cmds.iter().filter(|c| !c.targets.is_empty()) {
        let ticks = if first { 1 } else { c.seq.wrapping_sub(prev.0) } as f64;
        for i in 0..c.targets.len() {
            let step = (c.targets[i] - prev.1[i]).abs();
            worst = worst.max(step / (ticks * limits[i]));
            assert!(
                step <= ticks * limits[i] + 1e-9,
                "command {} joint {i}: step {step} rad over {ticks} ticks, limit {} per tick",
                c.seq,
                limits[i]
            );
        }
        prev = (c.seq, &c.targets);
        first = false;
        pairs += 1;
    }
    (pairs, worst)
}

fn replay_into_socket(clip: &Path, seed: &str, key: &Path) -> (serde_json::Value, Vec<u32>) {
    let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let to = format!("udp://{}", rx.local_addr().unwrap());
    let child = bodyhand()
        .args([
            "teleop",
            "replay",
            clip.to_str().unwrap(),
            "--to",
            &to,
            "--drop",
            "0.2",
            "--jitter",
            "30",
            "--seed",
            seed,
            "--speed",
            "4",
            "--stream-id",
            "5",
            "--link-key",
            key.to_str().unwrap(),
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (datagrams, out) = receive_while_running(&rx, child);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let key = LinkKey::parse_file_contents(&std::fs::read(key).unwrap()).unwrap();
    let seqs = datagrams
        .iter()
        .map(|b| {
            let p = decode(b).expect("replay sends valid packets");
            assert!(p.body_valid() && p.hand_valid(0) && p.hand_valid(1) && p.tagged() && key.verify_datagram(b));
            assert_eq!(p.stream_id, 5);
            p.seq
        })
        .collect();
    (serde_json::from_slice(&out.stdout).unwrap(), seqs)
}

/// Starts `teleop --sim --json` with `args`, replays `clip` into it once it listens
/// (with `replay_args`), and returns its JSON summary and stderr once the stream has ended.
fn replay_into_sim(clip: &Path, args: &[&str], replay_args: &[&str]) -> (serde_json::Value, String) {
    let args: Vec<&str> = args.iter().copied().chain(["--sim"]).collect();
    let teleop = Teleop::spawn(&args);
    let replay = bodyhand()
        .args(["teleop", "replay", clip.to_str().unwrap(), "--to", &format!("udp://{}", teleop.addr)])
        .args(replay_args)
        .output()
        .unwrap();
    assert!(replay.status.success(), "{}", String::from_utf8_lossy(&replay.stderr));
    teleop.finish()
}

#[test]
fn replay_streams_valid_packets_with_seeded_loss() {
    let dir = tempfile::tempdir().unwrap();
    let clip = write_clip(dir.path());
    let (key, _) = write_key(dir.path());
    let (v, seqs) = replay_into_socket(&clip, "3", &key);
    let samples = v["samples"].as_u64().unwrap();
    assert_eq!(samples, 121, "2 s at 60 Hz");
    assert_eq!(v["signed"], true);
    let sent = v["packets_sent"].as_u64().unwrap();
    let dropped = v["packets_dropped"].as_u64().unwrap();
    assert_eq!(sent + dropped, samples);
    assert!(dropped > 5 && dropped < 50, "about 20% dropped: {dropped}");
    assert_eq!(seqs.len() as u64, sent, "every sent packet arrived on localhost");
    // 30 ms jitter at 4x speed (packets 4 ms apart) reorders packets.
    assert!(v["packets_reordered"].as_u64().unwrap() > 0);
    assert!(seqs.windows(2).any(|w| w[1] < w[0]), "arrival order differs from sequence order");
    // Same seed, same loss pattern.
    let (v2, seqs2) = replay_into_socket(&clip, "3", &key);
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
    let short = dir.path().join("short.key");
    std::fs::write(&short, "0badc0de").unwrap();
    let empty = dir.path().join("empty.key");
    std::fs::write(&empty, "").unwrap();
    let (short, empty) = (short.to_str().unwrap(), empty.to_str().unwrap());
    let send = ["teleop", "--listen", "udp://127.0.0.1:0", "--send", "udp://127.0.0.1:9"];
    let with = |extra: &[&'static str]| -> Vec<String> { send.iter().chain(extra).map(|s| s.to_string()).collect() };
    for (args, needle) in [
        (
            vec!["teleop", "replay", "missing.hclip", "--to", "udp://127.0.0.1:9"].into_iter().map(String::from).collect::<Vec<_>>(),
            "missing.hclip".to_string(),
        ),
        (vec!["teleop".into(), "replay".into(), clip.to_str().unwrap().into(), "--to".into(), "tcp://127.0.0.1:9".into()], "--to".into()),
        (
            vec![
                "teleop".into(),
                "replay".into(),
                clip.to_str().unwrap().into(),
                "--to".into(),
                "udp://127.0.0.1:9".into(),
                "--drop".into(),
                "1.5".into(),
            ],
            "drop".into(),
        ),
        (
            vec![
                "teleop".into(),
                "replay".into(),
                clip.to_str().unwrap().into(),
                "--to".into(),
                "udp://127.0.0.1:9".into(),
                "--link-key".into(),
                short.into(),
            ],
            "short.key".into(),
        ),
        (vec!["teleop".into(), "--listen".into(), "nonsense".into(), "--send".into(), "udp://127.0.0.1:9".into()], "--listen".into()),
        (with(&["--config", "missing.toml"]), "missing.toml".into()),
        // No key and no explicit keyless mode: refused, saying why.
        (with(&[]), "--allow-unauthenticated".into()),
        (with(&["--link-key", "missing.key"]), "missing.key".into()),
        (with(&["--allow-unauthenticated", "--curate-config", "missing_curate.toml"]), "missing_curate.toml".into()),
        (send.iter().map(|s| s.to_string()).chain(["--link-key".into(), short.into()]).collect(), "at least 16".into()),
        (send.iter().map(|s| s.to_string()).chain(["--link-key".into(), empty.into()]).collect(), "empty".into()),
    ] {
        let out = bodyhand().args(&args).output().unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<_> = err.lines().collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(lines[0].contains(&needle), "{args:?}: {err}");
        assert!(out.stdout.is_empty());
    }
}

#[test]
fn live_teleop_sends_safe_signed_commands_for_a_replayed_stream() {
    let dir = tempfile::tempdir().unwrap();
    let clip = write_clip(dir.path());
    let calib = calibrate(dir.path());
    let cfg = short_stream_end_config(dir.path());
    let (key_file, key) = write_key(dir.path());

    let robot_sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let robot_addr = robot_sock.local_addr().unwrap();
    let start = start_pose();
    let done = Arc::new(AtomicBool::new(false));
    let robot = fake_robot(robot_sock, key, start.clone(), done.clone(), |_, _| {});
    let teleop = Teleop::spawn(&[
        "--calib",
        calib.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--link-key",
        key_file.to_str().unwrap(),
        "--send",
        &format!("udp://{robot_addr}"),
        "--duration",
        "60",
    ]);
    let replay = bodyhand()
        .args([
            "teleop",
            "replay",
            clip.to_str().unwrap(),
            "--to",
            &format!("udp://{}", teleop.addr),
            "--drop",
            "0.1",
            "--jitter",
            "20",
            "--seed",
            "2",
            "--link-key",
            key_file.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(replay.status.success(), "{}", String::from_utf8_lossy(&replay.stderr));
    let (v, _) = teleop.finish();
    done.store(true, Ordering::SeqCst);
    let cmds = robot.join().unwrap();
    for key in ["ticks", "deadline_misses", "packets_dropped", "limit_violations", "rate_violations", "commands_out_of_rate"] {
        assert!(v[key].is_u64(), "{key} missing: {v}");
    }
    assert_eq!(v["authenticated"], true);
    assert!(v["packets_accepted"].as_u64().unwrap() > 80);
    assert_eq!(v["final_state"], "lost", "the loop ended because the stream ended");
    assert!(v["latency_us"]["p99"].as_f64().unwrap() > 0.0);
    assert_eq!(v["engagement"], "engaged");
    assert_eq!(v["transitions"][0]["to"], "engaged");
    // What the robot side received: nothing to command before its state was known, then
    // live commands, one hash, tags that verify (checked as they arrived), within limits.
    assert!(cmds[0].targets.is_empty() && cmds[0].state == 2, "no target before the robot's pose is known");
    assert!(cmds.iter().any(|c| c.state == 0 && c.tracking && c.engaged));
    let hash = u64::from_str_radix(v["joint_names_hash"].as_str().unwrap(), 16).unwrap();
    assert!(cmds.iter().all(|c| c.names_hash == hash && c.targets.iter().all(|t| t.is_finite())));
    let robot = ao29();
    let limits: Vec<[f64; 2]> = robot.body_joints.iter().chain(&robot.hand_joints).map(|j| j.range).collect();
    for c in &cmds {
        for (t, r) in c.targets.iter().zip(&limits) {
            assert!(*t >= r[0] && *t <= r[1]);
        }
    }
    let (pairs, worst) = check_rates(&cmds, &start, &rate_limits_per_tick());
    assert!(pairs > 100);
    assert_eq!(v["commands_out_of_rate"], 0);
    eprintln!(
        "--send with a replayed stream: {} commands, {pairs} pairs checked, worst step {worst:.3} of the limit, rejected {}",
        cmds.len(),
        v["rejected"]
    );
}

/// Every command on the `--send` stream, the first included, checked against each
/// group's rate limit while the operator's sender (clocked by the loop's own ticks: one
/// XR packet per command received) steps its clock back by 30 s and later restarts
/// with a new stream id: both are re-joined with a blend, the link never goes lost.
#[test]
fn send_stream_obeys_the_rate_limits_across_a_restart_and_a_clock_step() {
    let dir = tempfile::tempdir().unwrap();
    let calib = calibrate(dir.path());
    let cfg = short_stream_end_config(dir.path());
    let (key_file, key) = write_key(dir.path());
    let clip = synth_clip(12.0, Regime::GateTransition, 12);

    let robot_sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let robot_addr = robot_sock.local_addr().unwrap();
    let teleop = Teleop::spawn(&[
        "--calib",
        calib.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--link-key",
        key_file.to_str().unwrap(),
        "--send",
        &format!("udp://{robot_addr}"),
        "--duration",
        "60",
        "--clock",
        "stream",
    ]);
    let to = teleop.addr;
    let xr = UdpSocket::bind("127.0.0.1:0").unwrap();
    let (phase, packets) = (150usize, 450usize);
    let start = start_pose();
    let done = Arc::new(AtomicBool::new(false));
    let robot = {
        let key = key.clone();
        let conv = CanonicalToXr::new();
        let mut packet = XrPacket::default();
        fake_robot(robot_sock, key.clone(), start.clone(), done.clone(), move |i, _| {
            if i >= packets {
                return; // the operator stops: the stream ends
            }
            let t = i as f64 * 0.02;
            let (stream, seq, stamp) = match i / phase {
                0 => (1_000, i as u32, t),
                1 => (1_000, i as u32, t - 30.0),
                _ => (2_000, (i - 2 * phase) as u32, (i - 2 * phase) as f64 * 0.02),
            };
            packet.stream_id = stream;
            conv.convert(&sample(&clip, t), seq, stamp, &mut packet);
            xr.send_to(&encode(&packet, Some(&key)), to).unwrap();
        })
    };
    let (v, err) = teleop.finish();
    done.store(true, Ordering::SeqCst);
    let cmds = robot.join().unwrap();
    eprintln!("{err}");
    assert_eq!((v["clock_steps"].as_u64(), v["stream_restarts"].as_u64()), (Some(1), Some(1)), "{v}");
    assert_eq!((v["clock"].as_str(), v["skipped_ticks"].as_u64()), (Some("stream"), Some(0)), "one tick per operator frame");
    assert_eq!(v["commands_out_of_rate"], 0);
    let rejected: u64 = v["rejected"].as_object().unwrap().values().map(|x| x.as_u64().unwrap()).sum();
    assert_eq!(rejected, 0, "{}", v["rejected"]);
    assert_eq!(v["transitions_total"], 1, "engaged once, never e-stopped: {}", v["transitions"]);
    assert!(err.contains("idle -> engaged (operator packet)"), "the transition is logged: {err}");
    // The robot was commanded only once its pose was known, and never lost the operator
    // from the first live command to the last packet (no hold until Lost).
    let first_live = cmds.iter().position(|c| c.state == 0).unwrap();
    assert!(cmds[first_live..packets].iter().all(|c| c.state == 0 && !c.targets.is_empty()));
    // Tracking again after each event, within the resume blend (1 s = 50 ticks) and the buffer.
    for event in [phase, 2 * phase] {
        assert!(!cmds[event + 2].tracking, "command {}: re-joining with the blend", event + 2);
        assert!(cmds[event + 2..event + 80].iter().any(|c| c.tracking), "tracking again after {event}");
    }
    let (pairs, worst) = check_rates(&cmds, &start, &rate_limits_per_tick());
    assert!(pairs >= packets, "{pairs}");
    let robot = ao29();
    let limits: Vec<[f64; 2]> = robot.body_joints.iter().chain(&robot.hand_joints).map(|j| j.range).collect();
    let outside = cmds.iter().filter(|c| c.targets.iter().zip(&limits).any(|(t, r)| *t < r[0] || *t > r[1])).count();
    assert_eq!(outside, 0, "commands outside the joint limits");
    eprintln!(
        "--send across a restart and a clock step: {} commands, {pairs} pairs checked (the first from the robot's start pose), worst step {worst:.3} of the limit, commands out of rate {}, commands outside the joint limits {outside}, source values clamped to the limits {}, packets accepted {}, rejected {}",
        cmds.len(),
        v["commands_out_of_rate"],
        v["limit_violations"],
        v["packets_accepted"],
        v["rejected"]
    );
}

/// The runtime side's controls as a headless user drives them: SIGQUIT e-stops, SIGUSR2
/// (a disengage) does not leave the e-stop, SIGUSR1 re-engages; each transition is logged
/// on stderr as it happens and listed in the JSON summary.
#[test]
fn signals_estop_and_reengage_the_live_loop() {
    let dir = tempfile::tempdir().unwrap();
    // Longer than the signals below can take on a loaded machine: the stream must outlast
    // them (the loop ends when it stops), so it is cut once the last transition is seen.
    let clip = dir.path().join("long.hclip");
    bodyhand_motion::clipfile::save_clip(&synth_clip(40.0, Regime::Locomotion, 5), &clip).unwrap();
    let calib = calibrate(dir.path());
    let cfg = short_stream_end_config(dir.path());
    let (key_file, _) = write_key(dir.path());
    let key = key_file.to_str().unwrap();
    let teleop = Teleop::spawn(&[
        "--calib",
        calib.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--link-key",
        key,
        "--sim",
        "--duration",
        "60",
    ]);
    let mut replay = bodyhand()
        .args(["teleop", "replay", clip.to_str().unwrap(), "--to", &format!("udp://{}", teleop.addr), "--link-key", key])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    teleop.wait_for("idle -> engaged (operator packet)");
    teleop.signal("-QUIT");
    teleop.wait_for("engaged -> estopped (local request)");
    teleop.signal("-USR2");
    teleop.signal("-USR1");
    teleop.wait_for("estopped -> engaged (local request)");
    teleop.signal("-USR2");
    teleop.wait_for("engaged -> disengaged (local request)");
    replay.kill().unwrap();
    replay.wait().unwrap();
    let (v, _) = teleop.finish();
    let steps: Vec<(String, String, String)> = v["transitions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["from"].as_str().unwrap().into(), t["to"].as_str().unwrap().into(), t["by"].as_str().unwrap().into()))
        .collect();
    let want = [
        ("idle", "engaged", "operator"),
        ("engaged", "estopped", "local"),
        ("estopped", "engaged", "local"),
        ("engaged", "disengaged", "local"),
    ];
    assert_eq!(steps, want.map(|(a, b, c)| (a.to_string(), b.to_string(), c.to_string())), "the disengage during the e-stop was ignored");
    assert_eq!(v["engagement"], "disengaged");
    assert!(v["estop_ticks"].as_u64().unwrap() >= 1);
    assert_eq!(v["commands_out_of_rate"], 0);
    assert_eq!(v["sim"]["diverged"], false);
}

#[test]
fn live_teleop_steps_the_plant_with_sim() {
    let dir = tempfile::tempdir().unwrap();
    let clip = write_clip(dir.path());
    let calib = calibrate(dir.path());
    let cfg = short_stream_end_config(dir.path());
    let rrd = dir.path().join("run.rrd");
    // Keyless, explicitly: warned, and the first sender is the only one believed.
    let mut args =
        vec!["--calib", calib.to_str().unwrap(), "--config", cfg.to_str().unwrap(), "--duration", "20", "--allow-unauthenticated"];
    if cfg!(feature = "rerun") {
        args.extend(["--record", rrd.to_str().unwrap()]);
    } else {
        // A build without recordings refuses --record before it listens, in one line.
        let out = bodyhand()
            .args(["teleop", "--listen", "udp://127.0.0.1:0", "--sim", "--record", rrd.to_str().unwrap()])
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains("--features rerun") && err.trim().lines().count() == 1, "{err}");
        assert!(!rrd.exists());
    }
    // The live floor alignment takes curation's settings from the file the clips were
    // curated with.
    let curate = root().join("configs/curate.toml");
    args.extend(["--curate-config", curate.to_str().unwrap()]);
    let (v, err) = replay_into_sim(&clip, &args, &[]);
    assert!(err.contains("warning: --allow-unauthenticated"), "{err}");
    assert_eq!(v["curate_config"], curate.to_str().unwrap());
    assert_eq!(v["authenticated"], false);
    assert_eq!(v["output"], "sim");
    assert_eq!(v["sim"]["control_steps"], v["ticks"]);
    assert_eq!(v["sim"]["diverged"], false);
    assert!(v["packets_accepted"].as_u64().unwrap() > 100);
    assert!(v["sim"]["root_height_min_m"].as_f64().unwrap() > 0.4, "the harnessed robot stays up: {}", v["sim"]);
    if cfg!(feature = "rerun") {
        // One recorded frame per tick.
        assert_eq!(v["recording"]["frames"], v["ticks"]);
        assert_eq!(&std::fs::read(&rrd).unwrap()[..4], b"RRF2");
    }
}

/// Relative agreement of live (`teleop --sim`) and offline (`eval`) metrics of one clip.
const LIVE_TOLERANCE: f64 = 0.10;

/// A held-out suite motion replayed over localhost UDP into `teleop --sim --clock stream`
/// (one tick per arriving frame, so a loaded machine delays ticks instead of skipping
/// them) is scored with the eval metrics, and they agree with `bodyhand eval` of the same
/// motion: for Residual Off, for a residual policy whose output heads are not zero (so any
/// difference between the offline and the live observation or merge shows), and with the
/// trained learned tracker. The residual's effect (Full minus Off) is at least three times
/// the tolerance, and live it is what it is offline: a live path that ignored the
/// residual, or applied another one, fails.
#[test]
fn live_sim_metrics_match_the_offline_eval_of_the_same_clip() {
    let dir = tempfile::tempdir().unwrap();
    let suite = dir.path().join("suite");
    let out = bodyhand()
        .args([
            "suite",
            "build",
            "--out",
            suite.to_str().unwrap(),
            "--per-regime",
            "1",
            "--regimes",
            "close-bimanual",
            "--spare",
            "3",
            "--seed",
            "9001",
            "--json",
        ])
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
    let out = bodyhand()
        .args(["train", "--config", train_cfg.to_str().unwrap(), "--out", runs.join("full").to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(runs.join("full/plant.toml").is_file() && runs.join("full/gate.toml").is_file(), "the run keeps its configurations");

    let tracker = root().join("assets/trackers/ao29_h0/policy.onnx");
    let eval = |extra: &[&str]| -> serde_json::Value {
        let out = bodyhand()
            .args([
                "eval",
                "--suite",
                suite.to_str().unwrap(),
                "--replicas",
                "1",
                "--no-randomize",
                "--runs",
                runs.to_str().unwrap(),
                "--json",
            ])
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let offline = eval(&["--conditions", "residual-off,full"]);
    assert_eq!(offline["tracker"]["name"], "reference");
    assert_eq!(offline["harness_strength"], 1.0);
    let off = offline["conditions"]["residual-off"].clone();
    let full = offline["conditions"]["full"].clone();
    let with_tracker = eval(&["--conditions", "residual-off", "--tracker", tracker.to_str().unwrap()]);
    assert_eq!(with_tracker["tracker"]["source"], tracker.to_str().unwrap());

    let out = bodyhand().args(["motion", "inspect", bvh.to_str().unwrap(), "--json"]).output().unwrap();
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let height = info["subject_height_m"].as_f64().unwrap().to_string();

    let cfg = short_stream_end_config(dir.path());
    let calib = suite.join("calibration.json");
    let (key, _) = write_key(dir.path());
    let key = key.to_str().unwrap();
    let common = [
        "--calib",
        calib.to_str().unwrap(),
        "--subject-height",
        &height,
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "40",
        "--clock",
        "stream",
        "--link-key",
        key,
    ];
    let full_dir = runs.join("full");
    let cases: [(&str, &serde_json::Value, Vec<&str>); 3] = [
        ("residual-off", &off, vec![]),
        ("full", &full, vec!["--policy", full_dir.to_str().unwrap()]),
        ("residual-off, learned tracker", &with_tracker["conditions"]["residual-off"], vec!["--tracker", tracker.to_str().unwrap()]),
    ];
    let mut live_of = Vec::new();
    for (label, offline, extra) in cases {
        let args: Vec<&str> = common.iter().copied().chain(extra).collect();
        let (v, _) = replay_into_sim(&bvh, &args, &["--link-key", key]);
        let live = v["sim"]["metrics"].clone();
        eprintln!(
            "{label}: offline: {offline}\nlive: {live}\nmeasured ticks: {}, skipped ticks: {}, latency: {}",
            v["sim"]["measured_ticks"], v["skipped_ticks"], v["latency_us"]
        );
        assert_eq!((v["clock"].as_str(), v["skipped_ticks"].as_u64()), (Some("stream"), Some(0)), "{label}: every tick ran");
        assert_eq!(live["success_rate"], offline["success_rate"], "{label}");
        assert!(v["sim"]["measured_ticks"].as_u64().unwrap() > 500, "12 s at 50 Hz, less the buffer: {}", v["sim"]);
        assert_eq!(v["harness_strength"], 1.0);
        // The root errors of a standing motion are a millimetre and a few tenths of a
        // degree, so they may also agree to within 2 mm / 0.25 deg.
        for (key, floor) in [
            ("wrist_dist_cm", 0.0),
            ("wrist_rot_deg", 0.0),
            ("interhand_tips_cm", 0.0),
            ("thumb_tips_cm", 0.0),
            ("root_xy_m", 0.002),
            ("root_ori_deg", 0.25),
        ] {
            let (a, b) = (live[key].as_f64().unwrap(), offline[key].as_f64().unwrap());
            assert!((a - b).abs() <= (LIVE_TOLERANCE * b.abs()).max(floor), "{label}: {key}: live {a} vs offline {b}");
        }
        live_of.push(live);
    }
    // The residual's effect: large against the tolerance, and the same live as offline.
    let mut effects = Vec::new();
    for key in ["wrist_dist_cm", "wrist_rot_deg", "interhand_tips_cm"] {
        let m = |v: &serde_json::Value| v[key].as_f64().unwrap();
        let (offline_effect, live_effect) = (m(&full) - m(&off), m(&live_of[1]) - m(&live_of[0]));
        eprintln!("{key}: Full - Off offline {offline_effect:+.4}, live {live_effect:+.4} (Off offline {:.4})", m(&off));
        effects.push(offline_effect.abs() / m(&off));
        assert!(
            (live_effect - offline_effect).abs() <= LIVE_TOLERANCE * offline_effect.abs(),
            "{key}: the residual moves it by {live_effect:+.4} live, {offline_effect:+.4} offline"
        );
    }
    let largest = effects.iter().copied().fold(0.0, f64::max);
    assert!(
        largest >= 3.0 * LIVE_TOLERANCE,
        "the random heads move the geometry by {largest:.3} of Off at most: too little to test against"
    );

    // A tracker made for another robot is refused with one line naming a joint it lacks.
    let other = Path::new(env!("CARGO_MANIFEST_DIR")).join("../plant/tests/data/tracker_other_robot.onnx");
    let out = bodyhand()
        .args(["eval", "--suite", suite.to_str().unwrap(), "--replicas", "1", "--tracker", other.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("left_hip_pitch_joint"), "{err}");
}
