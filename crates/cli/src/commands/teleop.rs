//! `bodyhand teleop`: the live 50 Hz runtime (XR stream in over UDP, safe joint
//! targets out to the MuJoCo plant or a UDP command stream), and `bodyhand teleop
//! replay`, which streams a recorded clip as XR packets in real time with optional
//! seeded loss and jitter. Wire formats: docs/teleop-protocol.md. The links are
//! authenticated with `--link-key FILE`, or run keyless only with
//! `--allow-unauthenticated`; engage / disengage / e-stop come from the operator's
//! packets or, on the runtime's side, SIGUSR1 / SIGUSR2 / SIGQUIT (Ctrl-\).

use crate::motion_args::MotionSourceArgs;
use crate::report::Ctx;
use anyhow::{bail, Context, Result};
use bodyhand_calibrate::Calibration;
use bodyhand_curate::CurateConfig;
use bodyhand_plant::control::ReferenceWindow;
use bodyhand_plant::metrics::FrameErrors;
use bodyhand_plant::LivePlant;
use bodyhand_robot::Robot;
use bodyhand_teleop::command_stream::{names_hash, CommandOut};
use bodyhand_teleop::runtime::{CommandSink, CommandSource, Runtime, RuntimeReport, TickClock, Transition};
use bodyhand_teleop::{
    replay, Authentication, ControlledSource, LinkKey, LiveOptions, LiveSetup, OperatorMode, ReplayControl, ReplayOptions, RobotLink,
    SafetyFilter, SimSink, TeleopConfig, CONTROL_DT,
};
use serde_json::json;
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    #[command(flatten)]
    live: LiveArgs,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// Stream a motion clip as XR packets in real time (a stand-in headset).
    Replay(ReplayArgs),
}

