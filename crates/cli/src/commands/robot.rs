//! `bodyhand robot info|check|init|lint`.

use crate::report::Ctx;
use anyhow::{Context, Result};
use bodyhand_robot::draft::draft_profile;
use bodyhand_robot::{hold_pose_check, standing_height, step_timing, GroupKind, Robot};
use serde_json::json;
use std::path::{Path, PathBuf};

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
    /// Draft a profile from an MJCF (the robot or a scene including it): groups, effectors,
    /// hands, home pose; prints what it guessed and what must be confirmed.
    Init {
        /// The robot's MJCF (or a scene that includes it).
        mjcf: PathBuf,
        /// Where to write the profile TOML (a hand config is written next to it).
        #[arg(long)]
        out: PathBuf,
        /// Overwrite existing files.
        #[arg(long)]
        force: bool,
    },
    /// Check a profile: default pose vs limits, feet on the floor, home-pose
    /// self-contacts, palm and fingertip frame conventions (by flexing the fingers).
    Lint {
        #[arg(long, default_value = "assets/robots/ao29/ao29.toml")]
        robot: PathBuf,
    },
}

pub fn run(ctx: &Ctx, args: Args) -> Result<()> {
    match args.cmd {
        Cmd::Info { robot } => info(ctx, &robot),
        Cmd::Check { robot, seconds } => check(ctx, &robot, seconds),
        Cmd::Init { mjcf, out, force } => init(ctx, &mjcf, &out, force),
        Cmd::Lint { robot } => lint(ctx, &robot),
    }
}

fn init(ctx: &Ctx, mjcf: &Path, out: &Path, force: bool) -> Result<()> {
    anyhow::ensure!(mjcf.is_file(), "{}: MJCF file not found", mjcf.display());
    let draft = draft_profile(mjcf, out)?;
    let hands_path = out.with_file_name(format!("{}_hands.toml", out.file_stem().and_then(|s| s.to_str()).unwrap_or("robot")));
    for p in std::iter::once(out).chain(draft.hands_toml.as_ref().map(|_| hands_path.as_path())) {
        anyhow::ensure!(force || !p.exists(), "{}: already exists (pass --force to overwrite)", p.display());
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    bodyhand_fileio::write_atomic(out, draft.profile_toml.as_bytes()).with_context(|| format!("writing {}", out.display()))?;
    if let Some(h) = &draft.hands_toml {
        bodyhand_fileio::write_atomic(&hands_path, h.as_bytes()).with_context(|| format!("writing {}", hands_path.display()))?;
    }
    // The draft must load as it stands; say so now rather than at the next command.
    let loads = Robot::load(out).map(|_| ()).map_err(|e| e.to_string());
    let v = json!({
        "profile": out.display().to_string(),
        "hands_config": draft.hands_toml.as_ref().map(|_| hands_path.display().to_string()),
        "body_dofs": draft.body_dofs,
        "hand_dofs": draft.hand_dofs,
        "fingers_per_hand": draft.fingers_per_hand,
        "guessed": draft.guessed,
        "confirm": draft.confirm,
        "loads": loads.is_ok(),
        "load_error": loads.as_ref().err(),
    });
    ctx.emit(&v, || {
        let mut s = format!(
            "drafted {} ({} body DoF, {} hand DoF{})
",
            out.display(),
            draft.body_dofs,
            draft.hand_dofs,
            if draft.fingers_per_hand > 0 { format!(", {} fingers per hand", draft.fingers_per_hand) } else { String::new() }
        );
        if draft.hands_toml.is_some() {
            s += &format!(
                "  hand config: {}
",
                hands_path.display()
            );
        }
        s += "guessed:
";
        for g in &draft.guessed {
            s += &format!(
                "  - {g}
"
            );
        }
        s += "confirm:
";
        for c in &draft.confirm {
            s += &format!(
                "  - {c}
"
            );
        }
        match &loads {
            Ok(()) => s += &format!("the draft loads; next: bodyhand robot lint --robot {}", out.display()),
            Err(e) => s += &format!("the draft does not load yet: {e}"),
        }
        s
    });
    Ok(())
}

fn lint(ctx: &Ctx, path: &Path) -> Result<()> {
    let robot = Robot::load(path)?;
    let checks = bodyhand_robot::lint::lint(&robot);
    let failed = checks.iter().filter(|c| !c.ok).count();
    let v = json!({ "robot": robot.name, "checks": checks, "failed": failed });
    ctx.emit(&v, || {
        let mut s = format!(
            "lint {} ({}):
",
            robot.name,
            path.display()
        );
        for c in &checks {
            s += &format!(
                "  [{}] {:<24} {}
",
                if c.ok { "ok" } else { "FAIL" },
                c.check,
                c.message
            );
        }
        s += &format!("{} of {} checks passed", checks.len() - failed, checks.len());
        s
    });
    if failed > 0 {
        anyhow::bail!("{}: {failed} lint checks failed", path.display());
    }
    Ok(())
}

pub fn info_json(robot: &Robot) -> serde_json::Value {
    let step_s = step_timing(robot, 1000);
    let groups: serde_json::Map<String, serde_json::Value> = robot.groups.iter().map(|g| (g.name.clone(), json!(g.range.len()))).collect();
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
            robot.name,
            robot.nq(),
            robot.nv(),
            robot.nu(),
            robot.body_joints.len(),
            robot.hand_joints.len()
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
