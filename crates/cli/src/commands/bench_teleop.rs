//! `bodyhand bench teleop`: the live loop's per-tick latency (receive -> command out,
//! p50/p99/max) and deadline misses, with a synthesized clip replayed over localhost
//! UDP into the runtime, the online command pipeline producing commands and the UDP
//! command stream as the output.

use crate::commands::teleop::{load_calibration, load_config, report_human, robot_safety, run_loop};
use crate::report::Ctx;
use anyhow::{bail, Result};
use bodyhand_calibrate::{calibrate, Mode, PairSet};
use bodyhand_motion::canonical::{ClipFlags, HumanClip};
use bodyhand_motion::synth::{synthesize_clip, Regime, SYNTH_FPS};
use bodyhand_plant::control::{ReferenceWindow, RobotState};
use bodyhand_robot::Robot;
use bodyhand_teleop::command_stream::CommandOut;
use bodyhand_teleop::runtime::CommandSink;
use bodyhand_teleop::{replay, Authentication, CommandSender, LinkKey, ReplayControl, ReplayOptions};
use bodyhand_teleop::{LiveOptions, LiveSetup};
use rand::{RngCore, SeedableRng};
use serde_json::json;
use std::net::UdpSocket;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    /// Calibration JSON (default: calibrated now from --pairs, triaxial).
    #[arg(long)]
    calib: Option<PathBuf>,
    #[arg(long, default_value = "assets/calibration/ao29_pairs.json")]
    pairs: PathBuf,
    /// A trained residual run folder: its policy runs every tick.
    #[arg(long)]
    policy: Option<PathBuf>,
    /// Body tracker: `reference` or a learned tracker's ONNX file.
    #[arg(long, default_value = "reference")]
    tracker: String,
    #[arg(long, default_value = "configs/teleop.toml")]
    config: PathBuf,
    /// Seconds of streamed motion (a synthesized gate-transition clip).
    #[arg(long, default_value_t = 12.0)]
    seconds: f64,
    /// Packet loss probability and jitter (ms) of the replayed stream.
    #[arg(long, default_value_t = 0.0)]
    drop: f64,
    #[arg(long, default_value_t = 0.0)]
    jitter: f64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    if !(a.seconds.is_finite() && a.seconds >= Regime::GateTransition.min_seconds() && a.seconds <= 600.0) {
        bail!("--seconds {}: must be in [{}, 600]", a.seconds, Regime::GateTransition.min_seconds());
    }
    let setup = LiveSetup::load(&a.robot, &LiveOptions { policy: a.policy.as_deref(), tracker: &a.tracker, ..Default::default() })?;
    let robot: Arc<Robot> = setup.robot.clone();
    let mut cfg = load_config(&a.config)?;
    // Stop right after the stream ends so that hold ticks do not dilute the figures.
    cfg.loop_.stream_end_s = 0.1;
    let calibration = match &a.calib {
        Some(p) => load_calibration(p)?,
        None => calibrate(&robot, &PairSet::load(&a.pairs)?, Mode::Triaxial, &a.pairs)?,
    };
    let mut source = setup.source(&calibration)?;
    let synth = synthesize_clip(Regime::GateTransition, a.seconds, a.seed)?;
    let clip = HumanClip {
        name: format!("bench-gate-transition-{}", a.seed),
        fps: SYNTH_FPS,
        frames: synth.canonical_frames(),
        subject_height: synth.subject.height,
        source: "synthesizer".into(),
        mapping: "synthesizer".into(),
        regime: Some(Regime::GateTransition.name().into()),
        flags: ClipFlags::default(),
        mirror_of: None,
    };
    // The measured path includes the tag check, as a keyed deployment runs it.
    let mut key = [0u8; 32];
    rand_chacha::ChaCha8Rng::seed_from_u64(a.seed).fill_bytes(&mut key);
    let key = LinkKey::from_bytes(&key)?;
    let opts = ReplayOptions {
        rate_hz: 60.0,
        drop: a.drop,
        jitter_s: a.jitter / 1000.0,
        seed: a.seed,
        speed: 1.0,
        stream_id: 1,
        key: Some(key.clone()),
        ..ReplayOptions::default()
    };
    opts.validate()?;
    // The command stream goes to a local socket nobody reads (the kernel discards it);
    // the robot's state is the command itself, reached at once (no physics), so the
    // residual runs with its full authority.
    let sink_rx = UdpSocket::bind("127.0.0.1:0")?;
    let names: Vec<&str> = robot.body_joints.iter().chain(&robot.hand_joints).map(|j| j.name.as_str()).collect();
    let mut sink = EchoState {
        sender: CommandSender::new(sink_rx.local_addr()?, &names, Some(key.clone()))?,
        state: RobotState::new(&robot),
        robot: robot.clone(),
        residual_ticks: 0,
    };
    let control = Arc::new(ReplayControl::default());
    let stop = AtomicBool::new(false);
    let mut sender = None;
    ctx.info(format!("[bench teleop] streaming {:.0} s of motion at 60 Hz into the 50 Hz loop", a.seconds));
    let safety = robot_safety(&robot, &cfg)?;
    let report = run_loop(
        cfg,
        "127.0.0.1:0".parse()?,
        safety,
        Authentication::Key(key),
        &mut source,
        &mut sink,
        &stop,
        Some(a.seconds + 5.0),
        |rt| {
            let addr = rt.local_addr()?;
            let (clip, control, opts) = (clip.clone(), control.clone(), opts.clone());
            sender = Some(std::thread::spawn(move || replay(&clip, addr, &opts, &control)));
            Ok(())
        },
    )?;
    control.stop.store(true, Ordering::Relaxed);
    if let Some(s) = sender {
        s.join().map_err(|_| anyhow::anyhow!("the replay thread panicked"))??;
    }
    let v = json!({
        "robot": robot.name,
        "seconds": a.seconds,
        "ticks": report.ticks,
        "p50_us": report.latency.p50_us,
        "p99_us": report.latency.p99_us,
        "max_us": report.latency.max_us,
        "mean_us": report.latency.mean_us,
        "deadline_misses": report.deadline_misses,
        "packets_accepted": report.packets_accepted,
        "packets_dropped": report.packets_dropped,
        "rejected": report.rejected,
        "commands_out_of_rate": report.commands_out_of_rate,
        "limit_violations": report.limit_violations,
        "rate_violations": report.rate_violations,
        "residual_ticks": sink.residual_ticks,
        "tracker": setup.model.tracker.info(),
        "policy": a.policy.as_ref().map(|p| p.display().to_string()),
    });
    ctx.emit(&v, || report_human(&report));
    Ok(())
}

/// The bench's robot: the command goes out over UDP, and the state that comes back is
/// the commanded posture at the reference root, at rest (no physics in the measured path).
struct EchoState {
    sender: CommandSender,
    state: RobotState,
    robot: Arc<Robot>,
    /// Ticks whose command carried residual authority.
    residual_ticks: u64,
}

impl CommandSink for EchoState {
    fn send(&mut self, cmd: &CommandOut<'_>, reference: Option<&dyn ReferenceWindow>) {
        self.sender.send(cmd);
        self.residual_ticks += (cmd.authority > 0.0) as u64;
        if let Some(w) = reference {
            let a = self.robot.root_qpos_adr;
            self.state.qpos[a..a + 7].copy_from_slice(&w.frame(0).q_ref[a..a + 7]);
        }
        for (j, t) in self.robot.body_joints.iter().chain(&self.robot.hand_joints).zip(cmd.targets) {
            self.state.qpos[j.qpos_adr] = *t;
        }
    }
    fn poll_state(&mut self) -> Option<bool> {
        Some(true)
    }
    fn state(&self) -> Option<&RobotState> {
        Some(&self.state)
    }
}
