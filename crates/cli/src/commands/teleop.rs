//! `bodyhand teleop`: the live 50 Hz runtime (XR stream in over UDP, safe joint
//! targets out to the MuJoCo plant or a UDP command stream), and `bodyhand teleop
//! replay`, which streams a recorded clip as XR packets in real time with optional
//! seeded loss and jitter. Wire formats: docs/teleop-protocol.md.

use crate::inputs::MotionSource;
use crate::report::Ctx;
use anyhow::{bail, Context, Result};
use bodyhand_teleop::command_stream::names_hash;
use bodyhand_teleop::runtime::{CommandSink, CommandSource, Runtime, RuntimeReport};
use bodyhand_teleop::{replay, CommandSender, ReplayControl, ReplayOptions, SafetyFilter, TeleopConfig, CONTROL_DT};
use bodyhand_robot::Robot;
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
    /// Residual policy checkpoint (none: nominal commands only).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Where the XR stream arrives: udp://HOST:PORT.
    #[arg(long, required = true)]
    pub listen: Option<String>,
    /// Step the MuJoCo plant with the commands.
    #[arg(long, conflicts_with = "send")]
    pub sim: bool,
    /// Send the commands as a UDP stream to udp://HOST:PORT.
    #[arg(long)]
    pub send: Option<String>,
    /// Runtime configuration (buffer, link monitor, safety).
    #[arg(long, default_value = "configs/teleop.toml")]
    pub config: PathBuf,
    /// Stop after this many seconds (default: Ctrl-C, or the stream ending).
    #[arg(long)]
    pub duration: Option<f64>,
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
    #[command(flatten)]
    source: MotionSource,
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
    let opts = ReplayOptions { rate_hz: a.rate, drop: a.drop, jitter_s: a.jitter / 1000.0, seed: a.seed, speed: a.speed };
    opts.validate().map_err(anyhow::Error::msg)?;
    let clip = a.source.load(&a.clip)?;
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
    let r = sender.join().map_err(|_| anyhow::anyhow!("the replay thread panicked"))?.with_context(|| format!("streaming to udp://{to}"))?;
    let v = json!({
        "clip": clip.name,
        "to": format!("udp://{to}"),
        "rate_hz": opts.rate_hz,
        "speed": opts.speed,
        "drop": opts.drop,
        "jitter_ms": a.jitter,
        "seed": opts.seed,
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
/// stream's end, and reports. Shared by `teleop` and `bench teleop`.
pub fn run_loop(
    robot: &Robot,
    cfg: TeleopConfig,
    listen: SocketAddr,
    source: &mut dyn CommandSource,
    sink: &mut dyn CommandSink,
    stop: &AtomicBool,
    duration: Option<f64>,
    on_bound: impl FnOnce(SocketAddr),
) -> Result<RuntimeReport> {
    let safety = SafetyFilter::from_robot(robot, CONTROL_DT, &cfg.safety).map_err(|e| anyhow::anyhow!("{}: {e}", robot.profile_path.display()))?;
    let template = bodyhand_motion::canonical::HumanFrame {
        body_pos: [[0.0; 3]; 22],
        body_quat: [[1.0, 0.0, 0.0, 0.0]; 22],
        hands: [bodyhand_motion::canonical::HandFrame { keypoints: [[0.0; 3]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] }; 2],
    };
    let mut rt = Runtime::bind(listen, cfg, safety, &template)?;
    on_bound(rt.local_addr()?);
    Ok(rt.run(source, sink, stop, duration))
}

/// The summary every loop run prints.
pub fn report_json(robot: &Robot, r: &RuntimeReport, output: &str) -> serde_json::Value {
    let names = command_joint_names(robot);
    json!({
        "robot": robot.name,
        "output": output,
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
        "limit_violations": r.limit_violations,
        "rate_violations": r.rate_violations,
        "nan_commands": r.nan_commands,
        "hold_ticks": r.hold_ticks,
        "latency_us": { "p50": r.latency.p50_us, "p99": r.latency.p99_us, "max": r.latency.max_us, "mean": r.latency.mean_us },
        "link": r.link,
        "final_state": r.final_state.name(),
        "joint_names": names,
        "joint_names_hash": format!("{:016x}", names_hash(&names)),
    })
}

pub fn report_human(r: &RuntimeReport) -> String {
    format!(
        "{} ticks in {:.1} s: latency p50 {:.0} us, p99 {:.0} us, max {:.0} us; {} deadline misses\n  packets: {} received, {} accepted, {} dropped ({} malformed, {} out of order, {} duplicate), {} missing\n  safety: {} limit violations, {} rate violations, {} non-finite commands; {} hold ticks; link live {:.1} s, stale {:.1} s, lost {:.1} s",
        r.ticks,
        r.duration_s,
        r.latency.p50_us,
        r.latency.p99_us,
        r.latency.max_us,
        r.deadline_misses,
        r.packets_received,
        r.packets_accepted,
        r.packets_dropped,
        r.packets_malformed,
        r.packets_out_of_order,
        r.packets_duplicate,
        r.packets_missing,
        r.limit_violations,
        r.rate_violations,
        r.nan_commands,
        r.hold_ticks,
        r.link.live_s,
        r.link.stale_s,
        r.link.lost_s,
    )
}

fn run_live(ctx: &Ctx, a: LiveArgs) -> Result<()> {
    let listen = parse_udp("--listen", a.listen.as_deref().unwrap_or_default())?;
    if let Some(d) = a.duration {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration {d}: must be a positive number of seconds");
        }
    }
    let cfg = load_config(&a.config)?;
    let robot = Robot::load(&a.robot)?;
    let send = a.send.as_deref().map(|s| parse_udp("--send", s)).transpose()?;
    if !a.sim && send.is_none() {
        bail!("teleop needs an output: --sim (MuJoCo plant) or --send udp://HOST:PORT");
    }
    let mut source = online_pipeline(&robot, a.calib.as_deref(), a.policy.as_deref())?;
    let stop = stop_on_ctrl_c()?;
    let names = command_joint_names(&robot);
    let (report, output) = match send {
        Some(to) => {
            let mut sink = CommandSender::new(to, &names).with_context(|| format!("opening the command stream to udp://{to}"))?;
            let r = run_loop(&robot, cfg, listen, source.as_mut(), &mut sink, &stop, a.duration, |addr| ctx.info(format!("[teleop] listening on udp://{addr}, sending to udp://{to}; Ctrl-C stops")))?;
            (r, format!("udp://{to}"))
        }
        None => {
            let mut sink = plant_sink(&robot)?;
            let r = run_loop(&robot, cfg, listen, source.as_mut(), sink.as_mut(), &stop, a.duration, |addr| ctx.info(format!("[teleop] listening on udp://{addr}, stepping the MuJoCo plant; Ctrl-C stops")))?;
            (r, "sim".to_string())
        }
    };
    ctx.emit(&report_json(&robot, &report, &output), || report_human(&report));
    Ok(())
}

/// The online command pipeline (IK retarget -> reference tracker -> hands -> gate ->
/// residual -> merge) of `bodyhand_plant`, as the loop's command source.
pub fn online_pipeline(robot: &Robot, calib: Option<&Path>, policy: Option<&Path>) -> Result<Box<dyn CommandSource>> {
    let _ = (calib, policy);
    bail!("{}: this build's bodyhand_plant has no online command pipeline yet; `teleop` cannot produce commands", robot.profile_path.display())
}

/// The single-environment MuJoCo plant as the loop's sink (`--sim`).
pub fn plant_sink(robot: &Robot) -> Result<Box<dyn CommandSink>> {
    bail!("{}: this build's bodyhand_plant has no single-environment plant for --sim yet", robot.profile_path.display())
}
