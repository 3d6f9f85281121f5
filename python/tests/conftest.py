"""Shared fixtures: the `feasible` binary of the same checkout, band states, models."""

import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

import feasible
from band import band_states  # noqa: F401  (re-exported to the tests)

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent


def cli_path() -> Path:
    return Path(os.environ.get("FEASIBLE_BIN", REPO / "target" / "release" / "feasible"))


@pytest.fixture(scope="session")
def cli():
    """Runs the CLI: cli(*args, input=None) -> stdout; fails the test on a non-zero exit."""
    path = cli_path()
    if not path.exists():
        pytest.fail(
            f"the feasible binary is missing at {path}: run `cargo build --release` at the "
            "repository root or set FEASIBLE_BIN"
        )

    def run(*args, input=None):
        p = subprocess.run(
            [str(path), *map(str, args)],
            input=input,
            capture_output=True,
            text=True,
        )
        assert p.returncode == 0, f"feasible {' '.join(map(str, args))}: {p.stderr}"
        return p.stdout

    return run


def to_csv(path: Path, names, states: np.ndarray) -> Path:
    """Writes states as CSV with `names` as header, every number round-trip exact."""
    lines = [",".join(names)] + [",".join(repr(float(v)) for v in row) for row in states]
    path.write_text("\n".join(lines) + "\n")
    return path


def parse_labels(text: str) -> np.ndarray:
    lines = text.strip().splitlines()
    assert lines[0] == "label"
    return np.array([int(v) for v in lines[1:]], dtype=np.int8)


@pytest.fixture(scope="session")
def regular():
    return feasible.Scenario.builtin("robot-regular")


@pytest.fixture(scope="session")
def irregular():
    return feasible.Scenario.builtin("robot-irregular")


@pytest.fixture(scope="session")
def regular_model_file(tmp_path_factory, cli):
    """The CLI's robot-regular model, training seed 1."""
    path = tmp_path_factory.mktemp("models") / "regular_cli.json"
    cli("train", "robot-regular", "--seed", 1, "--out", path)
    return path


@pytest.fixture(scope="session")
def regular_model(regular_model_file):
    return feasible.Model.load(regular_model_file)


@pytest.fixture(scope="session")
def acc_model_file(tmp_path_factory, cli):
    """The CLI's ACC model, training seed 1 (about 7 s)."""
    path = tmp_path_factory.mktemp("models") / "acc_cli.json"
    cli("train", "acc", "--seed", 1, "--out", path)
    return path


@pytest.fixture
def sigint_raises():
    """Python's own SIGINT handler for the test: a job started in the
    background by a shell inherits SIGINT ignored, and `interrupt_main` then
    does nothing."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)