#[derive(clap::Args)]
pub struct LiveArgs {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    pub robot: PathBuf,
    /// Morphology calibration (from `bodyhand calibrate`).
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// The operator's height (m): human positions are scaled by calibration subject
    /// height / this before the calibration applies (default: the calibration's subject).
    #[arg(long)]
    pub subject_height: Option<f64>,
    /// A trained residual run folder (`bodyhand train --out`): its policy.onnx runs live,
    /// with the run's own plant and gate configurations (none: nominal commands only).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Body tracker: `reference` (PD targets at the retargeted posture) or a learned
    /// tracker's ONNX file.
    #[arg(long, default_value = "reference")]
    pub tracker: String,
    /// Plant configuration (harness, substeps, terminations); default: the policy run's,
    /// else the built-in defaults (equal to configs/plant.toml).
    #[arg(long)]
    pub plant_config: Option<PathBuf>,
    /// Action-gate configuration; default: the policy run's, else the built-in defaults
    /// (equal to configs/gate.toml).
    #[arg(long)]
    pub gate_config: Option<PathBuf>,
    /// Hand retargeting configuration (default: hands.toml next to the robot profile).
    #[arg(long)]
    pub hands_config: Option<PathBuf>,
    /// Support-harness strength of the --sim plant (0 = off; default: the plant config's).
    #[arg(long)]
    pub harness: Option<f64>,
    /// The curation config the policy's clips were curated with: the live reference's
    /// foot-height alignment uses its `[robot]` and `[align]` (default: curation's
    /// built-in settings, as `curate` without `--config`).
    #[arg(long)]
    pub curate_config: Option<PathBuf>,
    /// Where the XR stream arrives: udp://HOST:PORT.
    #[arg(long, required = true)]
    pub listen: Option<String>,
    /// Step the MuJoCo plant with the commands.
    #[arg(long, conflicts_with = "send")]
    pub sim: bool,
    /// Send the commands as a UDP stream to udp://HOST:PORT.
    #[arg(long)]
    pub send: Option<String>,
    /// Runtime configuration (buffer, link monitor, safety, input plausibility).
    #[arg(long, default_value = "configs/teleop.toml")]
    pub config: PathBuf,
    /// Pre-shared key file (hex digits or raw bytes, at least 16 bytes): every operator,
    /// command and state packet carries its HMAC-SHA256 tag.
    #[arg(long)]
    pub link_key: Option<PathBuf>,
    /// Run without a link key: only the first sender's address is accepted, and the
    /// command and state links are unsigned (a warning is printed).
    #[arg(long, conflicts_with = "link_key")]
    pub allow_unauthenticated: bool,
    /// Stop after this many seconds (default: Ctrl-C, or the stream ending).
    #[arg(long)]
    pub duration: Option<f64>,
    /// What paces the loop: `wall`, the 50 Hz grid (ticks a loaded machine overruns are
    /// skipped), or `stream`, a tick per arriving frame on a 20 ms-per-tick link clock and
    /// never faster than 50 Hz (a replay runs the same ticks however loaded the machine
    /// is, behind the stream by its stalls; --duration then counts stream time).
    #[arg(long, value_enum, default_value = "wall")]
    pub clock: ClockArg,
    /// Write a rerun recording (.rrd): per tick the operator's frame, the link signals
    /// and, with --sim, the robot and its per-tick errors.
    #[arg(long)]
    pub record: Option<PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ClockArg {
    Wall,
    Stream,
}

impl From<ClockArg> for TickClock {
    fn from(c: ClockArg) -> TickClock {
        match c {
            ClockArg::Wall => TickClock::Wall,
            ClockArg::Stream => TickClock::Stream,
        }
    }
}

#[derive(clap::Args)]
pub struct ReplayArgs {
    /// Motion clip: a canonical clip (.hclip/.json), BVH, or SMPL .npz.
    clip: PathBuf,
    /// Destination: udp://HOST:PORT.
    #[arg(long)]
    to: String,
    /// Probability that a packet is dropped.
    #[arg(long, default_value_t = 0.0)]
    drop: f64,
    /// Largest extra delay per packet (ms, uniform); reorders packets when it exceeds
    /// the packet interval.
    #[arg(long, default_value_t = 0.0)]
    jitter: f64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Playback speed factor.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Packet rate (Hz).
    #[arg(long, default_value_t = 60.0)]
    rate: f64,
    /// Sign every packet with this pre-shared key file (as `teleop --link-key`).
    #[arg(long)]
    link_key: Option<PathBuf>,
    /// The packets' stream id (default: the Unix time in ms, so a later replay is newer).
    #[arg(long)]
    stream_id: Option<u32>,
    /// The operator mode every packet carries.
    #[arg(long, value_enum, default_value = "engaged")]
    mode: ModeArg,
    #[command(flatten)]
    source: MotionSourceArgs,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ModeArg {
    Engaged,
    Disengaged,
    Estop,
}

impl From<ModeArg> for OperatorMode {
    fn from(m: ModeArg) -> OperatorMode {
        match m {
            ModeArg::Engaged => OperatorMode::Engaged,
            ModeArg::Disengaged => OperatorMode::Disengaged,
            ModeArg::Estop => OperatorMode::EStop,
        }
    }
}

/// The links' authentication from the flags: a key file, or the explicit keyless mode
/// (with its warning); neither is refused in one line.
pub fn link_authentication(ctx: &Ctx, key: Option<&Path>, allow_unauthenticated: bool) -> Result<Authentication> {
    match key {
        Some(p) => Ok(Authentication::Key(LinkKey::load(p)?)),
        None if allow_unauthenticated => {
            ctx.info("[teleop] warning: --allow-unauthenticated: no link key; the operator stream is accepted from the first sender's address only and the command and state links are unsigned (anyone who can spoof that address can command the robot)");
            Ok(Authentication::FirstSenderOnly)
        }
        None => bail!("teleop refuses to start without --link-key FILE (a pre-shared key authenticating the operator, command and state links); pass --allow-unauthenticated to accept the first sender's address instead"),
    }
}

/// `udp://HOST:PORT` (or `HOST:PORT`) -> a socket address; `flag` names the option.
pub fn parse_udp(flag: &str, s: &str) -> Result<SocketAddr> {
    let rest = s.strip_prefix("udp://").unwrap_or(s);
    if rest.contains("://") {
        bail!("{flag} {s:?}: only udp:// addresses are supported");
    }
    rest.to_socket_addrs()
        .with_context(|| format!("{flag} {s:?} is not udp://HOST:PORT"))?
        .next()
        .with_context(|| format!("{flag} {s:?}: the host resolves to no address"))
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    match a.cmd {
        Some(Cmd::Replay(r)) => run_replay(ctx, r),
        None => run_live(ctx, a.live),
    }
}

fn stop_on_ctrl_c() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::Relaxed)).context("installing the Ctrl-C handler")?;
    Ok(stop)
}

