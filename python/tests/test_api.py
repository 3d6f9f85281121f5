"""The Python API: arrays in and out, numbers that check against independent formulas."""

import re
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import feasible
from conftest import band_states, to_csv


def test_builtins_and_properties(regular, irregular):
    assert feasible.BUILTIN == ("robot-regular", "robot-irregular", "overtaking", "acc")
    for name in feasible.BUILTIN:
        sc = feasible.Scenario.builtin(name)
        assert sc.name == name
        assert sc.horizon >= 1
    assert regular.system == "unicycle" and regular.sample_names == ["dx", "dy", "theta", "v"]
    assert feasible.Scenario.builtin("overtaking").sample_names == ["gap", "y", "theta", "v", "v_other"]
    assert feasible.Scenario.builtin("acc").system == "acc"
    assert irregular.horizon == 60
    assert "robot-regular" in repr(regular)


def test_docstrings_and_signatures():
    for f in [feasible.Scenario.label, feasible.Scenario.train, feasible.Scenario.simulate,
              feasible.Model.h, feasible.Model.row, feasible.qp_solve]:
        assert f.__doc__ and len(f.__doc__) > 80, f
        assert f.__text_signature__, f
    assert feasible.Scenario.label.__text_signature__ == (
        "($self, states, horizon=None, model=None, threads=None, executor=None, task_size=None)"
    )
    assert "seed=1, progress=True" in feasible.Scenario.train.__text_signature__


def test_label_reads_float64_arrays_in_place(regular):
    states = band_states("robot-regular", 200_000, seed=1)
    tracemalloc.start()
    try:
        labels = regular.label(states, 1)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        labels_f = regular.label(np.asfortranarray(states), 1)
        _, peak_f = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < states.nbytes / 10, peak  # no copy of a C-contiguous float64 array
    assert peak_f >= states.nbytes, peak_f  # a Fortran-order array is converted once
    np.testing.assert_array_equal(labels, labels_f)
    # The labels are handed over without a copy: numpy wraps the Rust buffer.
    assert labels.base is not None and labels.flags.c_contiguous


def test_label_accepts_any_array_like(regular):
    states = band_states("robot-regular", 500, seed=2)
    want = regular.label(states, 1)
    np.testing.assert_array_equal(regular.label(states.tolist(), 1), want)
    np.testing.assert_array_equal(regular.label(states.astype(np.float32), 1),
                                  regular.label(states.astype(np.float32).astype(np.float64), 1))
    wide = np.zeros((500, 8))
    wide[:, ::2] = states
    np.testing.assert_array_equal(regular.label(wide[:, ::2], 1), want)  # a strided view
    assert regular.label(np.empty((0, 4)), 1).shape == (0,)
    # The default horizon is the scenario's (1 for robot-regular).
    np.testing.assert_array_equal(regular.label(states), want)


def test_results_do_not_depend_on_the_thread_count(regular, irregular):
    states = band_states("robot-irregular", 1500, seed=3)
    one = irregular.label(states, 60, threads=1)
    np.testing.assert_array_equal(irregular.label(states, 60, threads=2), one)
    np.testing.assert_array_equal(irregular.label(states, 60, threads=3), one)
    np.testing.assert_array_equal(irregular.label(states, 60), one)
    a = regular.train(seed=3, threads=1, progress=False)
    b = regular.train(seed=3, threads=2, progress=False)
    assert a.to_json() == b.to_json()
    assert regular.evaluate(a, samples=2000, threads=1) == regular.evaluate(a, samples=2000, threads=2)


def test_model_properties(regular_model, regular_model_file):
    m = regular_model
    assert m.kind == "robot" and m.scenario == "robot-regular" and m.seed == 1 and m.horizon == 1
    assert m.features == ["k_over_d", "cos_phi", "sin_phi", "v"]
    table = m.table
    assert [r["iteration"] for r in table] == list(range(1, len(table) + 1))
    assert list(table[0]) == ["iteration", "infeasibility_rate", "admissible", "sampled",
                              "infeasible", "accuracy", "train", "accuracy_samples",
                              "support_vectors"]
    assert 0.05 < table[0]["infeasibility_rate"] < 0.09  # Table I, iteration 1: 0.0665
    assert m.evaluation["in_band_rate"]["of"] > 0
    assert m.to_json() == regular_model_file.read_text()
    (Q, q, c), = m.quadratic
    assert Q.shape == (4, 4) and q.shape == (4,) and isinstance(c, float)
    assert "Model(kind=\"robot\"" in repr(m)


