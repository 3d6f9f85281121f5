"""The bindings and the `feasible` binary of the same checkout agree on the same seeds."""

import numpy as np
import pytest

import feasible
from conftest import band_states, parse_labels, to_csv


@pytest.mark.parametrize(
    "name, horizon, n",
    [("robot-regular", 1, 3000), ("robot-regular", 5, 500), ("robot-irregular", 60, 300)],
)
def test_labels_equal_cli(tmp_path, cli, name, horizon, n):
    sc = feasible.Scenario.builtin(name)
    states = band_states(name, n, seed=11)
    csv = to_csv(tmp_path / "states.csv", sc.sample_names, states)
    want = parse_labels(cli("label", name, "--horizon", horizon, "--input", csv))
    got = sc.label(states, horizon=horizon)
    assert got.dtype == np.int8 and got.shape == (n,)
    np.testing.assert_array_equal(got, want)
    # Every label occurs, so the comparison means something.
    assert set(np.unique(got)) == {-1, 0, 1}


def test_labels_with_model_equal_cli(tmp_path, cli, regular, regular_model, regular_model_file):
    states = band_states("robot-regular", 3000, seed=12)
    csv = to_csv(tmp_path / "states.csv", regular.sample_names, states)
    want = parse_labels(
        cli("label", "robot-regular", "--horizon", 1, "--input", csv,
            "--constraint", regular_model_file)
    )
    np.testing.assert_array_equal(regular.label(states, 1, model=regular_model), want)
    # A path works as well as a Model.
    np.testing.assert_array_equal(regular.label(states, 1, model=str(regular_model_file)), want)


@pytest.mark.parametrize("name, horizon, n", [("acc", 80, 400), ("robot-irregular", 60, 300)])
def test_viability_labels_equal_cli(tmp_path, cli, name, horizon, n):
    sc = feasible.Scenario.builtin(name)
    states = sc.sample(n, "band", seed=13)
    csv = to_csv(tmp_path / "states.csv", sc.sample_names, states)
    want = parse_labels(cli("label", name, "--horizon", horizon, "--viability", "--input", csv))
    got = sc.viability(states, horizon=horizon)
    assert got.dtype == np.int8 and got.shape == (n,)
    np.testing.assert_array_equal(got, want)
    # The oracle admits every state the plain QP keeps feasible.
    plain = sc.label(states, horizon=horizon)
    assert np.all(got[plain == 1] == 1) and np.array_equal(got == 0, plain == 0)
    assert set(np.unique(got)) == {-1, 0, 1}


@pytest.mark.parametrize("name, n", [("acc", 400), ("overtaking", 100)])
def test_labels_of_other_systems_equal_cli(tmp_path, cli, name, n):
    sc = feasible.Scenario.builtin(name)
    rng = np.random.default_rng(3)
    if name == "acc":  # (v, z) in the training box
        states = np.column_stack([rng.uniform(0, 32, n), rng.uniform(0, 120, n)])
    else:  # (gap, y, theta, v, v_other)
        v = rng.uniform(20, 28, n)
        states = np.column_stack(
            [rng.uniform(-60, -10, n), rng.uniform(-1, 1, n), rng.uniform(-0.1, 0.1, n),
             v, v - rng.uniform(0, 8, n)]
        )
    csv = to_csv(tmp_path / "states.csv", sc.sample_names, states)
    want = parse_labels(cli("label", name, "--horizon", sc.horizon, "--input", csv))
    np.testing.assert_array_equal(sc.label(states, sc.horizon), want)
    assert len(set(want)) >= 2


@pytest.mark.parametrize("seed", [1, 4])
def test_trained_model_file_bytes_equal_cli(tmp_path, cli, regular, seed):
    cli_file = tmp_path / "cli.json"
    cli("train", "robot-regular", "--seed", seed, "--out", cli_file)
    model = regular.train(seed=seed, progress=False)
    py_file = tmp_path / "py.json"
    model.save(py_file)
    assert py_file.read_bytes() == cli_file.read_bytes()
    # Loading and saving again keeps the bytes.
    again = tmp_path / "again.json"
    feasible.Model.load(cli_file).save(again)
    assert again.read_bytes() == cli_file.read_bytes()


def test_trained_paper_features_equal_cli(tmp_path, cli, regular):
    cli_file = tmp_path / "cli.json"
    cli("train", "robot-regular", "--seed", 2, "--features", "paper", "--out", cli_file)
    model = regular.train(features="paper", seed=2, progress=False)
    assert model.features == ["dx", "dy", "theta", "v"]
    assert model.to_json() == cli_file.read_text()


