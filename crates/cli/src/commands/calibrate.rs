//! `bodyhand calibrate`: paired poses -> calibration JSON (triaxial or scalar), with
//! identifiability (rank, condition number) and per-effector fit residuals;
//! `bodyhand calibrate author`: the seven paired poses for any robot.

use crate::report::Ctx;
use anyhow::{Context, Result};
use bodyhand_calibrate::{author_pairs, calibrate, render_pairs, Mode, PairSet};
use bodyhand_robot::Robot;
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    #[command(flatten)]
    fit: FitArgs,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// Author the seven calibration pairs for a robot: the canonical human poses, the
    /// robot's body joints fitted to them by limb directions within limits, on its soles.
    Author {
        #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
        robot: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Draw each pair side by side as PNG into this directory.
        #[arg(long)]
        render: Option<PathBuf>,
    },
}

#[derive(clap::Args)]
struct FitArgs {
    #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
    robot: PathBuf,
    #[arg(long, default_value = "assets/calibration/ao29_pairs.json")]
    pairs: PathBuf,
    /// triaxial (all poses) or scalar (height ratio + T-pose offsets).
    #[arg(long, default_value = "triaxial")]
    mode: Mode,
    /// Where to write the calibration JSON.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Draw each pair side by side as PNG into this directory.
    #[arg(long)]
    render: Option<PathBuf>,
}

pub fn run(ctx: &Ctx, a: Args) -> Result<()> {
    if let Some(Cmd::Author { robot, out, render }) = a.cmd {
        return author(ctx, &robot, &out, render.as_deref());
    }
    fit(ctx, a.fit)
}

fn author(ctx: &Ctx, robot_path: &std::path::Path, out: &std::path::Path, render: Option<&std::path::Path>) -> Result<()> {
    let robot = Robot::load(robot_path)?;
    let t = std::time::Instant::now();
    let (pairs, fits) = author_pairs(&robot).map_err(|e| anyhow::anyhow!("{}: {e}", robot_path.display()))?;
    let seconds = t.elapsed().as_secs_f64();
    bodyhand_fileio::write_json_atomic(out, &pairs).with_context(|| format!("writing {}", out.display()))?;
    let rendered = match render {
        Some(dir) => render_pairs(&robot, &pairs, dir)?,
        None => vec![],
    };
    let v = json!({
        "robot": robot.name,
        "out": out.display().to_string(),
        "poses": fits,
        "subject_height_m": pairs.subject_height,
        "seconds": seconds,
        "rendered": rendered.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
    });
    ctx.emit(&v, || {
        let mut s = format!("{} pairs for {} -> {} ({:.2} s)\n", pairs.poses.len(), robot.name, out.display(), seconds);
        for f in &fits {
            let worst = f.direction_err_deg.iter().max_by(|a, b| a.1.total_cmp(b.1));
            let worst_o = f.orientation_err_deg.iter().max_by(|a, b| a.1.total_cmp(b.1));
            s += &format!(
                "  {:<15} root height {:.3} m, worst limb direction {} {:.1} deg, worst orientation {} {:.1} deg{}\n",
                f.name,
                f.root_height_m,
                worst.map(|w| w.0.as_str()).unwrap_or("-"),
                worst.map(|w| *w.1).unwrap_or(0.0),
                worst_o.map(|w| w.0.as_str()).unwrap_or("-"),
                worst_o.map(|w| *w.1).unwrap_or(0.0),
                if f.at_limits.is_empty() { String::new() } else { format!(", at limits: {}", f.at_limits.join(" ")) }
            );
        }
        if let Some(d) = render {
            s += &format!("  rendered into {}", d.display());
        }
        s
    });
    Ok(())
}

fn fit(ctx: &Ctx, a: FitArgs) -> Result<()> {
    let robot = Robot::load(&a.robot)?;
    let pairs = PairSet::load(&a.pairs)?;
    let cal = calibrate(&robot, &pairs, a.mode, &a.pairs)?;
    if let Some(out) = &a.out {
        bodyhand_fileio::write_json_atomic(out, &cal).with_context(|| format!("writing {}", out.display()))?;
    }
    let rendered = match &a.render {
        Some(dir) => render_pairs(&robot, &pairs, dir)?,
        None => vec![],
    };
    let v = json!({
        "mode": cal.mode,
        "robot": cal.robot,
        "poses": cal.poses.len(),
        "rank": cal.rank,
        "condition_number": cal.condition_number,
        "root": cal.root,
        "effectors": cal.effectors.iter().map(|e| json!({
            "name": e.name, "scale": e.scale, "offset_m": e.offset, "rank": e.rank, "unknowns": e.unknowns,
            "condition_number": e.condition_number, "residual_rms_mm": e.residual_rms_mm,
            "residual_per_pose_mm": e.residual_per_pose_mm,
        })).collect::<Vec<_>>(),
        "out": a.out.as_ref().map(|p| p.display().to_string()),
        "rendered": rendered.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
    });
    ctx.emit(&v, || {
        let mut s = format!(
            "{} calibration of {} from {} poses: rank {} (min), condition number {:.1} (max)\n  root: height ratio {:.4}, horizontal scale {:.4}, height residual {:.1} mm\n",
            match cal.mode { Mode::Triaxial => "triaxial", Mode::Scalar => "scalar" },
            cal.robot, cal.poses.len(), cal.rank, cal.condition_number, cal.root.height_ratio, cal.root.horizontal_scale, cal.root.height_residual_mm
        );
        for e in &cal.effectors {
            s += &format!(
                "  {:<12} scale [{:.3} {:.3} {:.3}]  offset [{:+.1} {:+.1} {:+.1}] mm  rank {}/{}  cond {:.1}  residual {:.1} mm rms\n",
                e.name, e.scale[0], e.scale[1], e.scale[2], e.offset[0] * 1e3, e.offset[1] * 1e3, e.offset[2] * 1e3,
                e.rank, e.unknowns, e.condition_number, e.residual_rms_mm
            );
        }
        if let Some(o) = &a.out {
            s += &format!("  written to {}", o.display());
        }
        s
    });
    Ok(())
}
