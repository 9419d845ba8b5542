//! `bodyhand teleop`: the live 50 Hz runtime (XR stream in over UDP, safe joint
//! targets out to the MuJoCo plant or a UDP command stream), and `bodyhand teleop
//! replay`, which streams a recorded clip as XR packets in real time with optional
//! seeded loss and jitter. Wire formats: docs/teleop-protocol.md.

use crate::inputs::MotionSource;
use crate::report::Ctx;
use anyhow::{bail, Context, Result};
use bodyhand_teleop::command_stream::{names_hash, CommandOut};
use bodyhand_teleop::runtime::{CommandSink, CommandSource, Runtime, RuntimeReport};
use bodyhand_teleop::{replay, CommandSender, ReplayControl, ReplayOptions, SafetyFilter, TeleopConfig, CONTROL_DT};
use bodyhand_calibrate::Calibration;
use bodyhand_coordination::GateConfig;
use bodyhand_hands::HandsConfig;
use bodyhand_motion::canonical::HumanFrame;
use bodyhand_plant::setup::{DEFAULT_GATE_CONFIG, DEFAULT_PLANT_CONFIG};
use bodyhand_plant::metrics::FrameErrors;
use bodyhand_plant::reference::FrameGeometry;
use bodyhand_plant::{merge_layout, CommandPipeline, EpisodeMetrics, LivePlant, PlantConfig};
use bodyhand_coordination::PAST;
use std::cell::{Cell, RefCell};
use std::rc::Rc;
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
    /// The operator's height (m): human positions are scaled by calibration subject
    /// height / this before the calibration applies (default: the calibration's subject).
    #[arg(long)]
    pub subject_height: Option<f64>,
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
    /// Write a rerun recording (.rrd): per tick the operator's frame, the link signals
    /// and, with --sim, the robot and its per-tick errors.
    #[arg(long)]
    pub record: Option<PathBuf>,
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
    simulated: bool,
    on_bound: impl FnOnce(SocketAddr),
) -> Result<RuntimeReport> {
    let mut safety = SafetyFilter::from_robot(robot, CONTROL_DT, &cfg.safety).map_err(|e| anyhow::anyhow!("{}: {e}", robot.profile_path.display()))?;
    if simulated {
        // The simulated robot is placed at the operator's first pose; a physical one
        // always blends there from where it stands.
        safety.join_first_command();
    }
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
    let send = a.send.as_deref().map(|s| parse_udp("--send", s)).transpose()?;
    if !a.sim && send.is_none() {
        bail!("teleop needs an output: --sim (MuJoCo plant) or --send udp://HOST:PORT");
    }
    let calib = a.calib.as_deref().context("--calib is required (a calibration JSON from `bodyhand calibrate`)")?;
    let calibration = load_calibration(calib)?;
    let robot = Arc::new(Robot::load(&a.robot)?);
    let mut source = online_pipeline(robot.clone(), &calibration, a.policy.as_deref())?;
    if let Some(h) = a.subject_height {
        if !(h.is_finite() && (0.5..=2.5).contains(&h)) {
            bail!("--subject-height {h}: expected the operator's height in metres (0.5-2.5)");
        }
        source.pipeline.set_subject_height(h);
    }
    let stop = stop_on_ctrl_c()?;
    let names = command_joint_names(&robot);
    let recorder = match &a.record {
        Some(path) => {
            let human = Rc::new(RefCell::new(None));
            source.human = Some(human.clone());
            Some(TickRecorder::create(path, human)?)
        }
        None => None,
    };
    let (report, output, sim, recorder) = match send {
        Some(to) => {
            let sender = CommandSender::new(to, &names).with_context(|| format!("opening the command stream to udp://{to}"))?;
            let mut sink = RecordingSender { inner: sender, recorder };
            let r = run_loop(&robot, cfg, listen, &mut source, &mut sink, &stop, a.duration, false, |addr| ctx.info(format!("[teleop] listening on udp://{addr}, sending to udp://{to}; Ctrl-C stops")))?;
            (r, format!("udp://{to}"), serde_json::Value::Null, sink.recorder)
        }
        None => {
            let reference = Rc::new(Cell::new(None));
            source.reference = Some(reference.clone());
            let mut sink = PlantSink::new(robot.clone(), source.anchor.clone(), reference)?;
            sink.recorder = recorder;
            let r = run_loop(&robot, cfg, listen, &mut source, &mut sink, &stop, a.duration, true, |addr| ctx.info(format!("[teleop] listening on udp://{addr}, stepping the MuJoCo plant; Ctrl-C stops")))?;
            let m = sink.metrics();
            let sim = json!({"control_steps": sink.steps, "diverged": sink.diverged, "root_height_final_m": sink.root_z(), "root_height_min_m": sink.min_root_z,
                "metrics": m.to_aggregate(), "measured_ticks": m.frames});
            (r, "sim".to_string(), sim, sink.recorder.take())
        }
    };
    let recording = match recorder {
        Some(r) => {
            let (path, frames) = r.finish()?;
            json!({"path": path.display().to_string(), "frames": frames})
        }
        None => serde_json::Value::Null,
    };
    let mut v = report_json(&robot, &report, &output);
    v["sim"] = sim;
    v["recording"] = recording;
    ctx.emit(&v, || report_human(&report));
    Ok(())
}

