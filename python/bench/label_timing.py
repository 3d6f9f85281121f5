"""Timing table of labelling: the bindings, the CLI, and a pure-Python QP loop.

    python python/bench/label_timing.py [--n 100000] [--n-irregular 100000] [--n-python 1000]

Measured in one run, on the same states (drawn here with numpy, in the
training band of each type):

- ``scenario.label`` of robot-regular band states at horizon 1 and of
  robot-irregular states at horizon 60, on the default pool (all cores) and
  on one thread;
- ``feasible label SCENARIO --horizon H --input states.csv`` on the same
  states (the binary of this checkout, ``FEASIBLE_BIN`` or
  ``target/release/feasible``; wall time of the process: start, CSV
  parsing, labelling, output);
- the robot-regular CBF-CLF-QP of one state built in Python from the
  formulas of ``src/systems/unicycle/rows.rs`` and ``plant.rs``
  (docs/method.md, sections 3-5) and solved by ``quadprog`` in a Python loop,
  and the same loop with ``feasible.qp_solve``.

Each time is the best of ``--repeat`` runs, taken round-robin. quadprog is a comparison tool
only (``pip install quadprog``), never a dependency of the package.
"""

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import feasible

REPO = Path(__file__).resolve().parents[2]
# The same band states as the tests draw (python/tests/band.py).
sys.path.insert(0, str(REPO / "python" / "tests"))
from band import band_states  # noqa: E402


def interleaved(fs, repeat):
    """(best time, result) of each of `fs`, run round-robin `repeat` times so that a
    change of the machine's load falls on all of them alike."""
    times = [[] for _ in fs]
    results = [None] * len(fs)
    for _ in range(repeat):
        for i, f in enumerate(fs):
            t0 = time.perf_counter()
            results[i] = f()
            times[i].append(time.perf_counter() - t0)
    return [(min(t), r) for t, r in zip(times, results)]


def cli_label(binary, scenario, horizon, csv):
    p = subprocess.run([binary, "label", scenario, "--horizon", str(horizon), "--input", csv],
                       capture_output=True, text=True, check=True)
    return np.array(p.stdout.split()[1:], dtype=np.int8)


# --- the robot-regular QP of one state, in Python (docs/method.md, sections 3-5) -------------
REF, DEST, R = (20.0, 35.0), (40.0, 35.0), 7.0  # training reference (disk centre), destination
P1, P2, PV, EPS, SLOW = 2.0, 0.5, 1.0, 10.0, 10.0
U1, U2, VMIN, VMAX = 0.2, 0.5, 0.0, 2.0


def wrap(a):
    w = a % (2 * math.pi)
    return w - 2 * math.pi if w > math.pi else w


def robot_qp(s):
    """(admissible, A, b) of ``A x >= b`` in x = (u1, u2, delta1, delta2), cost x.x."""
    x, y, th, v = REF[0] + s[0], REF[1] + s[1], s[2], s[3]
    dx, dy = x - REF[0], y - REF[1]
    d = math.hypot(dx, dy)
    sn, cs = math.sin(th), math.cos(th)
    m = dx * cs + dy * sn
    b = d - R
    bdot = v * m / d
    psi1 = bdot + P1 * b
    lf2 = v * v / d - v * v * m * m / d ** 3
    a1, a2, c = v * (dy * cs - dx * sn) / d, m / d, lf2 + P1 * bdot + P2 * psi1
    e = wrap(th - math.atan2(DEST[1] - y, DEST[0] - x))
    vd = min(VMAX, VMAX * math.hypot(DEST[0] - x, DEST[1] - y) / SLOW)
    ev = v - vd
    admissible = b >= 0 and psi1 >= 0 and v - VMIN >= 0 and VMAX - v >= 0
    A = np.array([
        [1.0, 0, 0, 0], [-1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, -1.0, 0, 0],  # the box
        [0, 1.0, 0, 0], [0, -1.0, 0, 0],                                     # speed CBFs
        [a1, a2, 0, 0],                                                      # disk HOCBF
        [-2 * e, 0, 1.0, 0], [0, -2 * ev, 0, 1.0],                           # relaxed CLFs
    ])
    bvec = np.array([-U1, -U1, -U2, -U2, -PV * (v - VMIN), -PV * (VMAX - v), -c,
                     EPS * e * e, EPS * ev * ev])
    return admissible, A, bvec


G = 2.0 * np.eye(4)
ZERO = np.zeros(4)
DIAG = np.full(4, 2.0)