def test_h_is_the_quadratic_form(regular_model):
    rng = np.random.default_rng(4)
    z = rng.normal(size=(100, 4))
    (Q, q, c), = regular_model.quadratic
    want = np.einsum("ni,ij,nj->n", z, Q, z) + z @ q + c
    np.testing.assert_allclose(regular_model.h(z), want, rtol=1e-12, atol=1e-12)
    assert regular_model.h(z, per_surface=True).shape == (100, 1)
    assert regular_model.h(z[0]) == pytest.approx(want[0], rel=1e-12)


def polar(states):
    """The polar features (10/d, cos phi, sin phi, v) of (dx, dy, theta, v)."""
    dx, dy, th, v = states.T
    d = np.hypot(dx, dy)
    phi = th - np.arctan2(-dy, -dx)
    return np.column_stack([10.0 / d, np.cos(phi), np.sin(phi), v])


def test_h_at_states_and_admissibility(regular, regular_model):
    states = band_states("robot-regular", 4000, seed=5)
    h = regular_model.h(states, scenario=regular)
    np.testing.assert_allclose(h, regular_model.h(polar(states)), rtol=1e-12, atol=1e-12)
    plain = regular.label(states, 1)
    learned = regular.label(states, 1, model=regular_model)
    # With the model, H < 0 is not admissible; where H >= 0 the learned row only removes controls.
    assert np.all(learned[(h < 0)] == 0)
    inside = (h >= 0) & (plain != 0)
    assert np.all(learned[inside] != 0)
    assert np.all(learned[inside & (plain == -1)] == -1)
    assert (learned[inside] == -1).mean() < 0.01 < (plain[plain != 0] == -1).mean()


def test_row_is_the_derivative_of_h_along_the_dynamics(regular, regular_model):
    """a · u + c = dH/dt + pH H, with dH/dt by central differences along f + g u."""
    rng = np.random.default_rng(6)
    states = band_states("robot-regular", 50, seed=6)
    a, c = regular_model.row(states, regular)
    assert a.shape == (50, 1, 2) and c.shape == (50, 1)
    a1, c1 = regular_model.row(states[0], regular)
    np.testing.assert_array_equal(a1, a[0])
    np.testing.assert_array_equal(c1, c[0])
    eps = 1e-6
    for s, ai, ci in zip(states, a[:, 0], c[:, 0]):
        u = rng.uniform(-1, 1, 2)
        sdot = np.array([s[3] * np.cos(s[2]), s[3] * np.sin(s[2]), u[0], u[1]])
        hp, hm, h0 = regular_model.h(np.array([s + eps * sdot, s - eps * sdot, s]), scenario=regular)
        want = (hp - hm) / (2 * eps) + 1.0 * h0  # p_h = 1 (scenarios/robot-regular.toml)
        assert ai @ u + ci == pytest.approx(want, rel=1e-6, abs=1e-6)


def test_trajectory_columns(regular):
    run = regular.simulate(controller="paper")
    n = len(run)
    assert run.t.shape == (n,) and run.states.shape == (n, 4) and run.controls.shape == (n, 2)
    assert run.state_names == ["x", "y", "theta", "v"] and run.control_names == ["u1", "u2"]
    np.testing.assert_allclose(run.t, 0.1 * np.arange(n), atol=1e-9)
    assert run.outcome == "infeasible" and run.infeasible_at == pytest.approx(run.t[-1])
    assert run.status.dtype.kind == "U" and run.status[-1] == "infeasible"
    assert set(run.status[:-1]) == {"ok"}
    assert np.isnan(run.controls[-1]).all() and not np.isnan(run.controls[:-1]).any()
    assert "disk[0]" in run.blocking
    assert run.facts["outcome"] == "infeasible" and run.facts["qp_steps"] == n
    assert run.min_clearance == pytest.approx(run.facts["min_clearance"])
    header = run.csv.splitlines()[0]
    assert header.startswith("t,x,y,theta,v,u1,u2,status,active")
    assert len(run.csv.splitlines()) == n + 1


