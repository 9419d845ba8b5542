//! `bodyhand`: the command line over the pipeline crates. Each subcommand lives in
//! `commands/<name>.rs`, parses its arguments, calls library code, prints a human
//! summary (stderr) or a machine-readable one (`--json`, stdout).

use clap::{Parser, Subcommand};

mod commands;
mod motion_args;
mod report;

#[derive(Parser)]
#[command(name = "bodyhand", version, about = "Whole-body humanoid teleoperation with gated residual body-hand coordination")]
struct Cli {
    /// Print a machine-readable JSON summary on stdout.
    #[arg(long, global = true)]
    json: bool,
    #[command(subcommand)]
    command: Command,
}

// Parsed once at start-up, so the size of its largest variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Residual-benchmark suites: build one from the synthesizer, or wrap a corpus.
    Suite(commands::suite::Args),
    /// The residual benchmark on a suite (Tables III and IV).
    Eval(commands::eval::Args),
    /// Inspect or check a robot (MJCF + profile).
    Robot(commands::robot::Args),
    /// Morphology calibration from paired human/robot poses.
    Calibrate(commands::calibrate::Args),
    /// Body IK retargeting of clips or corpora (and --compare, Table I).
    Retarget(commands::retarget::Args),
    /// DexPilot hand retargeting of a clip: per-frame hand joint targets and metrics.
    Hands(commands::hands::Args),
    /// Human motion files: inspect, convert (BVH of any rig, SMPL .npz, canonical clips).
    Motion(commands::motion::Args),
    /// Benchmarks of each stage.
    Bench(commands::bench::Args),
    /// Run the whole pipeline end to end on bundled data.
    Demo(commands::demo::Args),
    /// Train a policy with PPO on a registered task (e.g. cartpole).
    Train(commands::train::Args),
    /// Corpus curation: validation, transient repair, foot-height alignment, screening.
    Curate(commands::curate::Args),
    /// Human-motion action gate over a clip: m^M, m^L statistics and a plot over time.
    Gate(commands::gate::Args),
    /// Live 50 Hz teleop from an XR stream (and `teleop replay`: stream a clip as XR packets).
    Teleop(commands::teleop::Args),
}

fn main() {
    let cli = Cli::parse();
    let ctx = report::Ctx { json: cli.json };
    let result = match cli.command {
        Command::Suite(a) => commands::suite::run(&ctx, a),
        Command::Eval(a) => commands::eval::run(&ctx, a),
        Command::Robot(a) => commands::robot::run(&ctx, a),
        Command::Calibrate(a) => commands::calibrate::run(&ctx, a),
        Command::Retarget(a) => commands::retarget::run(&ctx, a),
        Command::Hands(a) => commands::hands::run(&ctx, a),
        Command::Motion(a) => commands::motion::run(&ctx, a),
        Command::Bench(a) => commands::bench::run(&ctx, a),
        Command::Demo(a) => commands::demo::run(&ctx, a),
        Command::Train(a) => commands::train::run(&ctx, a),
        Command::Curate(a) => commands::curate::run(&ctx, a),
        Command::Gate(a) => commands::gate::run(&ctx, a),
        Command::Teleop(a) => commands::teleop::run(&ctx, a),
    };
    if let Err(e) = result {
        let msg: Vec<String> = e.chain().map(|c| c.to_string()).collect();
        eprintln!("error: {}", msg.join(": "));
        std::process::exit(1);
    }
}