/// The online command pipeline of `bodyhand_plant` (calibrated targets -> body IK ->
/// reference tracker a^B; DexPilot q^H; action gate; merge) as the loop's command
/// source: body targets then hand targets, rad.
pub struct PipelineSource {
    pub pipeline: CommandPipeline,
    nb: usize,
    root_adr: usize,
    /// The latest tick's retargeted root pose (position, quaternion): the `--sim`
    /// plant's support-harness anchor.
    pub anchor: Rc<Cell<Option<[f64; 7]>>>,
    /// With `--sim`, the latest tick's task-space reference for the eval metrics
    /// (None: not wanted, the command path skips its FK pass).
    pub reference: Option<Rc<Cell<Option<TickReference>>>>,
    /// With `--record`, the latest tick's human frame.
    pub human: Option<Rc<RefCell<Option<HumanFrame>>>>,
}

/// A tick's reference geometry and β-scaled human thumb-to-finger distances.
pub type TickReference = (FrameGeometry, [[f64; 4]; 2]);

impl CommandSource for PipelineSource {
    fn tick(&mut self, window: &[HumanFrame], authority: f64, out: &mut [f64]) {
        let m = self.pipeline.tick(window, authority);
        out[..self.nb].copy_from_slice(&m.body);
        out[self.nb..].copy_from_slice(&m.hand);
        let mut a = [0.0; 7];
        a.copy_from_slice(&self.pipeline.reference_qpos()[self.root_adr..self.root_adr + 7]);
        self.anchor.set(Some(a));
        if let Some(cell) = &self.reference {
            cell.set(Some(self.pipeline.reference_geometry(&window[PAST])));
        }
        if let Some(cell) = &self.human {
            match &mut *cell.borrow_mut() {
                Some(f) => f.clone_from(&window[PAST]),
                slot => *slot = Some(window[PAST].clone()),
            }
        }
    }
}

/// Builds the pipeline for `robot` with `calibration`; hands.toml next to the profile,
/// configs/gate.toml when present (else the built-in gate defaults, which equal it).
pub fn online_pipeline(robot: Arc<Robot>, calibration: &Calibration, policy: Option<&Path>) -> Result<PipelineSource> {
    if let Some(p) = policy {
        bail!("{}: the live pipeline runs with residual heads at zero; loading a residual policy into it is not supported yet", p.display());
    }
    let hands_cfg = HandsConfig::load(&HandsConfig::path_next_to(&robot.profile_path))?;
    let gate_path = Path::new(DEFAULT_GATE_CONFIG);
    let gate_cfg = if gate_path.is_file() { GateConfig::load(gate_path)? } else { GateConfig::default() };
    let layout = merge_layout(&robot);
    let nb = robot.body_joints.len();
    let root_adr = robot.root_qpos_adr;
    let pipeline = CommandPipeline::new(robot, calibration, &hands_cfg, &gate_cfg, layout)?;
    Ok(PipelineSource { pipeline, nb, root_adr, anchor: Rc::new(Cell::new(None)), reference: None, human: None })
}

/// Reads a calibration JSON written by `bodyhand calibrate`.
pub fn load_calibration(path: &Path) -> Result<Calibration> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str::<Calibration>(&text).with_context(|| format!("{}: not a calibration file", path.display()))
}

/// `--sim`: the live MuJoCo plant (`bodyhand_plant::LivePlant`: 4 physics substeps per
/// tick, support harness anchored at the tick's retargeted root). The robot starts at
/// its default pose; when the first live tick arrives it is placed at that tick's
/// retargeted root and commanded joints (as the offline plant resets to a reference
/// frame), so the harness does not yank it across the room.
pub struct PlantSink {
    plant: LivePlant,
    anchor: Rc<Cell<Option<[f64; 7]>>>,
    reference: Rc<Cell<Option<TickReference>>>,
    placed: bool,
    /// `--record`: the robot and its per-tick errors go into the recording too.
    pub recorder: Option<TickRecorder>,
    bodies: Vec<[f64; 3]>,
    parents: Vec<Option<usize>>,
    nb: usize,
    root_adr: usize,
    pub steps: u64,
    pub diverged: bool,
    pub min_root_z: f64,
}

impl PlantSink {
    pub fn new(robot: Arc<Robot>, anchor: Rc<Cell<Option<[f64; 7]>>>, reference: Rc<Cell<Option<TickReference>>>) -> Result<PlantSink> {
        let path = Path::new(DEFAULT_PLANT_CONFIG);
        let cfg = if path.is_file() { PlantConfig::load(path).map_err(|e| anyhow::anyhow!(e))? } else { PlantConfig::default() };
        let (nb, root_adr) = (robot.body_joints.len(), robot.root_qpos_adr);
        let plant = LivePlant::new(robot, cfg.harness, cfg.termination, cfg.substeps)?;
        let min_root_z = plant.qpos()[root_adr + 2];
        let parents = plant.sim.body_parents();
        Ok(PlantSink { plant, anchor, reference, placed: false, recorder: None, bodies: Vec::new(), parents, nb, root_adr, steps: 0, diverged: false, min_root_z })
    }

