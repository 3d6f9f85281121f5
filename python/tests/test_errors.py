"""Bad input raises a Python exception naming what is wrong; nothing crashes."""

import _thread
import threading
import time

import numpy as np
import pytest

import feasible
from conftest import band_states


def test_unknown_scenario_name_suggests_the_closest(regular):
    with pytest.raises(ValueError, match="unknown scenario 'robot-regulr'.*did you mean `robot-regular`"):
        feasible.Scenario.builtin("robot-regulr")


def test_missing_scenario_file():
    with pytest.raises(FileNotFoundError, match="nowhere.toml"):
        feasible.Scenario.from_file("/nowhere.toml")


def test_scenario_field_errors_name_the_field(tmp_path):
    text = feasible.Scenario.builtin("robot-regular").name  # the builtin loads
    assert text == "robot-regular"
    from pathlib import Path

    toml = (Path(__file__).resolve().parents[2] / "scenarios" / "robot-regular.toml").read_text()
    bad = toml.replace("dt = 0.1", "dt = -0.1", 1)
    assert bad != toml
    with pytest.raises(ValueError, match=r"mine.toml: field `dt` = -0.1"):
        feasible.Scenario.from_toml(bad, name="mine.toml")
    (tmp_path / "mine.toml").write_text(bad)
    with pytest.raises(ValueError, match="field `dt`"):
        feasible.Scenario.from_file(tmp_path / "mine.toml")
    with pytest.raises(ValueError, match="unknown field `colour`"):
        feasible.Scenario.from_toml(toml + "\ncolour = 1\n")
    # The same text from a file of its own is accepted.
    (tmp_path / "ok.toml").write_text(toml)
    assert feasible.Scenario.from_file(tmp_path / "ok.toml").system == "unicycle"


@pytest.mark.parametrize(
    "states, match",
    [
        (np.zeros((3, 3)), r"states must be a \(n, 4\) array \(columns dx, dy, theta, v\); got shape \[3, 3\]"),
        (np.zeros(4), r"got shape \[4\]"),
        (np.zeros((2, 2, 4)), r"got shape \[2, 2, 4\]"),
        (np.array([[-9.0, 0.0, np.nan, 1.0]]), "state 0 column `theta` is NaN"),
        (np.array([[-9.0, 0.0, 0.0, 1.0], [np.inf, 0.0, 0.0, 1.0]]), "state 1 column `dx` is inf"),
        ([["a", "b", "c", "d"]], "states: expected an array of numbers"),
    ],
)
def test_bad_states(regular, states, match):
    with pytest.raises(ValueError, match=match):
        regular.label(states, 1)
    with pytest.raises(ValueError, match=match):
        regular.viability(states, 1)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"horizon": 0}, "horizon must be in 1..=1000000, got 0"),
        ({"horizon": -3}, "horizon must be a non-negative integer"),
        ({"horizon": 2.5}, "horizon must be a non-negative integer"),
        ({"threads": 0}, "threads must be in 1..=1024, got 0"),
        ({"threads": True}, "threads must be an integer, got a bool"),
    ],
)
def test_bad_label_arguments(regular, kwargs, match):
    with pytest.raises(ValueError, match=match):
        regular.label(np.zeros((1, 4)) + [-9, 0, 0, 1], **kwargs)
    # The viability oracle checks its arguments alike.
    with pytest.raises(ValueError, match=match):
        regular.viability(np.zeros((1, 4)) + [-9, 0, 0, 1], **kwargs)


def test_state_at_a_disk_centre_is_a_value_error(regular):
    with pytest.raises(ValueError, match="disk row undefined"):
        regular.label(np.array([[0.0, 0.0, 0.0, 1.0]]), 1)


def test_bad_train_arguments(regular, irregular):
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        regular.train(seed=-1)
    with pytest.raises(ValueError, match="unknown features `round`"):
        regular.train(features="round", progress=False)
    with pytest.raises(ValueError, match="features `polar` need a single-disk type"):
        irregular.train(features="polar", progress=False)
    with pytest.raises(ValueError, match="applies to robot and overtaking scenarios"):
        feasible.Scenario.builtin("acc").train(features="polar", progress=False)
    with pytest.raises(TypeError, match="progress must be a bool or a callable"):
        regular.train(progress="yes")


def test_model_of_another_system_is_refused(tmp_path, cli, regular, regular_model):
    acc = feasible.Scenario.builtin("acc")
    with pytest.raises(ValueError, match="the model is a robot model; scenario `acc` needs an ACC model"):
        acc.label(np.array([[10.0, 50.0]]), 1, model=regular_model)
    with pytest.raises(ValueError, match="needs an ACC model"):
        acc.simulate(model=regular_model)
    with pytest.raises(ValueError, match="needs an ACC model"):
        acc.evaluate(regular_model, samples=10)
    with pytest.raises(ValueError, match="the model is a robot model; scenario `acc` is a acc scenario"):
        regular_model.h(np.array([[10.0, 50.0]]), scenario=acc)
    # A robot model of another type: the pair has other disks.
    with pytest.raises(ValueError, match="matches no type of scenario `robot-irregular`"):
        feasible.Scenario.builtin("robot-irregular").label(
            band_states("robot-irregular", 5, 1), 1, model=regular_model)
    with pytest.raises(ValueError, match="matches no type"):
        regular_model.row(np.array([-9.0, 0.0, 0.0, 1.0]), feasible.Scenario.builtin("robot-irregular"))


