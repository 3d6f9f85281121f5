"""Train the regular feasibility constraint (paper Table I), look at H = 0, run the closed loop.

    python python/examples/regular.py [--out DIR]

Trains robot-regular (about half a second), prints the iteration table, labels a
band of states with and without the learned row, simulates the plain and the
learned CBF-CLF-QP to destination a in the paper's closed loop (``controller="paper"``:
one QP per step; the default closed loop's detour would steer the plain QP around
this trap), and, when matplotlib is installed (it is
an example-only dependency), writes DIR/regular.png: the hypersurface H = 0
around the obstacle type, and both runs on the map.
"""

import argparse
import os

import numpy as np

import feasible


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=".", help="folder for regular.png (default: .)")
    parser.add_argument("--seed", type=int, default=1, help="training seed (default: 1)")
    args = parser.parse_args()

    sc = feasible.Scenario.builtin("robot-regular")
    model = sc.train(seed=args.seed, progress=False)
    print(f"trained {model}")
    print("iter  rate      admissible  infeasible  accuracy  support vectors")
    for row in model.table:
        acc = "-" if row["accuracy"] is None else f"{row['accuracy']:.4f}"
        print(f"{row['iteration']:>4}  {row['infeasibility_rate']:.4f}  {row['admissible']:>10}"
              f"  {row['infeasible']:>10}  {acc:>8}  {row['support_vectors']:>15}")

    # Labels of band states (dx, dy, theta, v) about the type, plain and with the learned row.
    rng = np.random.default_rng(0)
    n = 20_000
    d, bearing = rng.uniform(7, 13, n), rng.uniform(-np.pi, np.pi, n)
    states = np.column_stack(
        [d * np.cos(bearing), d * np.sin(bearing), rng.uniform(-np.pi, np.pi, n), rng.uniform(0, 2, n)]
    )
    for name, m in [("plain", None), ("learned", model)]:
        labels = sc.label(states, horizon=1, model=m)
        admissible = labels != 0
        rate = (labels == -1).sum() / max(admissible.sum(), 1)
        print(f"{name:>8}: {admissible.sum()} admissible of {n}, infeasibility rate {rate:.4f}")

    runs = {
        "plain": sc.simulate(destination=sc.destination, controller="paper"),
        "learned": sc.simulate(model=model, destination=sc.destination, controller="paper"),
    }
    for name, run in runs.items():
        print(f"{name:>8}: {run.summary}")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no figure (pip install matplotlib)")
        return

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 5.5))
    # H = 0 in the (dx, dy) plane for a robot heading east (theta = 0) at several speeds.
    g = np.linspace(-16, 16, 321)
    gx, gy = np.meshgrid(g, g)
    for v, colour in [(0.5, "tab:green"), (1.0, "tab:orange"), (2.0, "tab:red")]:
        grid = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size), np.full(gx.size, v)])
        far = np.hypot(grid[:, 0], grid[:, 1]) > 0.5  # the features are undefined at the centre
        h = np.full(gx.size, np.nan)
        h[far] = model.h(grid[far], scenario=sc)
        ax0.contour(gx, gy, h.reshape(gx.shape), levels=[0.0], colors=colour)
        ax0.plot([], [], color=colour, label=f"H = 0 at v = {v} m/s")
    ax0.add_patch(plt.Circle((0, 0), 7.0, fill=False, color="k", label="safe radius 7 m"))
    ax0.annotate("", xy=(-11, -13), xytext=(-15, -13), arrowprops={"arrowstyle": "->"})
    ax0.text(-15, -12, "heading (theta = 0)", fontsize=8)
    ax0.set(xlim=(-16, 16), ylim=(-16, 16), aspect="equal", xlabel="dx (m)", ylabel="dy (m)",
            title="learned hypersurface: H < 0 on the approaching side")
    ax0.legend(loc="upper right", fontsize=8)

    for o in sc.obstacles:
        for x, y, r in o["disks"]:
            ax1.add_patch(plt.Circle((x, y), r, fill=False, color="k"))
            ax1.text(x, y, o["label"], ha="center", va="center")
    # The plain run follows the learned one until its QP turns infeasible: drawn on top, dashed.
    for name, colour, style in [("learned", "tab:blue", "-"), ("plain", "tab:red", "--")]:
        run = runs[name]
        ax1.plot(run.states[:, 0], run.states[:, 1], style, color=colour, linewidth=2,
                 label=f"{name}: {run.outcome}")
        if run.infeasible_at is not None:
            ax1.plot(*run.states[-1, :2], "x", color=colour, markersize=10)
    ax1.plot(*sc.destination, "*", color="k", markersize=12, label="destination")
    ax1.set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title="closed loop (sensor seed 0)")
    ax1.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "regular.png")
    fig.savefig(path, dpi=110)
    print(f"figure written to {path}")


if __name__ == "__main__":
    main()