    /// The eval metrics of the run so far (SPEC §12 columns, frame means).
    pub fn metrics(&self) -> EpisodeMetrics {
        self.plant.metrics()
    }

    pub fn root_z(&self) -> f64 {
        self.plant.qpos()[self.root_adr + 2]
    }
}

impl CommandSink for PlantSink {
    fn send(&mut self, cmd: &CommandOut<'_>) {
        if self.diverged {
            return;
        }
        let a = self.root_adr;
        let anchor = match self.anchor.get() {
            Some(anchor) => {
                if !self.placed {
                    // The first live tick's posture, as the offline plant resets to a
                    // reference frame: the retargeted root, the commanded joints.
                    let mut q = self.plant.qpos().to_vec();
                    q[a..a + 7].copy_from_slice(&anchor);
                    let robot = self.plant.robot();
                    for (j, t) in robot.body_joints.iter().chain(&robot.hand_joints).zip(cmd.targets.iter()) {
                        q[j.qpos_adr] = *t;
                    }
                    self.plant.place(&q);
                    self.placed = true;
                }
                anchor
            }
            // Before the stream is live the harness holds the robot where it stands.
            None => {
                let mut here = [0.0; 7];
                here.copy_from_slice(&self.plant.qpos()[a..a + 7]);
                here
            }
        };
        self.plant.step(&cmd.targets[..self.nb], &cmd.targets[self.nb..], &anchor);
        // Scored: ticks whose commands are the command path's own (no safety blend to or
        // from the hold pose, which the offline plant does not have) for a fresh frame.
        let reference = self.reference.take();
        if let (true, true, Some((g, thumb))) = (self.placed, cmd.tracking, reference) {
            self.plant.measure(&g, &thumb);
        }
        if let Some(rec) = &mut self.recorder {
            self.plant.sim.body_positions(&mut self.bodies);
            let robot = self.plant.geometry();
            let errors = reference.map(|(g, thumb)| FrameErrors::of(&robot, &g, &thumb));
            rec.tick(cmd, Some((&self.parents, &self.bodies, &robot.tips, errors)));
        }
        self.steps += 1;
        self.diverged = self.plant.sim.diverged();
        self.min_root_z = self.min_root_z.min(self.root_z());
    }
}

/// `teleop --record`: one rerun frame per control tick (timeline `frame` = the command
/// sequence number, `time` = receiver time): the operator's current frame, the link
/// state, residual authority and safety tracking flag, and with `--sim` the robot's
/// bodies, fingertips and per-tick errors against the tick's reference.
pub struct TickRecorder {
    rec: bodyhand_record::EpisodeRecording,
    human: Rc<RefCell<Option<HumanFrame>>>,
    tree_set: bool,
    failure: Option<anyhow::Error>,
}

impl TickRecorder {
    pub fn create(path: &Path, human: Rc<RefCell<Option<HumanFrame>>>) -> Result<TickRecorder> {
        Ok(TickRecorder { rec: bodyhand_record::EpisodeRecording::create(path, "bodyhand_teleop")?, human, tree_set: false, failure: None })
    }

    /// `robot`: (body parents, body positions, fingertips [hand][finger], errors).
    #[allow(clippy::type_complexity)]
    pub fn tick(&mut self, cmd: &CommandOut<'_>, robot: Option<(&[Option<usize>], &[[f64; 3]], &[[[f64; 3]; 5]; 2], Option<FrameErrors>)>) {
        if self.failure.is_some() {
            return;
        }
        self.rec.set_frame(cmd.seq as i64, cmd.time);
        let r = (|| -> Result<()> {
            if let Some(h) = self.human.borrow_mut().take() {
                self.rec.log_human(&h)?;
            }
            self.rec.log_signal("link_state", cmd.state as f64)?;
            self.rec.log_signal("authority", cmd.authority as f64)?;
            self.rec.log_signal("safety_tracking", if cmd.tracking { 1.0 } else { 0.0 })?;
            if let Some((parents, bodies, tips, errors)) = robot {
                if !self.tree_set {
                    self.rec.robot_tree(parents);
                    self.tree_set = true;
                }
                self.rec.log_robot("robot", bodies)?;
                let tips: Vec<[f64; 3]> = tips.iter().flatten().copied().collect();
                self.rec.log_robot_points("robot", "fingertips", &tips)?;
                if let Some(e) = errors {
                    for (k, v) in e.named() {
                        self.rec.log_error("robot", k, v)?;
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

/// `--send` with `--record`: the command stream, recorded.
pub struct RecordingSender {
    inner: CommandSender,
    recorder: Option<TickRecorder>,
}

impl CommandSink for RecordingSender {
    fn send(&mut self, cmd: &CommandOut<'_>) {
        self.inner.send(cmd);
        if let Some(r) = &mut self.recorder {
            r.tick(cmd, None);
        }
    }
}