fn run_replay(ctx: &Ctx, a: ReplayArgs) -> Result<()> {
    let to = parse_udp("--to", &a.to)?;
    let key = a.link_key.as_deref().map(LinkKey::load).transpose()?;
    let signed = key.is_some();
    let stream_id = a.stream_id.unwrap_or_else(bodyhand_teleop::auth::stream_id_now);
    let opts = ReplayOptions {
        rate_hz: a.rate,
        drop: a.drop,
        jitter_s: a.jitter / 1000.0,
        seed: a.seed,
        speed: a.speed,
        stream_id,
        mode: a.mode.into(),
        key,
    };
    opts.validate()?;
    let clip = a.source.source().load(&a.clip)?;
    if clip.frames.is_empty() {
        bail!("{}: the clip has no frames", a.clip.display());
    }
    let plan_len = bodyhand_teleop::ReplayPlan::new(&clip, &opts).map_err(|e| anyhow::anyhow!("{}: {e}", a.clip.display()))?.packets.len();
    let stop = stop_on_ctrl_c()?;
    let control = Arc::new(ReplayControl::default());
    let sender = {
        let (clip, control, opts) = (clip.clone(), control.clone(), opts.clone());
        std::thread::spawn(move || replay(&clip, to, &opts, &control))
    };
    let pb = ctx.progress(plan_len as u64, "replay");
    while !sender.is_finished() {
        if stop.load(Ordering::Relaxed) {
            control.stop.store(true, Ordering::Relaxed);
        }
        pb.set_position(control.sent.load(Ordering::Relaxed) as u64);
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    pb.finish_and_clear();
    let r =
        sender.join().map_err(|_| anyhow::anyhow!("the replay thread panicked"))?.with_context(|| format!("streaming to udp://{to}"))?;
    let v = json!({
        "clip": clip.name,
        "to": format!("udp://{to}"),
        "rate_hz": opts.rate_hz,
        "speed": opts.speed,
        "drop": opts.drop,
        "jitter_ms": a.jitter,
        "seed": opts.seed,
        "stream_id": opts.stream_id,
        "mode": opts.mode.name(),
        "signed": signed,
        "samples": r.samples,
        "packets_sent": r.sent,
        "packets_dropped": r.dropped,
        "packets_reordered": r.reordered,
        "send_errors": r.send_errors,
        "duration_s": r.duration_s,
        "interrupted": r.interrupted,
    });
    ctx.emit(&v, || {
        format!(
            "{}: {} of {} packets sent to udp://{to} in {:.1} s ({} dropped, {} reordered{}){}",
            clip.name,
            r.sent,
            r.samples,
            r.duration_s,
            r.dropped,
            r.reordered,
            if r.send_errors > 0 { format!(", {} send errors", r.send_errors) } else { String::new() },
            if r.interrupted { " — interrupted" } else { "" }
        )
    });
    Ok(())
}

/// Joint names of the command vector: body joints then hand joints, profile order.
pub fn command_joint_names(robot: &Robot) -> Vec<String> {
    robot.body_joints.iter().chain(&robot.hand_joints).map(|j| j.name.clone()).collect()
}

/// Loads and checks the runtime configuration.
pub fn load_config(path: &Path) -> Result<TeleopConfig> {
    Ok(TeleopConfig::load(path)?)
}

/// Runs the loop with a command source and sink until Ctrl-C, `duration` or the
/// stream's end, and reports. `safety` is the caller's: only `--sim` may build the
/// filter that joins its first command at once ([`SafetyFilter::for_simulated_plant`]).
/// `on_bound` sees the runtime once it listens (its address, its local control).
/// Shared by `teleop` and `bench teleop`.
#[allow(clippy::too_many_arguments)]
pub fn run_loop(
    cfg: TeleopConfig,
    listen: SocketAddr,
    safety: SafetyFilter,
    auth: Authentication,
    source: &mut dyn CommandSource,
    sink: &mut dyn CommandSink,
    stop: &AtomicBool,
    duration: Option<f64>,
    on_bound: impl FnOnce(&mut Runtime) -> Result<()>,
) -> Result<RuntimeReport> {
    let template = bodyhand_motion::canonical::HumanFrame {
        body_pos: [[0.0; 3]; 22],
        body_quat: [[1.0, 0.0, 0.0, 0.0]; 22],
        hands: [bodyhand_motion::canonical::HandFrame { keypoints: [[0.0; 3]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] }; 2],
    };
    let mut rt = Runtime::bind(listen, cfg, safety, &template, auth)?;
    on_bound(&mut rt)?;
    Ok(rt.run(source, sink, stop, duration))
}

/// The robot's safety filter for a physical (or unknown) robot: always a blend.
pub fn robot_safety(robot: &Robot, cfg: &TeleopConfig) -> Result<SafetyFilter> {
    SafetyFilter::from_robot(robot, CONTROL_DT, &cfg.safety).map_err(|e| anyhow::anyhow!("{}: {e}", robot.profile_path.display()))
}

/// One stderr line per engagement transition.
pub fn log_transition(t: &Transition) {
    eprintln!(
        "[teleop] tick {} ({:.2} s): {} -> {} ({})",
        t.tick,
        t.time_s,
        t.from.name(),
        t.to.name(),
        match t.by {
            bodyhand_teleop::runtime::RequestSource::Operator => "operator packet",
            bodyhand_teleop::runtime::RequestSource::Local => "local request",
        }
    );
}

/// SIGUSR1 engages, SIGUSR2 disengages, SIGQUIT (Ctrl-\ on a terminal) e-stops: each
/// sets the runtime's local request flag, read at the next tick.
pub fn control_by_signals(rt: &Runtime) -> Result<()> {
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGQUIT, SIGUSR1, SIGUSR2};
        let c = rt.local_control();
        for (sig, flag) in [(SIGUSR1, c.engage), (SIGUSR2, c.disengage), (SIGQUIT, c.estop)] {
            signal_hook::flag::register(sig, flag).context("installing the engage / disengage / e-stop signal handlers")?;
        }
    }
    #[cfg(not(unix))]
    let _ = rt;
    Ok(())
}

