//! Project tasks: `cargo xtask setup | demo | test | python-test | bench [ARGS] | fuzz [TARGET ...]`.
//!
//! `setup` installs MuJoCo's shared library from the PyPI wheel `mujoco==3.17.0` into
//! `third_party/mujoco` (lib/ and include/), which `.cargo/config.toml` points the
//! build at. Every other task runs `setup` first, so a fresh clone needs nothing else.
//!
//! `python-test` installs the Python package the way a user does (`pip install ./python`
//! into a virtual environment under target/, maturin fetched by pip) and runs its pytest
//! suite, which compares with the `bodyhand` command `test` has built.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::Command;

mod ao29;
mod fuzz;

const MUJOCO_VERSION: &str = "3.17.0";

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (task, rest) = match args.split_first() {
        Some((t, r)) => (t.as_str(), r.to_vec()),
        None => ("help", vec![]),
    };
    let root = project_root();
    match task {
        "setup" => setup(&root),
        "gen-ao29" => {
            let out = root.join("assets/robots/ao29/ao29.xml");
            std::fs::write(&out, ao29::generate())?;
            eprintln!("xtask: wrote {}", out.display());
            Ok(())
        }
        "demo" => {
            setup(&root)?;
            let mut a = vec!["run", "--release", "-p", "bodyhand-cli", "--", "demo"];
            a.extend(rest.iter().map(String::as_str));
            cargo(&root, &a)
        }
        "test" => {
            setup(&root)?;
            // The Python crate is built and tested by `python-test` (maturin, as a user
            // builds it); left out here, the test build resolves exactly the features of
            // the `bodyhand` command's build, so it reuses that build instead of redoing it.
            let mut a = vec!["test", "--release", "--workspace", "--exclude", "xtask", "--exclude", "bodyhand-python"];
            a.extend(rest.iter().map(String::as_str));
            cargo(&root, &a)
        }
        "python-test" => {
            setup(&root)?;
            python_test(&root, &rest)
        }
        "bench" => {
            setup(&root)?;
            let mut a = vec!["run", "--release", "-p", "bodyhand-cli", "--", "bench"];
            a.extend(rest.iter().map(String::as_str));
            cargo(&root, &a)
        }
        "fuzz" => {
            setup(&root)?;
            fuzz::run(&root, &rest)
        }
        _ => {
            eprintln!("usage: cargo xtask <setup|demo|test|python-test|bench|fuzz|gen-ao29> [ARGS...]");
            if task == "help" {
                Ok(())
            } else {
                bail!("unknown task '{task}'")
            }
        }
    }
}

fn project_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask lives in the workspace").to_path_buf()
}

fn cargo(root: &Path, args: &[&str]) -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(cargo).args(args).current_dir(root).status().context("running cargo")?;
    if !status.success() {
        bail!("cargo {} failed ({status})", args.join(" "));
    }
    Ok(())
}

/// Installs libmujoco and its headers from the PyPI wheel when they are missing.
fn setup(root: &Path) -> Result<()> {
    let dest = root.join("third_party/mujoco");
    let stamp = dest.join("VERSION");
    if std::fs::read_to_string(&stamp).map(|s| s.trim() == MUJOCO_VERSION).unwrap_or(false) && dest.join("lib/libmujoco.so").exists() {
        return Ok(());
    }
    eprintln!("xtask: installing MuJoCo {MUJOCO_VERSION} from the PyPI wheel into {}", dest.display());
    let work = root.join("third_party/.download");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work)?;
    let python = find_python()?;
    // The wheel's shared library does not depend on the Python ABI, so any CPython tag works.
    let status = Command::new(&python)
        .args(["-m", "pip", "download", "--quiet", "--no-deps", "--only-binary=:all:"])
        .args(["--python-version", "3.11", "--implementation", "cp"])
        .args(["--platform", "manylinux_2_28_x86_64", "--platform", "manylinux_2_27_x86_64"])
        .arg(format!("mujoco=={MUJOCO_VERSION}"))
        .arg("-d")
        .arg(&work)
        .status()
        .context("running pip download")?;
    if !status.success() {
        bail!("pip download mujoco=={MUJOCO_VERSION} failed ({status})");
    }
    let wheel = std::fs::read_dir(&work)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().map(|x| x == "whl").unwrap_or(false))
        .context("pip produced no wheel")?;
    let unpack = work.join("unpacked");
    let script = "import sys, zipfile\nz = zipfile.ZipFile(sys.argv[1])\n\
        names = [n for n in z.namelist() if n.startswith('mujoco/include/') or n.startswith('mujoco/libmujoco.so')]\n\
        z.extractall(sys.argv[2], names)\n";
    let status = Command::new(&python).args(["-c", script]).arg(&wheel).arg(&unpack).status()?;
    if !status.success() {
        bail!("unpacking {} failed", wheel.display());
    }
    let _ = std::fs::remove_dir_all(&dest);
    std::fs::create_dir_all(dest.join("lib"))?;
    let soname = format!("libmujoco.so.{MUJOCO_VERSION}");
    std::fs::rename(unpack.join("mujoco").join(&soname), dest.join("lib").join(&soname)).context("the wheel has no libmujoco.so")?;
    std::fs::rename(unpack.join("mujoco/include"), dest.join("include"))?;
    std::os::unix::fs::symlink(&soname, dest.join("lib/libmujoco.so"))?;
    std::fs::write(&stamp, MUJOCO_VERSION)?;
    let _ = std::fs::remove_dir_all(&work);
    eprintln!("xtask: MuJoCo {MUJOCO_VERSION} ready");
    Ok(())
}

/// A virtual environment in target/python-venv with the package installed from
/// ./python (rebuilt every time), then pytest over python/tests with `extra` arguments.
fn python_test(root: &Path, extra: &[String]) -> Result<()> {
    let venv = root.join("target/python-venv");
    let py = venv.join("bin/python");
    if !py.exists() {
        run(Command::new(find_python()?).args(["-m", "venv"]).arg(&venv), "creating target/python-venv")?;
    }
    let cli = root.join("target/release/bodyhand");
    if !cli.exists() {
        // The tests compare with the command; `cargo xtask test` builds it as well.
        cargo(root, &["build", "--release", "-p", "bodyhand-cli"])?;
    }
    let started = std::time::Instant::now();
    run(Command::new(&py).args(["-m", "pip", "install", "--quiet", "./python[test]"]).current_dir(root), "pip install ./python[test]")?;
    eprintln!("xtask: pip install ./python took {:.1} s", started.elapsed().as_secs_f64());
    run(
        Command::new(&py).args(["-m", "pytest", "-q", "python/tests"]).args(extra).current_dir(root).env("BODYHAND_CLI", &cli),
        "pytest python/tests",
    )
}

fn run(cmd: &mut Command, what: &str) -> Result<()> {
    let status = cmd.status().with_context(|| what.to_string())?;
    if !status.success() {
        bail!("{what} failed ({status})");
    }
    Ok(())
}

fn find_python() -> Result<String> {
    for p in ["python3", "python"] {
        if Command::new(p).arg("--version").output().map(|o| o.status.success()).unwrap_or(false) {
            return Ok(p.into());
        }
    }
    bail!("MuJoCo setup needs python3 with pip (to fetch the mujoco=={MUJOCO_VERSION} wheel)")
}
