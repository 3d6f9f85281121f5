"""Labels and training on an executor (``executor=``): the labels and model
files of a local call, through a process pool (always) and a Dask
``LocalCluster`` of two worker processes (when dask is installed); an
executor that fails or hangs raises instead of hanging."""

import _thread
import concurrent.futures
import json
import runpy
import threading
from pathlib import Path

import numpy as np
import pytest

import feasible
from conftest import band_states, parse_labels, to_csv
from feasible import _cluster

EXAMPLE = Path(__file__).resolve().parents[2] / "python" / "examples" / "double_integrator.py"


@pytest.fixture(scope="module")
def pool():
    """Two worker processes (forked on Linux: after this process's own
    labelling has started its rayon pool, which a forked worker cannot use)."""
    with concurrent.futures.ProcessPoolExecutor(2) as ex:
        yield ex


class Recording:
    """An executor that records what it is given and forwards it."""

    def __init__(self, inner):
        self.inner = inner
        self.calls = []

    def submit(self, fn, *args):
        self.calls.append((fn, args))
        return self.inner.submit(fn, *args)


def cli_labels(tmp_path, cli, scenario, name, states, horizon, *extra):
    csv = to_csv(tmp_path / "states.csv", scenario.sample_names, states)
    return parse_labels(cli("label", name, "--horizon", horizon, "--input", csv, *extra))


def test_labels_through_a_process_pool_equal_the_cli(tmp_path, cli, irregular, pool):
    states = band_states("robot-irregular", 1200, seed=21)
    want = cli_labels(tmp_path, cli, irregular, "robot-irregular", states, 60)
    np.testing.assert_array_equal(irregular.label(states, 60), want)
    assert set(np.unique(want)) == {-1, 0, 1}
    for size in (None, 97, 1200):
        rec = Recording(pool)
        got = irregular.label(states, 60, executor=rec, task_size=size)
        assert got.dtype == np.int8
        np.testing.assert_array_equal(got, want)
        # Contiguous shards in order, each sent with the same task text.
        shards = [args[1] for _, args in rec.calls]
        default = _cluster.task_states(60)
        assert [len(s) for s in shards] == [b - a for a, b in _cluster.task_bounds(1200, size or default)]
        np.testing.assert_array_equal(np.concatenate(shards), states)
        assert len({args[0] for _, args in rec.calls}) == 1
        assert all(fn is _cluster.label_shard for fn, _ in rec.calls)


def test_labels_with_a_model_and_of_a_system_through_a_process_pool(
    tmp_path, cli, regular, regular_model, regular_model_file, pool
):
    states = band_states("robot-regular", 3000, seed=22)
    want = cli_labels(tmp_path, cli, regular, "robot-regular", states, 1,
                      "--constraint", regular_model_file)
    np.testing.assert_array_equal(regular.label(states, 1, model=regular_model, executor=pool), want)
    np.testing.assert_array_equal(
        regular.label(states, 1, model=str(regular_model_file), executor=pool, task_size=1000), want
    )
    # A feasible.System travels as its JSON text.
    di = runpy.run_path(str(EXAMPLE))["di"]
    rng = np.random.default_rng(5)
    lo, hi = np.array([0.0, -4.0, -2.5, -2.5]), np.array([10.0, 4.0, 2.5, 2.5])
    di_states = lo + (hi - lo) * rng.random((1500, 4))
    local = di.label(di_states, 30)
    assert set(np.unique(local)) == {-1, 0, 1}
    np.testing.assert_array_equal(di.label(di_states, 30, executor=pool, task_size=400), local)


def test_training_through_a_process_pool_writes_the_cli_file(tmp_path, regular, regular_model_file, pool):
    rec = Recording(pool)
    model = regular.train(seed=1, progress=False, executor=rec)
    model.save(tmp_path / "model.json")
    assert (tmp_path / "model.json").read_bytes() == Path(regular_model_file).read_bytes()
    # Only labelling went to the executor: every call is a shard of a
    # training task; the calls carry the surfaces learned so far.
    assert rec.calls and all(fn is _cluster.label_shard for fn, _ in rec.calls)
    tasks = [json.loads(args[0]) for _, args in rec.calls]
    assert all(t["training"] is not None and t["model"] is None for t in tasks)
    assert {len(t["training"]["surfaces"]) for t in tasks} >= {0, 1}
    assert {t["horizon"] for t in tasks} == {regular.horizon}


def test_dask_local_cluster(tmp_path, cli, irregular, regular, regular_model_file):
    distributed = pytest.importorskip(
        "dask.distributed",
        reason="dask.distributed is not installed (pip install 'dask[distributed]'): "
        "the test of a Dask LocalCluster is skipped",
    )
    states = band_states("robot-irregular", 2000, seed=23)
    want = cli_labels(tmp_path, cli, irregular, "robot-irregular", states, 60)
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        client.wait_for_workers(2)
        ex = client.get_executor()
        got = irregular.label(states, 60, executor=ex, threads=1, task_size=250)
        np.testing.assert_array_equal(got, want)
        # The eight tasks ran on both worker processes.
        done = client.run(lambda dask_worker: dask_worker.state.executed_count)
        assert len(done) == 2 and all(n > 0 for n in done.values()), done
        model = regular.train(seed=1, progress=False, executor=ex, threads=1)
    model.save(tmp_path / "model.json")
    assert (tmp_path / "model.json").read_bytes() == Path(regular_model_file).read_bytes()