def test_acc_model_round_trip(tmp_path, cli, acc_model_file):
    """Another system: the ACC model trains to the CLI's bytes, loads, labels and rows."""
    acc = feasible.Scenario.builtin("acc")
    cli_file = acc_model_file
    model = feasible.Model.load(cli_file)
    assert model.kind == "acc" and model.features == ["closing_speed_over_10", "headway_margin_over_10"]
    trained = acc.train(seed=1, progress=False)
    assert trained.to_json() == cli_file.read_text()
    rng = np.random.default_rng(7)
    states = np.column_stack([rng.uniform(0, 32, 200), rng.uniform(0, 120, 200)])
    csv = to_csv(tmp_path / "s.csv", acc.sample_names, states)
    from conftest import parse_labels
    want = parse_labels(cli("label", "acc", "--horizon", 80, "--input", csv, "--constraint", cli_file))
    np.testing.assert_array_equal(acc.label(states, 80, model=model), want)
    # The learned row against finite differences of H along f + g u (scenarios/acc.toml).
    m, (f0, f1, f2), v0 = 1650.0, (0.1, 5.0, 0.25), 14.0
    a, c = model.row(states[:20], acc)
    assert a.shape == (20, len(model.quadratic), 1)
    eps = 1e-5
    for s, ai, ci in zip(states[:20], a, c):
        u = rng.uniform(-4000, 4000)
        sdot = np.array([(u - (f0 + f1 * s[0] + f2 * s[0] ** 2)) / m, v0 - s[0]])
        hs = model.h(np.array([s + eps * sdot, s - eps * sdot, s]), scenario=acc, per_surface=True)
        want = (hs[0] - hs[1]) / (2 * eps) + hs[2]
        np.testing.assert_allclose(ai[:, 0] * u + ci, want, rtol=1e-5, atol=1e-6)


def test_qp_solve_kkt():
    rng = np.random.default_rng(8)
    for _ in range(200):
        n, m = rng.integers(1, 6), rng.integers(0, 8)
        L = rng.normal(size=(n, n))
        P = L @ L.T + 0.1 * np.eye(n)
        q, A, b = rng.normal(size=n), rng.normal(size=(m, n)), rng.normal(size=m)
        r = feasible.qp_solve(P, q, A, b)
        if r.status == "solved":
            assert r.feasible and r.certificate is None
            x, lam = r.x, r.multipliers
            np.testing.assert_allclose(P @ x + q, A.T @ lam, atol=1e-8)
            assert np.all(lam >= 0) and np.all(A @ x - b >= -1e-8)
            np.testing.assert_allclose(lam * (A @ x - b), 0, atol=1e-8)
            assert r.objective == pytest.approx(0.5 * x @ P @ x + q @ x, abs=1e-9)
            assert set(r.active_set) >= set(np.flatnonzero(lam > 1e-9))
        else:
            y = r.certificate
            assert r.x is None and np.all(y >= 0)
            np.testing.assert_allclose(A.T @ y, 0, atol=1e-8)
            assert b @ y > 0


def test_qp_solve_diagonal_and_infeasible():
    r = feasible.qp_solve([2.0, 2.0], [0.0, 0.0], [[1.0, 1.0]], [2.0])
    np.testing.assert_allclose(r.x, [1.0, 1.0])
    assert r.objective == pytest.approx(2.0) and r.active_set == [0]
    r = feasible.qp_solve(np.diag([2.0, 2.0]), [0.0, 0.0], [[1.0, 1.0], [-1.0, -1.0]], [2.0, -1.0])
    assert r.status == "infeasible" and not r.feasible and r.objective == np.inf
    np.testing.assert_allclose(r.certificate / r.certificate.max(), [1.0, 1.0])
    # No rows: the unconstrained minimiser.
    r = feasible.qp_solve(np.eye(3), [1.0, -2.0, 0.5], np.zeros((0, 3)), [])
    np.testing.assert_allclose(r.x, [-1.0, 2.0, -0.5])


