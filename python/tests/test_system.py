"""Systems of one's own through ``feasible.System``: the same checks and labels as a file."""
import pathlib
import runpy

import numpy as np
import pytest

import feasible
from conftest import parse_labels, to_csv

ROOT = pathlib.Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "python" / "examples" / "double_integrator.py"


@pytest.fixture(scope="module")
def di():
    return runpy.run_path(str(EXAMPLE))["di"]


def band(n, seed):
    rng = np.random.default_rng(seed)
    lo = np.array([0.0, -4.0, -2.5, -2.5])
    hi = np.array([10.0, 4.0, 2.5, 2.5])
    return lo + (hi - lo) * rng.random((n, 4))


def test_example_is_short():
    code = [l for l in EXAMPLE.read_text().splitlines() if l.strip() and not l.startswith('"""')]
    assert len(code) <= 30, len(code)


def test_system_labels_equal_the_file(di):
    file = feasible.Scenario.from_file(ROOT / "scenarios" / "double_integrator.toml")
    states = band(3000, seed=5)
    got = di.label(states, horizon=30)
    np.testing.assert_array_equal(got, file.label(states, horizon=30))
    assert set(np.unique(got)) == {-1, 0, 1}
    assert di.system == "expr" and di.sample_names == ["px", "py", "vx", "vy"]


def test_acc_expr_labels_equal_cli(tmp_path, cli):
    path = ROOT / "scenarios" / "acc_expr.toml"
    sc = feasible.Scenario.from_file(path)
    rng = np.random.default_rng(8)
    states = np.column_stack([rng.uniform(0, 32, 2000), rng.uniform(0, 120, 2000)])
    csv = to_csv(tmp_path / "states.csv", sc.sample_names, states)
    want = parse_labels(cli("label", path, "--horizon", 80, "--input", csv))
    np.testing.assert_array_equal(sc.label(states, 80), want)
    np.testing.assert_array_equal(feasible.Scenario.builtin("acc").label(states, 80), want)
    assert len(set(want)) >= 2


class Printed:
    """Stands for a sympy expression: only its ``str`` is used."""

    def __init__(self, text):
        self.text = text

    def __str__(self):
        return self.text


def test_expressions_print_as_sympy_does(di):
    spec = dict(di.spec)
    spec.pop("system")
    spec["f"] = [Printed("vx"), Printed("vy"), 0, 0]
    spec["barriers"] = {"disk": dict(parameters=["cx", "cy", "r"], gains=[3, 3],
                                     b=Printed("(px - cx)**2 + (py - cy)**2 - r**2"))}
    other = feasible.System(**spec)
    states = band(500, seed=6)
    np.testing.assert_array_equal(other.label(states, 30), di.label(states, 30))


@pytest.mark.parametrize(
    "change, needles",
    [
        (dict(f=["vx", "vz", 0, 0]), ["f[1]", "vz", "column"]),
        (dict(f=["vx", "vy +", 0, 0]), ["f[1]", "column"]),
        (dict(f=["vx", "vy", 0]), ["`f`", "one expression per state"]),
        (dict(g=[[0, 0], [0, 0], [1, 0], [0]]), ["g[3]"]),
        (dict(bounds=([-1, -1], [1])), ["bounds"]),
        (dict(start=[0, 0, 0]), ["start"]),
        (dict(f=["vx", "vy", True, 0]), ["f[2]", "bool"]),
        (dict(training=dict(band=[[0, 10]] * 4, horizon=30, admissible=["vx +"])),
         ["training.admissible[0]", "column"]),
    ],
)
def test_bad_input_names_the_field(di, change, needles):
    spec = dict(di.spec)
    spec.pop("system")
    spec.update(change)
    with pytest.raises(ValueError) as err:
        feasible.System(**spec)
    for n in needles:
        assert n in str(err.value), str(err.value)


def test_learned_row_makes_the_run_arrive(di):
    plain = di.simulate()
    assert plain.outcome == "infeasible"
    model = di.train(seed=1, progress=False)
    run = di.simulate(model=model)
    assert run.outcome == "arrived" and run.min_clearance >= 0
    h = model.h(band(50, 1), scenario=di.scenario)
    assert h.shape == (50,) and np.isfinite(h).all()


def test_admissible_conditions_label_zero(di):
    """A state failing ``training.admissible`` is labelled 0; others as without it."""
    spec = dict(di.spec)
    spec.pop("system")
    spec["training"] = dict(spec["training"], admissible=[Printed("vx + 1")])
    with_condition = feasible.System(**spec)
    states = band(2000, seed=8)
    plain, got = di.label(states, 30), with_condition.label(states, 30)
    failing = states[:, 2] + 1 < 0
    assert failing.sum() > 200
    assert (got[failing] == 0).all()
    np.testing.assert_array_equal(got[~failing], plain[~failing])


def test_sample_draws_the_band(di):
    """``Scenario.sample``: seeded draws of the band as training draws them."""
    x = di.sample(500, seed=3)
    assert x.shape == (500, 4)
    np.testing.assert_array_equal(x, di.sample(500, seed=3))
    assert not np.array_equal(x, di.sample(500, seed=4))
    lo, hi = np.array([0, -4, -2.5, -2.5]), np.array([10, 4, 2.5, 2.5])
    assert ((x >= lo) & (x <= hi)).all()
    assert di.label(x, 30).shape == (500,)
    assert di.sample(10, region="generalization").shape == (10, 4)
    with pytest.raises(ValueError, match="region must be"):
        di.sample(10, region="bnad")
    with pytest.raises(ValueError, match="n: samples must be in"):
        di.sample(0)
