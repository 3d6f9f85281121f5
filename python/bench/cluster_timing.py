"""Overhead of ``executor=``: labels through a Dask ``LocalCluster`` against local threads.

    python python/bench/cluster_timing.py [--n 200000] [--horizon 60] [--repeat 2]
                                          [--task-size 0 16384] [--threads 1 0] [--workers 2]

On the same robot-irregular band states (python/tests/band.py), one run:

- ``scenario.label(states, horizon)`` on the default pool (all cores), and
- the same call with ``executor=client.get_executor()`` of a ``LocalCluster``
  of ``--workers`` processes with one thread each, for each ``--task-size``
  (0: the default, ``feasible._cluster.task_states``), for each
  ``--threads`` (1: one core per worker process; 0: the workers' default pool),

taken round-robin ``--repeat`` times (local, cluster, local, cluster, ...),
so that a change of the machine's load falls on all of them alike. Prints
every time, the best of each, the ratio of the best to the best local time,
the CPU time of this process (the client, and with a LocalCluster the
scheduler, share the workers' cores), the load (``os.getloadavg``) before
and after, and checks that every run's
labels equal the local ones. The cluster is started (and warmed up with one
small call) before the clock runs: its start-up is not counted. Needs
``pip install 'dask[distributed]'`` (a benchmark tool, not a dependency).
"""

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import feasible
from feasible import _cluster

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from band import band_states  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--horizon", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--task-size", type=int, nargs="+", default=[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 0],
                    help="threads of each task on its worker (0: the worker's default pool)")
    args = ap.parse_args()
    from dask.distributed import Client, LocalCluster

    sc = feasible.Scenario.builtin("robot-irregular")
    states = band_states("robot-irregular", args.n, seed=7)
    print(f"{args.n} robot-irregular states at horizon {args.horizon}; {os.cpu_count()} cores; "
          f"load before {os.getloadavg()}")
    with LocalCluster(n_workers=args.workers, processes=True, threads_per_worker=1,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        client.wait_for_workers(args.workers)
        ex = client.get_executor()
        sc.label(states[:1000], args.horizon, executor=ex)
        runs = {"local threads": lambda: sc.label(states, args.horizon)}
        for size in args.task_size:
            size = size or None
            shown = size or f"default {_cluster.task_states(args.horizon)}"
            tasks = len(_cluster.task_bounds(args.n, size or _cluster.task_states(args.horizon)))
            for threads in (t or None for t in args.threads):
                name = f"cluster, task {shown} ({tasks} tasks), threads={threads}"
                runs[name] = (lambda size=size, threads=threads:
                              sc.label(states, args.horizon, executor=ex, task_size=size,
                                       threads=threads))
        times = {name: [] for name in runs}
        cpu = {name: [] for name in runs}
        want = None
        for _ in range(args.repeat):
            for name, run in runs.items():
                t0, c0 = time.perf_counter(), time.process_time()
                labels = run()
                times[name].append(time.perf_counter() - t0)
                cpu[name].append(time.process_time() - c0)
                if want is None:
                    want = labels
                assert np.array_equal(labels, want), name
    best_local = min(times["local threads"])
    for name, ts in times.items():
        print(f"{name:55s} best {min(ts):6.3f} s ({min(ts) / best_local:4.2f}x)   all "
              + ", ".join(f"{t:.3f}" for t in ts)
              + f"   CPU of this process {min(cpu[name]):.2f} s")
    counts = {v: int((want == v).sum()) for v in (1, -1, 0)}
    print(f"labels equal in every run; counts {counts}; load after {os.getloadavg()}")


if __name__ == "__main__":
    main()