class Failing:
    """An executor whose futures raise."""

    def submit(self, fn, *args):
        f = concurrent.futures.Future()
        f.set_exception(ConnectionError("worker lost"))
        return f


class Returning:
    """An executor whose futures return `value`."""

    def __init__(self, value):
        self.value = value

    def submit(self, fn, *args):
        f = concurrent.futures.Future()
        f.set_result(self.value)
        return f


class Never:
    """An executor whose futures never finish; it counts the cancelled ones."""

    def __init__(self):
        self.futures = []

    def submit(self, fn, *args):
        self.futures.append(concurrent.futures.Future())
        return self.futures[-1]


def test_a_failing_executor_raises(irregular, regular):
    states = band_states("robot-irregular", 100, seed=24)
    with pytest.raises(RuntimeError, match=r"labelling task 1 of 2 \(states 0 to 49\) failed on the "
                                           r"executor: ConnectionError: worker lost") as e:
        irregular.label(states, 60, executor=Failing(), task_size=50)
    assert isinstance(e.value.__cause__, ConnectionError)
    with pytest.raises(RuntimeError, match="failed on the executor: ConnectionError: worker lost") as e:
        regular.train(seed=1, progress=False, executor=Failing())
    assert isinstance(e.value.__cause__, ConnectionError)
    with pytest.raises(RuntimeError, match=r"returned ndarray of shape \(3,\) .*expected 100 int8 labels"):
        irregular.label(states, 60, executor=Returning(np.zeros(3, np.int8)))
    with pytest.raises(RuntimeError, match="returned NoneType"):
        regular.train(seed=1, progress=False, executor=Returning(None))


@pytest.mark.usefixtures("sigint_raises")
def test_ctrl_c_stops_waiting_on_the_executor(irregular, regular):
    states = band_states("robot-irregular", 100, seed=25)
    for call in (
        lambda ex: irregular.label(states, 60, executor=ex, task_size=10),
        lambda ex: regular.train(seed=1, progress=False, executor=ex),
    ):
        ex = Never()
        with pytest.raises(KeyboardInterrupt):
            threading.Timer(0.3, _thread.interrupt_main).start()
            call(ex)
        # What never started is cancelled.
        assert ex.futures and all(f.cancelled() for f in ex.futures)
    # The cancel request is cleared: the next call runs.
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        assert irregular.label(states, 60, executor=ex).shape == (100,)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"executor": object()}, TypeError, "executor must have a submit"),
        ({"executor": 42}, TypeError, "got int"),
        ({"task_size": 10}, ValueError, "task_size applies with an executor"),
        ({"executor": Failing(), "task_size": 0}, ValueError, r"task_size must be in 1..=10000000"),
        ({"executor": Failing(), "task_size": True}, ValueError, "task_size must be an integer, got a bool"),
        ({"executor": Failing(), "threads": 0}, ValueError, "threads must be in 1..=1024"),
    ],
)
def test_bad_executor_arguments(irregular, regular, kwargs, error, match):
    with pytest.raises(error, match=match):
        irregular.label(band_states("robot-irregular", 10, seed=1), 60, **kwargs)
    with pytest.raises(error, match=match):
        regular.train(progress=False, **kwargs)
    with pytest.raises(ValueError, match="horizon must be in 1..=1000000"):
        irregular.label(band_states("robot-irregular", 10, seed=1), 0, executor=Failing())


def test_states_are_checked_before_any_task(irregular):
    rec = Recording(Failing())
    bad = np.array([[-9.0, 0.0, 0.0, 1.0], [np.nan, 0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="state 1 column `dx` is NaN"):
        irregular.label(bad, 60, executor=rec)
    with pytest.raises(ValueError, match=r"states must be a \(n, 4\) array"):
        irregular.label(np.zeros((2, 3)), 60, executor=rec)
    assert rec.calls == []
    empty = irregular.label(np.zeros((0, 4)), 60, executor=rec)
    assert empty.shape == (0,) and empty.dtype == np.int8 and rec.calls == []


def test_a_worker_refuses_a_task_of_another_version(irregular):
    states = band_states("robot-irregular", 20, seed=26)
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        rec = Recording(ex)
        irregular.label(states, 60, executor=rec)
    task = json.loads(rec.calls[0][1][0])
    assert task["version"] == feasible.__version__
    np.testing.assert_array_equal(_cluster.label_shard(json.dumps(task), states), irregular.label(states, 60))
    with pytest.raises(ValueError, match="install the same version on every worker"):
        _cluster.label_shard(json.dumps({**task, "version": "0.0.0"}), states)
    with pytest.raises(ValueError, match="not a feasible task"):
        _cluster.label_shard("{}", states)
    with pytest.raises(ValueError, match="unknown field `colour`"):
        _cluster.label_shard(json.dumps({**task, "colour": 1}), states)


def test_unaligned_arrays_are_copied(irregular):
    """A shard that Dask sends may start anywhere in a buffer: labelled as any array."""
    states = band_states("robot-irregular", 50, seed=27)
    raw = np.frombuffer(b"\0" + states.tobytes(), dtype=np.uint8, offset=1)
    unaligned = raw.view(np.float64).reshape(50, 4)
    assert not unaligned.flags.aligned and unaligned.flags.c_contiguous
    np.testing.assert_array_equal(irregular.label(unaligned, 60), irregular.label(states, 60))