def test_bad_model_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.json"):
        feasible.Model.load(tmp_path / "missing.json")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(ValueError, match="junk.json"):
        feasible.Model.load(tmp_path / "junk.json")
    (tmp_path / "other.json").write_text('{"features": ["a", "b"]}')
    with pytest.raises(ValueError, match="field `features`.*no system's model"):
        feasible.Model.load(tmp_path / "other.json")


def test_bad_model_h_input(regular_model):
    with pytest.raises(ValueError, match=r"z must be a \(n, 4\) array \(columns k_over_d, cos_phi, sin_phi, v\)"):
        regular_model.h(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="z: row 1 column `cos_phi` is NaN: expected a finite number"):
        regular_model.h(np.array([[1.0, 0, 0, 1], [1.0, np.nan, 0, 1]]))


def test_simulate_arguments(regular):
    with pytest.raises(ValueError, match="destination must be two finite numbers"):
        regular.simulate(destination=(np.nan, 1.0))
    with pytest.raises(ValueError, match="apply to robot scenarios"):
        feasible.Scenario.builtin("acc").simulate(destination=(1, 2))
    with pytest.raises(ValueError, match="detour_clearance"):
        regular.simulate(detour_clearance=-1.0)
    with pytest.raises(ValueError, match='controller must be "default" or "paper", got "fast"'):
        regular.simulate(controller="fast")
    # The paper's loop and ours part on the paper's map (Fig. 4a: the plain QP
    # goes infeasible only in the paper's loop).
    assert regular.simulate(controller="paper").outcome == "infeasible"
    assert regular.simulate().outcome == "arrived"


@pytest.mark.parametrize(
    "args, error, match",
    [
        ((np.eye(2), [0.0], [[1.0]], [2.0]), ValueError, "P must be an \\(n, n\\) = \\(1, 1\\)"),
        ((np.eye(2), [0.0, 0.0], [[1.0, 1.0, 1.0]], [2.0]), ValueError, "A must be an \\(m, n\\) = \\(1, 2\\)"),
        ((np.eye(2), [0.0, 0.0], [[1.0, 1.0]], [[2.0]]), ValueError, "b must be a 1-D array"),
        ((np.eye(2), [], np.zeros((0, 0)), []), ValueError, "q must be a 1-D array of n >= 1"),
        ((np.eye(2), [0.0, np.nan], [[1.0, 1.0]], [2.0]), ValueError, "non-finite entry in `q` at \\(row-major\\) index 1"),
        ((-np.eye(2), [0.0, 0.0], [[1.0, 1.0]], [2.0]), ValueError, "`P` is not positive definite"),
        (([[2.0, 1.0], [0.0, 2.0]], [0.0, 0.0], [[1.0, 1.0]], [2.0]), ValueError, "P must be symmetric"),
    ],
)
def test_qp_errors(args, error, match):
    with pytest.raises(error, match=match):
        feasible.qp_solve(*args)


@pytest.mark.usefixtures("sigint_raises")
def test_ctrl_c_stops_a_long_label(irregular):
    # About 10 s of labelling at horizon 60 on 2 threads (2.5 s per 400,000
    # states measured); Ctrl-C after 0.3 s must stop it well before.
    states = band_states("robot-irregular", 1_600_000, seed=5)
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        threading.Timer(0.3, _thread.interrupt_main).start()
        irregular.label(states, 60, threads=2)
    assert time.monotonic() - t0 < 2.0
    # The cancel request is cleared: the next call runs to the end.
    assert irregular.label(states[:50], 60).shape == (50,)


@pytest.mark.usefixtures("sigint_raises")
def test_ctrl_c_stops_training(irregular):
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        threading.Timer(0.3, _thread.interrupt_main).start()
        irregular.train(seed=1, progress=False)
    assert time.monotonic() - t0 < 3.0


def test_an_exception_in_the_progress_callback_stops_training(irregular):
    calls = []

    def progress(phase, done, total):
        calls.append((phase, done, total))
        raise RuntimeError("stop here")

    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="stop here"):
        irregular.train(seed=1, progress=progress)
    assert time.monotonic() - t0 < 3.0
    assert calls == [("iteration 1 labelling", 0, calls[0][2])]


def test_label_releases_the_gil(irregular):
    """While a label call runs on another Python thread, this one keeps running."""
    states = band_states("robot-irregular", 20_000, seed=9)
    done = threading.Event()
    worker = threading.Thread(target=lambda: (irregular.label(states, 60), done.set()))
    ticks = 0
    worker.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    worker.join()
    assert ticks > 50, ticks


@pytest.mark.parametrize(
    "states, dtype",
    [
        (np.array([[True, False]]), "bool"),
        (np.array([[1 + 2j, 3]]), "complex128"),
        (np.array([[1, "x"]], dtype=object), "object"),
    ],
)
def test_non_real_arrays_are_refused(states, dtype):
    sc = feasible.Scenario.builtin("acc")
    with pytest.raises(ValueError, match=f"states: expected an array of real numbers, got dtype {dtype}"):
        sc.label(states, 1)
