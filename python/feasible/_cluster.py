"""Labels on an executor: ``Scenario.label(..., executor=)`` and ``Scenario.train(..., executor=)``.

An executor is anything with ``submit(fn, *args)`` returning futures with
``result()``: a ``concurrent.futures.ProcessPoolExecutor``, Dask's
``client.get_executor()``, Ray's or another engine's. A labelling call is
split into contiguous tasks; each task is one text (the scenario's own text,
the model file or the surfaces learned so far, the horizon) and its shard of
states, labelled on a worker by :func:`label_shard` with the code a local
call runs, and the shards' labels are merged in order. Labels are pure
functions of the state, so the result is the one of a local call, whatever
the task size and the number of workers.

The worker processes import this module: they need ``feasible`` installed,
of the same version (a task made by another version is refused).
"""

from __future__ import annotations

import concurrent.futures
import inspect
import math
from typing import Any, List, Optional, Tuple

import numpy as np

from . import _feasible

__all__ = ["check_executor", "label", "label_shard", "task_bounds", "task_states"]

#: QP steps of one task by default (states times horizon, the most steps a
#: label takes). A task costs about 7 ms of its own on a Dask LocalCluster
#: (6 ms of CPU in the client's process, with the scheduler: submitting,
#: sending the task text and the shard, collecting; measured with 1,000
#: tasks of 20 states), and a robot label about 0.45 µs per QP step on one
#: core: 2**19 steps (8,739 states at horizon 60, about 0.24 s) keep that
#: cost near 3 %, and 200,000 states make 23 tasks, about a dozen per worker
#: of two, so that the last one to finish holds up the merge little.
TASK_STEPS = 2**19
#: How often a wait on a future looks for Ctrl-C (seconds).
POLL_SECONDS = 0.1


def task_states(horizon: int) -> int:
    """The default number of states per task at ``horizon``:
    ``TASK_STEPS / horizon``, rounded up."""
    return max(1, math.ceil(TASK_STEPS / max(1, horizon)))


def task_bounds(n: int, size: int) -> List[Tuple[int, int]]:
    """The contiguous ``[start, end)`` shards of ``n`` states, ``size`` each,
    the last one shorter."""
    return [(a, min(a + size, n)) for a in range(0, n, size)]


def check_executor(executor: Any) -> None:
    """``TypeError`` unless ``executor`` has a ``submit`` method."""
    if not callable(getattr(executor, "submit", None)):
        raise TypeError(
            "executor must have a submit(fn, *args) method returning futures with result() "
            "(a concurrent.futures executor, Dask's client.get_executor(), ...); "
            f"got {type(executor).__name__}"
        )


def label_shard(task: str, states: np.ndarray) -> np.ndarray:
    """Labels one shard of states on a worker: ``task`` is the text the
    calling process made (scenario, model or surfaces, horizon), ``states``
    its ``(m, k)`` shard. Returns ``m`` labels (``int8``)."""
    return _feasible._label_task(task, states)


def _takes_timeout(future: Any) -> bool:
    try:
        return "timeout" in inspect.signature(future.result).parameters
    except (TypeError, ValueError):
        return False


def _result(future: Any, index: int, count: int, start: int, end: int) -> np.ndarray:
    """The labels of one task, waited for with a look for Ctrl-C every
    :data:`POLL_SECONDS`; a failed task raises ``RuntimeError`` naming it."""
    timeout = POLL_SECONDS if _takes_timeout(future) else None
    while True:
        if _feasible._cancel_requested():
            raise KeyboardInterrupt("cancelled")
        try:
            out = future.result(timeout=timeout) if timeout else future.result()
            break
        except (concurrent.futures.TimeoutError, TimeoutError):
            continue
        except Exception as e:
            raise RuntimeError(
                f"labelling task {index + 1} of {count} (states {start} to {end - 1}) "
                f"failed on the executor: {type(e).__name__}: {e}"
            ) from e
    labels = np.asarray(out)
    if labels.shape != (end - start,) or labels.dtype != np.int8:
        raise RuntimeError(
            f"labelling task {index + 1} of {count} (states {start} to {end - 1}) returned "
            f"{type(out).__name__} of shape {getattr(labels, 'shape', '?')} and dtype "
            f"{getattr(labels, 'dtype', '?')}: expected {end - start} int8 labels"
        )
    return labels


def label(
    executor: Any, task: str, states: np.ndarray, horizon: int, task_size: Optional[int] = None
) -> np.ndarray:
    """Labels ``states`` at ``horizon`` through ``executor``: one task per
    contiguous shard of ``task_size`` states (default
    :func:`task_states` of the horizon), merged in order. On an error or
    Ctrl-C the tasks not yet finished are cancelled."""
    check_executor(executor)
    bounds = task_bounds(len(states), task_size or task_states(horizon))
    futures: list = []
    try:
        for start, end in bounds:
            futures.append(executor.submit(label_shard, task, states[start:end]))
        parts = [
            _result(f, i, len(bounds), start, end)
            for i, (f, (start, end)) in enumerate(zip(futures, bounds))
        ]
    except BaseException:
        for f in futures:
            cancel = getattr(f, "cancel", None)
            if callable(cancel):
                cancel()
        raise
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int8)
