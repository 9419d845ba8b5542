//! `bodyhand demo`: every stage that exists, end to end on bundled data.

use crate::report::Ctx;
use anyhow::Result;
use bodyhand_robot::{hold_pose_check, Robot};
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    /// Where the demo writes its artifacts.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
}

pub fn run(ctx: &Ctx, args: Args) -> Result<()> {
    ctx.info(format!("[demo] 1/1 robot: loading {}", args.robot.display()));
    let robot = Robot::load(&args.robot)?;
    let info = super::robot::info_json(&robot);
    let hold = hold_pose_check(&robot, 5.0);
    ctx.info(format!(
        "[demo]   {}: {} body DoF, {} hand DoF, {:.1} kg, {:.2} m; PD hold 5 s drift {:.1} mm",
        robot.name,
        robot.body_joints.len(),
        robot.hand_joints.len(),
        robot.total_mass(),
        info["standing_height_m"].as_f64().unwrap_or(0.0),
        hold.pelvis_drift_m * 1e3
    ));
    let summary = json!({"robot": info, "hold_check": hold, "out": args.out.display().to_string()});
    bodyhand_fileio::write_json_atomic(&args.out.join("summary.json"), &summary)?;
    ctx.emit(&summary, || format!("[demo] done; summary in {}", args.out.join("summary.json").display()));
    Ok(())
}