/// The summary every loop run prints.
pub fn report_json(robot: &Robot, r: &RuntimeReport, output: &str) -> serde_json::Value {
    let names = command_joint_names(robot);
    json!({
        "robot": robot.name,
        "output": output,
        "clock": r.clock,
        "ticks": r.ticks,
        "deadline_misses": r.deadline_misses,
        "skipped_ticks": r.skipped_ticks,
        "duration_s": r.duration_s,
        "packets_received": r.packets_received,
        "packets_accepted": r.packets_accepted,
        "packets_dropped": r.packets_dropped,
        "packets_malformed": r.packets_malformed,
        "packets_duplicate": r.packets_duplicate,
        "packets_out_of_order": r.packets_out_of_order,
        "packets_missing": r.packets_missing,
        "rejected": r.rejected,
        "stream_restarts": r.stream_restarts,
        "clock_steps": r.clock_steps,
        "authenticated": r.authenticated,
        "peer": r.peer.map(|p| format!("udp://{p}")),
        "commands": r.commands,
        "commands_with_targets": r.commands_with_targets,
        "commands_out_of_rate": r.commands_out_of_rate,
        "engagement": r.engagement.name(),
        "transitions": r.transitions,
        "transitions_total": r.transitions_total,
        "engaged_ticks": r.engaged_ticks,
        "estop_ticks": r.estop_ticks,
        "limit_violations": r.limit_violations,
        "rate_violations": r.rate_violations,
        "nan_commands": r.nan_commands,
        "hold_ticks": r.hold_ticks,
        "latency_us": { "p50": r.latency.p50_us, "p99": r.latency.p99_us, "max": r.latency.max_us, "mean": r.latency.mean_us },
        "link": r.link,
        "state_link": r.state_link,
        "final_state": r.final_state.name(),
        "joint_names": names,
        "joint_names_hash": format!("{:016x}", names_hash(&names)),
    })
}

