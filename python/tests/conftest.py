"""Fixtures: the repository (profiles, configs, bundled data), the `bodyhand` command
built from the same tree (to compare with), and a small training corpus it builds."""

import json
import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
ROBOT = REPO / "assets/robots/ao29/ao29.toml"
PAIRS = REPO / "assets/calibration/ao29_pairs.json"
REAL = REPO / "crates/motion/tests/fixtures/real"


def cli_path():
    path = pathlib.Path(os.environ.get("BODYHAND_CLI", REPO / "target/release/bodyhand"))
    if not path.is_file():
        pytest.fail(f"{path}: the bodyhand command is not built (cargo build --release --workspace)")
    return path


def run_cli(*args, check=True):
    env = dict(os.environ)
    lib = str(REPO / "third_party/mujoco/lib")
    env["LD_LIBRARY_PATH"] = lib + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    p = subprocess.run([str(cli_path()), *map(str, args)], cwd=REPO, env=env, capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"bodyhand {' '.join(map(str, args))} failed:\n{p.stderr}")
    return p


def cli_json(*args):
    return json.loads(run_cli(*args, "--json").stdout)


@pytest.fixture(autouse=True)
def in_repo(monkeypatch):
    # Relative paths in configs and profiles resolve against the working directory, as
    # they do for the command.
    monkeypatch.chdir(REPO)


@pytest.fixture(scope="session")
def corpus(tmp_path_factory):
    """A one-motion training corpus (`suite build`, manipulation regime, 12 s)."""
    out = tmp_path_factory.mktemp("corpus") / "suite"
    run_cli("suite", "build", "--out", out, "--per-regime", 1, "--seed", 7, "--regimes", "manipulation", "--seconds", 12, "--spare", 0)
    return out