@pytest.mark.parametrize(
    "name, args, kwargs",
    [
        ("robot-regular", [], {}),
        ("robot-regular", ["--seed", 2, "--destination", "40,10"], {"seed": 2, "destination": (40, 10)}),
        ("robot-regular", ["--relax-bounds"], {"relax_bounds": True}),
        ("robot-irregular", ["--detour-clearance", 10], {"detour_clearance": 10.0}),
        ("robot-regular", ["--controller", "paper"], {"controller": "paper"}),
        ("overtaking", [], {}),
        ("overtaking", ["--controller", "paper"], {"controller": "paper"}),
        ("acc", [], {}),
        ("acc", ["--controller", "paper"], {"controller": "paper"}),
    ],
)
def test_trajectory_csv_equals_cli(tmp_path, cli, name, args, kwargs):
    out = tmp_path / "out"
    cli("simulate", name, *args, "--out", out)
    run = feasible.Scenario.builtin(name).simulate(**kwargs)
    assert run.csv == (out / "trajectory.csv").read_text()
    assert run.summary in cli("simulate", name, *args, "--out", tmp_path / "again")


def test_trajectory_with_model_equals_cli(tmp_path, cli, regular, regular_model, regular_model_file):
    out = tmp_path / "out"
    stdout = cli("simulate", "robot-regular", "--constraint", regular_model_file,
                 "--destination", "40,35", "--out", out)
    run = regular.simulate(model=regular_model, destination=(40, 35))
    assert run.csv == (out / "trajectory.csv").read_text()
    assert run.summary == stdout.strip()
    assert run.outcome == "arrived" and run.infeasible_at is None


def test_evaluate_equals_cli(cli, regular, regular_model, regular_model_file):
    text = cli("evaluate", "robot-regular", "--constraint", regular_model_file,
               "--samples", 3000, "--seed", 5)
    e = regular.evaluate(regular_model, samples=3000, seed=5)
    assert set(e) == {"in_band_rate", "generalization_rate", "generalization_h_nonnegative",
                      "coverage", "kernel_coverage"}
    lines = text.strip().splitlines()
    assert len(lines) == 5
    # Horizon 1: the viability oracle's states are the plain-feasible ones.
    assert e["kernel_coverage"] == e["coverage"]
    for line, v in zip(lines, e.values()):
        # e.g. "coverage: 0.964449 (5263 of 5457)"
        assert f": {v['value']:.6f} ({v['count']} of {v['of']}" in line, (v, line)


def test_all_cases_write_the_files_of_cli(tmp_path, cli):
    sc = feasible.Scenario.builtin("robot-irregular")
    cli_out, py_out = tmp_path / "cli", tmp_path / "py"
    stdout = cli("simulate", "robot-irregular", "--all-destinations", "--out", cli_out)
    runs = sc.simulate(all_cases=True, out=py_out)
    assert isinstance(runs, dict) and len(runs) >= 2
    files = sorted(p.name for p in cli_out.iterdir())
    assert "outcomes.csv" in files and "trajectory.svg" in files
    assert sorted(p.name for p in py_out.iterdir()) == files
    for name in files:
        assert (py_out / name).read_bytes() == (cli_out / name).read_bytes(), name
    for case, run in runs.items():
        assert run.csv == (cli_out / f"trajectory_{case}.csv").read_text()
        assert f"{case}: {run.summary}" in stdout
    # In memory, without files, the same runs.
    again = sc.simulate(all_cases=True)
    assert {k: v.csv for k, v in again.items()} == {k: v.csv for k, v in runs.items()}


def test_montecarlo_equals_cli(tmp_path, cli, regular, regular_model_file):
    import json

    args = ["--episodes", 6, "--seed", 3, "--grid-samples", 300]
    cli_out, py_out = tmp_path / "cli", tmp_path / "py"
    stdout = cli("montecarlo", "robot-regular", *args, "--json",
                 "--constraint", regular_model_file, "--out", cli_out, "--export-episode", 2)
    got = regular.montecarlo(constraints=[regular_model_file], episodes=6, seed=3,
                             grid_samples=300, out=py_out, export_episodes=[2])
    assert got["controllers"] == json.loads(stdout)["controllers"]
    assert "6 episodes, seed 3" in got["table"]
    for name in ["episodes.csv", "montecarlo.svg", "episode_2.toml"]:
        assert (py_out / name).read_bytes() == (cli_out / name).read_bytes(), name
    with pytest.raises(ValueError, match="not available for system `acc`"):
        feasible.Scenario.builtin("acc").montecarlo(episodes=2)


def test_montecarlo_takes_models(regular, regular_model, regular_model_file):
    """A Model in memory runs the same controller as its file; only the name differs."""
    kw = dict(episodes=4, seed=5, grid_samples=200)
    by_file = regular.montecarlo(constraints=[regular_model_file], **kw)["controllers"]
    by_model = regular.montecarlo(constraints=[regular_model], **kw)["controllers"]
    assert len(by_file) == len(by_model) >= 3
    for a, b in zip(by_file, by_model):
        named = {k: v for k, v in a.items() if k != "name"}
        assert named == {k: v for k, v in b.items() if k != "name"}
    learned = [c["name"] for c in by_model if c["name"].startswith("learned")]
    assert learned and "Model of robot-regular" in learned[0], learned
    with pytest.raises(TypeError, match="constraints must be Models or model file paths"):
        regular.montecarlo(constraints=[3], **kw)
    with pytest.raises(ValueError, match="group 0 has no model"):
        regular.montecarlo(constraints=[[]], **kw)