pub fn report_human(r: &RuntimeReport) -> String {
    let j = &r.rejected;
    format!(
        "{} ticks in {:.1} s: latency p50 {:.0} us, p99 {:.0} us, max {:.0} us; {} deadline misses\n  packets: {} received, {} accepted, {} dropped ({} malformed, {} bad MAC, {} wrong peer, {} out of order, {} duplicate, {} old stream, {} implausible, {} flood overflow), {} missing; {} stream restarts, {} clock steps{}\n  engagement: {} at the end, {} transitions, {} engaged ticks, {} e-stop ticks; {} commands out of rate\n  safety: {} limit violations, {} rate violations, {} non-finite commands; {} hold ticks; link live {:.1} s, stale {:.1} s, lost {:.1} s",
        r.ticks,
        r.duration_s,
        r.latency.p50_us,
        r.latency.p99_us,
        r.latency.max_us,
        r.deadline_misses,
        r.packets_received,
        r.packets_accepted,
        r.packets_dropped,
        j.malformed,
        j.bad_mac,
        j.wrong_peer,
        j.out_of_order,
        j.duplicate,
        j.old_stream,
        j.implausible,
        j.flood_overflow,
        r.packets_missing,
        r.stream_restarts,
        r.clock_steps,
        if r.authenticated { "" } else { " (unauthenticated)" },
        r.engagement.name(),
        r.transitions_total,
        r.engaged_ticks,
        r.estop_ticks,
        r.commands_out_of_rate,
        r.limit_violations,
        r.rate_violations,
        r.nan_commands,
        r.hold_ticks,
        r.link.live_s,
        r.link.stale_s,
        r.link.lost_s,
    )
}

/// The live controller of `a`: its setup (robot, policy run, configurations) and the
/// command source for the calibration, with the operator's height applied.
fn live_source(ctx: &Ctx, a: &LiveArgs, curate: Option<(&Path, CurateConfig)>) -> Result<(LiveSetup, ControlledSource)> {
    let calib = a.calib.as_deref().context("--calib is required (a calibration JSON from `bodyhand calibrate`)")?;
    let calibration = load_calibration(calib)?;
    let setup = LiveSetup::load(
        &a.robot,
        &LiveOptions {
            policy: a.policy.as_deref(),
            tracker: &a.tracker,
            plant_config: a.plant_config.as_deref(),
            gate_config: a.gate_config.as_deref(),
            hands_config: a.hands_config.as_deref(),
            harness: a.harness,
        },
    )?;
    let setup = match curate {
        Some((p, c)) => setup.with_curate_config(p, c),
        None => setup,
    };
    if let Some(r) = &setup.run {
        ctx.info(format!(
            "[teleop] residual {} ({}), with its run's configurations: plant {}, gate {}",
            r.dir.display(),
            r.variant.name(),
            bodyhand_teleop::setup::provenance(&setup.plant_config),
            bodyhand_teleop::setup::provenance(&setup.gate_config)
        ));
    }
    let mut source = setup.source(&calibration)?;
    if let Some(h) = a.subject_height {
        if !(h.is_finite() && (0.5..=2.5).contains(&h)) {
            bail!("--subject-height {h}: expected the operator's height in metres (0.5-2.5)");
        }
        source.reference.set_subject_height(h);
    }
    Ok((setup, source))
}

/// What one live run leaves for its summary.
struct LiveRun {
    report: RuntimeReport,
    output: String,
    sim: serde_json::Value,
    recorder: Option<TickRecorder>,
    state: serde_json::Value,
}

/// Where the loop's ticks go and what it was started with.
struct LoopPlan<'a> {
    ctx: &'a Ctx,
    a: &'a LiveArgs,
    cfg: TeleopConfig,
    listen: SocketAddr,
    auth: Authentication,
    stop: Arc<AtomicBool>,
}

impl LoopPlan<'_> {
    /// Runs the loop until the stream ends, into `sink` behind `safety`.
    fn run(self, source: &mut ControlledSource, sink: &mut dyn CommandSink, safety: SafetyFilter, what: &str) -> Result<RuntimeReport> {
        let (ctx, clock) = (self.ctx, self.a.clock);
        run_loop(self.cfg, self.listen, safety, self.auth, source, sink, &self.stop, self.a.duration, |rt| {
            control_by_signals(rt)?;
            rt.on_transition(log_transition);
            rt.set_clock(clock.into());
            ctx.info(format!(
                "[teleop] listening on udp://{}, {what}; SIGUSR1 engages, SIGUSR2 disengages, SIGQUIT e-stops, Ctrl-C stops",
                rt.local_addr()?
            ));
            Ok(())
        })
    }
}