def quadprog_label(s, qp):
    admissible, A, b = robot_qp(s)
    if not admissible:
        return 0
    try:
        qp.solve_qp(G, ZERO, A.T, b)
        return 1
    except ValueError:  # "constraints are inconsistent, no solution"
        return -1


def quadprog_solve_only(problems, qp):
    out = []
    for admissible, A, b in problems:
        if not admissible:
            out.append(0)
            continue
        try:
            qp.solve_qp(G, ZERO, A.T, b)
            out.append(1)
        except ValueError:
            out.append(-1)
    return np.array(out, dtype=np.int8)


def qp_solve_label(s):
    admissible, A, b = robot_qp(s)
    if not admissible:
        return 0
    return 1 if feasible.qp_solve(DIAG, ZERO, A, b).feasible else -1


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000, help="robot-regular states")
    ap.add_argument("--n-irregular", type=int, default=100_000, help="robot-irregular states")
    ap.add_argument("--n-python", type=int, default=1_000, help="states of the Python loops")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    binary = os.environ.get("FEASIBLE_BIN", str(REPO / "target" / "release" / "feasible"))
    try:
        import quadprog
    except ImportError:
        sys.exit("this comparison needs quadprog: pip install quadprog")

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, horizon, n in [("robot-regular", 1, args.n), ("robot-irregular", 60, args.n_irregular)]:
            sc = feasible.Scenario.builtin(name)
            states = band_states(name, n, seed=1)
            csv = os.path.join(tmp, f"{name}.csv")
            np.savetxt(csv, states, delimiter=",", header="dx,dy,theta,v", comments="", fmt="%.17g")
            (t_all, lab), (t_one, lab1), (t_cli, lab_cli) = interleaved(
                [lambda: sc.label(states, horizon), lambda: sc.label(states, horizon, threads=1),
                 lambda: cli_label(binary, name, horizon, csv)],
                args.repeat,
            )
            assert np.array_equal(lab, lab1) and np.array_equal(lab, lab_cli), name
            share = (lab == -1).sum() / max((lab != 0).sum(), 1)
            rows.append((f"{name}, horizon {horizon}", n, t_cli, t_all, t_one, None,
                         f"labels equal (CLI, 1 and {os.cpu_count()} threads); infeasible {share:.4f}"))
            if name == "robot-regular":
                regular, regular_states, regular_labels = sc, states, lab

        m = args.n_python
        sub = regular_states[:m]
        want = regular_labels[:m]
        problems = [robot_qp(s) for s in sub]
        (t_qp, got_qp), (t_qp_only, _), (t_fq, got_fq), (t_bind, _) = interleaved(
            [lambda: np.array([quadprog_label(s, quadprog) for s in sub], np.int8),
             lambda: quadprog_solve_only(problems, quadprog),
             lambda: np.array([qp_solve_label(s) for s in sub], np.int8),
             lambda: regular.label(sub, 1, threads=1)],
            args.repeat,
        )
        agree_qp = int((got_qp == want).sum())
        agree_fq = int((got_fq == want).sum())
        rows.append((f"robot-regular, horizon 1: rows in Python + quadprog loop", m, None, None, None, t_qp,
                     f"{agree_qp}/{m} labels equal to the bindings'"))
        rows.append(("  the same loop, quadprog calls only (rows prebuilt)", m, None, None, None, t_qp_only, ""))
        rows.append(("  the same loop with feasible.qp_solve", m, None, None, None, t_fq,
                     f"{agree_fq}/{m} labels equal to the bindings'"))
        rows.append(("  scenario.label of the same states (1 thread)", m, None, None, t_bind, None, ""))

    def cell(t, n):
        return "" if t is None else f"{t:.3f} s ({t / n * 1e6:.2f} µs/state)"

    load = os.getloadavg()
    print(f"feasible {feasible.__version__}, Python {sys.version.split()[0]}, numpy {np.__version__}, "
          f"{os.cpu_count()} cores, load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}; "
          f"best of {args.repeat}, round-robin")
    print("| what | states | CLI `feasible label --input` | `scenario.label` (all cores) | "
          "`scenario.label` (threads=1) | Python loop | note |")
    print("|---|---|---|---|---|---|---|")
    for what, n, t_cli, t_all, t_one, t_py, note in rows:
        print(f"| {what} | {n:,} | {cell(t_cli, n)} | {cell(t_all, n)} | {cell(t_one, n)} | "
              f"{cell(t_py, n)} | {note} |")


if __name__ == "__main__":
    main()
