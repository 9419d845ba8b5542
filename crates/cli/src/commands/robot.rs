//! `bodyhand robot info|check`.

use crate::report::Ctx;
use anyhow::Result;
use bodyhand_robot::{hold_pose_check, standing_height, step_timing, GroupKind, Robot};
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// Sizes, groups, mass, standing height and raw mj_step speed.
    Info {
        #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
        robot: PathBuf,
    },
    /// Hold the home pose with the PD actuators alone (no support) and report drift.
    Check {
        #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
        robot: PathBuf,
        /// Simulated seconds to hold.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
    },
}

pub fn run(ctx: &Ctx, args: Args) -> Result<()> {
    match args.cmd {
        Cmd::Info { robot } => info(ctx, &robot),
        Cmd::Check { robot, seconds } => check(ctx, &robot, seconds),
    }
}

pub fn info_json(robot: &Robot) -> serde_json::Value {
    let step_s = step_timing(robot, 1000);
    let groups: serde_json::Map<String, serde_json::Value> = robot
        .groups
        .iter()
        .map(|g| (g.name.clone(), json!(g.range.len())))
        .collect();
    json!({
        "name": robot.name,
        "profile": robot.profile_path.display().to_string(),
        "mjcf": robot.mjcf_path.display().to_string(),
        "nq": robot.nq(),
        "nv": robot.nv(),
        "nu": robot.nu(),
        "body_dofs": robot.body_joints.len(),
        "hand_dofs": robot.hand_joints.len(),
        "groups": groups,
        "effectors": robot.effectors.iter().map(|e| e.name.clone()).collect::<Vec<_>>(),
        "hands": robot.hands.len(),
        "total_mass_kg": robot.total_mass(),
        "standing_height_m": standing_height(robot),
        "mj_step_1000_s": step_s * 1000.0,
        "mj_step_us": step_s * 1e6,
    })
}

fn info(ctx: &Ctx, path: &PathBuf) -> Result<()> {
    let robot = Robot::load(path)?;
    let v = info_json(&robot);
    ctx.emit(&v, || {
        let mut s = format!(
            "robot {}: nq {} nv {} nu {}\n  body DoF {}  hand DoF {}\n  groups:",
            robot.name, robot.nq(), robot.nv(), robot.nu(), robot.body_joints.len(), robot.hand_joints.len()
        );
        for g in &robot.groups {
            let kind = if g.kind == GroupKind::Body { "body" } else { "hand" };
            s += &format!(" {}={} ({kind})", g.name, g.range.len());
        }
        s += &format!(
            "\n  total mass {:.2} kg, standing height {:.3} m\n  1000 mj_step: {:.1} ms ({:.1} us/step)",
            v["total_mass_kg"].as_f64().unwrap_or(0.0),
            v["standing_height_m"].as_f64().unwrap_or(0.0),
            v["mj_step_1000_s"].as_f64().unwrap_or(0.0) * 1e3,
            v["mj_step_us"].as_f64().unwrap_or(0.0)
        );
        s
    });
    Ok(())
}

fn check(ctx: &Ctx, path: &PathBuf, seconds: f64) -> Result<()> {
    anyhow::ensure!(seconds > 0.0 && seconds.is_finite(), "--seconds must be positive");
    let robot = Robot::load(path)?;
    let c = hold_pose_check(&robot, seconds);
    let v = serde_json::to_value(&c)?;
    ctx.emit(&v, || {
        format!(
            "held home pose for {:.1} s: pelvis drift {:.1} mm, lowest pelvis height {:.1}% of start -> {}",
            c.seconds,
            c.pelvis_drift_m * 1e3,
            c.min_height_ratio * 100.0,
            if c.stayed_standing { "stayed standing" } else { "FELL" }
        )
    });
    if !c.stayed_standing {
        anyhow::bail!("{}: robot did not stay standing (drift {:.3} m)", path.display(), c.pelvis_drift_m);
    }
    Ok(())
}