/// The loop on `--send`: commands to the robot at `to`, its state back.
fn run_to_robot(
    plan: LoopPlan,
    robot: &Robot,
    source: &mut ControlledSource,
    recorder: Option<TickRecorder>,
    to: SocketAddr,
) -> Result<LiveRun> {
    let link = RobotLink::new(robot, to, &plan.auth).with_context(|| format!("opening the command stream to udp://{to}"))?;
    let mut sink = Recorded { inner: link, recorder, sim: false };
    let safety = robot_safety(robot, &plan.cfg)?;
    let report = plan.run(source, &mut sink, safety, &format!("sending to udp://{to}"))?;
    let state = json!(sink.inner.counters);
    Ok(LiveRun { report, output: format!("udp://{to}"), sim: serde_json::Value::Null, recorder: sink.recorder, state })
}

/// The loop on `--sim`: the MuJoCo plant, scored with the eval metrics.
fn run_in_sim(plan: LoopPlan, setup: &LiveSetup, source: &mut ControlledSource, recorder: Option<TickRecorder>) -> Result<LiveRun> {
    let robot = &setup.robot;
    let plant = LivePlant::new(robot.clone(), &setup.model.cfg)?.with_couplings(setup.model.couplings.clone());
    // The simulated robot is placed at the operator's first pose; a physical one
    // always blends there from where it stands.
    let safety = SafetyFilter::for_simulated_plant(&plant, CONTROL_DT, &plan.cfg.safety)
        .map_err(|e| anyhow::anyhow!("{}: {e}", robot.profile_path.display()))?;
    let mut sink = Recorded { inner: SimSink::new(plant), recorder, sim: true };
    let report = plan.run(source, &mut sink, safety, "stepping the MuJoCo plant")?;
    let s = &sink.inner;
    let m = s.plant.metrics();
    let sim = json!({"control_steps": s.steps, "diverged": s.diverged, "root_height_final_m": s.root_z(), "root_height_min_m": s.min_root_z,
        "metrics": m.to_aggregate(), "measured_ticks": m.frames});
    Ok(LiveRun { report, output: "sim".to_string(), sim, recorder: sink.recorder, state: serde_json::Value::Null })
}

fn run_live(ctx: &Ctx, a: LiveArgs) -> Result<()> {
    let listen = parse_udp("--listen", a.listen.as_deref().unwrap_or_default())?;
    if let Some(d) = a.duration {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration {d}: must be a positive number of seconds");
        }
    }
    if let Some(path) = &a.record {
        bodyhand_record::EpisodeRecording::check_target(path).context("--record")?;
    }
    let cfg = load_config(&a.config)?;
    let curate = a.curate_config.as_deref().map(|p| CurateConfig::load(p).map(|c| (p, c))).transpose()?;
    let send = a.send.as_deref().map(|s| parse_udp("--send", s)).transpose()?;
    if !a.sim && send.is_none() {
        bail!("teleop needs an output: --sim (MuJoCo plant) or --send udp://HOST:PORT");
    }
    let auth = link_authentication(ctx, a.link_key.as_deref(), a.allow_unauthenticated)?;
    let (setup, mut source) = live_source(ctx, &a, curate)?;
    let recorder = a.record.as_deref().map(TickRecorder::create).transpose()?;
    let plan = LoopPlan { ctx, a: &a, cfg, listen, auth, stop: stop_on_ctrl_c()? };
    let run = match send {
        Some(to) => run_to_robot(plan, &setup.robot, &mut source, recorder, to)?,
        None => run_in_sim(plan, &setup, &mut source, recorder)?,
    };
    let recording = match run.recorder {
        Some(r) => {
            let (path, frames) = r.finish()?;
            json!({"path": path.display().to_string(), "frames": frames})
        }
        None => serde_json::Value::Null,
    };
    let mut v = report_json(&setup.robot, &run.report, &run.output);
    v["sim"] = run.sim;
    v["robot_state"] = run.state;
    v["recording"] = recording;
    for (k, x) in setup.describe().as_object().into_iter().flatten() {
        v[k] = x.clone();
    }
    ctx.emit(&v, || report_human(&run.report));
    Ok(())
}