def test_car_model_rows_and_labels(tmp_path, cli, acc_model_file):
    """The overtaking branch, with a hand-made car model (training it takes a minute):
    it loads, labels as the CLI does, and its rows are dH/dt + pH H along the dynamics."""
    import json

    # A valid model file of another system gives the layout; the numbers are ours.
    car = feasible.Scenario.builtin("overtaking")
    base = json.loads(feasible.Model.load(acc_model_file).to_json())
    names = ["x - xo", "y - yo", "vx - vxo", "vy - vyo", "theta"]
    # H(z) = 1 - (gap / 30)^2 - (y - yo)^2 - 0.1 (vx - vxo) + 0.5 theta: both signs in the band.
    Q = np.diag([-1 / 900, -1.0, 0.0, 0.0, 0.0])
    q = np.array([0.0, 0.0, -0.1, 0.0, 0.5])
    surface = dict(base["surfaces"][0], support_vectors=[[0.0] * 5], dual_coef=[1.0],
                   quadratic={"Q": Q.tolist(), "q": q.tolist(), "c": 1.0})
    model_json = dict(base, scenario="overtaking", features=names, horizon=30,
                      surfaces=[surface], type={"name": "other car", "safe_distance": 10.0})
    path = tmp_path / "car.json"
    path.write_text(json.dumps(model_json))
    model = feasible.Model.load(path)
    assert model.kind == "car" and model.features == names
    rng = np.random.default_rng(10)
    n = 60
    v = rng.uniform(20, 28, n)
    states = np.column_stack([rng.uniform(-40, -12, n), rng.uniform(-0.5, 4.5, n),
                              rng.uniform(-0.1, 0.1, n), v, v - rng.uniform(0, 8, n)])
    csv = to_csv(tmp_path / "s.csv", car.sample_names, states)
    from conftest import parse_labels
    want = parse_labels(cli("label", "overtaking", "--horizon", 5, "--input", csv, "--constraint", path))
    got = car.label(states, 5, model=model)
    np.testing.assert_array_equal(got, want)
    assert {0, 1} <= set(got.tolist())  # H < 0 and H >= 0 both occur
    a, c = model.row(states, car)
    assert a.shape == (n, 1, 2) and c.shape == (n, 1)
    # The row's gain is the scenario's [gains] p_h.
    shipped = Path(__file__).resolve().parents[2] / "scenarios" / "overtaking.toml"
    p_h = float(re.search(r"^p_h = ([0-9.eE+-]+)", shipped.read_text(), re.M).group(1))
    eps = 1e-6
    for s, ai, ci in zip(states, a[:, 0], c[:, 0]):
        u = rng.uniform(-0.2, 0.2), rng.uniform(-3, 3)
        gap, y, th, vv, vo = s
        # The sample moves with the ego car; the other car keeps its velocity.
        sdot = np.array([vv * np.cos(th) - vo, vv * np.sin(th), u[0], u[1], 0.0])
        hp, hm, h0 = model.h(np.array([s + eps * sdot, s - eps * sdot, s]), scenario=car)
        want_row = (hp - hm) / (2 * eps) + p_h * h0
        assert ai @ np.array(u) + ci == pytest.approx(want_row, rel=1e-5, abs=1e-6)



def test_training_progress(regular, capsys):
    regular.train(seed=1)
    err = capsys.readouterr().err
    # Six iterations at most plus the final evaluation: seven stages; the stop
    # rule fires after iteration 3 with seed 1, and the final one is the 7th.
    assert "[1/7] iteration 1 labelling" in err and "[3/7] iteration 3 labelling" in err
    assert "[7/7] final evaluation (after 3 of at most 6 iterations)" in err
    for quiet in [False, None]:
        regular.train(seed=1, progress=quiet)
        assert capsys.readouterr().err == ""
    calls = []
    regular.train(seed=1, progress=lambda phase, done, total: calls.append((phase, done, total)))
    assert calls[0] == ("iteration 1 labelling", 0, 7)
    assert calls[-1] == ("final evaluation (after 3 of at most 6 iterations)", 6, 7)