/// Reads a calibration JSON written by `bodyhand calibrate`.
pub fn load_calibration(path: &Path) -> Result<Calibration> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str::<Calibration>(&text).with_context(|| format!("{}: not a calibration file", path.display()))
}

/// A sink with an optional recording of every tick: the operator's current frame from
/// the tick's reference, the command, and with `--sim` the robot and its errors.
pub struct Recorded<S> {
    pub inner: S,
    pub recorder: Option<TickRecorder>,
    sim: bool,
}

/// What a recording reads of the robot (the simulated plant only).
trait RobotView {
    fn plant(&self) -> Option<&LivePlant>;
}
impl RobotView for SimSink {
    fn plant(&self) -> Option<&LivePlant> {
        Some(&self.plant)
    }
}
impl RobotView for RobotLink {
    fn plant(&self) -> Option<&LivePlant> {
        None
    }
}

impl<S: CommandSink + RobotView> CommandSink for Recorded<S> {
    fn send(&mut self, cmd: &CommandOut<'_>, reference: Option<&dyn ReferenceWindow>) {
        self.inner.send(cmd, reference);
        if let Some(r) = &mut self.recorder {
            let plant = if self.sim { self.inner.plant() } else { None };
            r.tick(cmd, reference, plant);
        }
    }
    fn poll_state(&mut self) -> Option<bool> {
        self.inner.poll_state()
    }
    fn state(&self) -> Option<&bodyhand_plant::control::RobotState> {
        self.inner.state()
    }
}

/// `teleop --record`: one rerun frame per control tick (timeline `frame` = the command
/// sequence number, `time` = receiver time): the operator's current frame, the link
/// state, residual authority and safety tracking flag, and with `--sim` the robot's
/// bodies, fingertips and per-tick errors against the tick's reference.
pub struct TickRecorder {
    rec: bodyhand_record::EpisodeRecording,
    parents: Option<Vec<Option<usize>>>,
    bodies: Vec<[f64; 3]>,
    failure: Option<anyhow::Error>,
}

impl TickRecorder {
    pub fn create(path: &Path) -> Result<TickRecorder> {
        Ok(TickRecorder {
            rec: bodyhand_record::EpisodeRecording::create(path, "bodyhand_teleop")?,
            parents: None,
            bodies: Vec::new(),
            failure: None,
        })
    }

    fn tick(&mut self, cmd: &CommandOut<'_>, reference: Option<&dyn ReferenceWindow>, plant: Option<&LivePlant>) {
        if self.failure.is_some() {
            return;
        }
        self.rec.set_frame(cmd.seq as i64, cmd.time);
        let r = (|| -> Result<()> {
            if let Some(w) = reference {
                self.rec.log_human(w.frame(0).human)?;
            }
            self.rec.log_signal("link_state", cmd.state as f64)?;
            self.rec.log_signal("authority", cmd.authority as f64)?;
            self.rec.log_signal("safety_tracking", if cmd.tracking { 1.0 } else { 0.0 })?;
            if let Some(p) = plant {
                if self.parents.is_none() {
                    let parents = p.sim.body_parents();
                    self.rec.robot_tree(&parents);
                    self.parents = Some(parents);
                }
                p.sim.body_positions(&mut self.bodies);
                self.rec.log_robot("robot", &self.bodies)?;
                let robot = p.geometry();
                let tips: Vec<[f64; 3]> = robot.tips.iter().flatten().copied().collect();
                self.rec.log_robot_points("robot", "fingertips", &tips)?;
                if let Some(w) = reference {
                    let f = w.frame(0);
                    for (k, v) in FrameErrors::of(&robot, f.geometry, f.human_thumb_dist).named() {
                        if let Some(v) = v {
                            self.rec.log_error("robot", k, v)?;
                        }
                    }
                }
            }
            Ok(())
        })();
        if let Err(e) = r {
            self.failure = Some(e);
        }
    }

    /// Saves the recording; the first logging error, if any, fails the run instead.
    pub fn finish(self) -> Result<(PathBuf, u64)> {
        if let Some(e) = self.failure {
            return Err(e.context("writing the teleop recording"));
        }
        let frames = self.rec.frames();
        Ok((self.rec.finish()?, frames))
    }
}
