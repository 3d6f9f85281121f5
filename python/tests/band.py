"""Band states drawn with numpy, not the library: shared by the tests and
`python/bench/label_timing.py`."""

import numpy as np

# Disk centres of each robot type relative to its reference point (scenarios/*.toml).
DISKS = {
    "robot-regular": [(0.0, 0.0)],
    "robot-irregular": [(-4.5, 4.5), (4.5, -4.5)],
}


def band_states(scenario: str, n: int, seed: int, band=(7.0, 13.0)) -> np.ndarray:
    """n states (dx, dy, theta, v) at distance `band` from the nearest disk centre of
    the scenario's type, like the training band (drawn with numpy, not the library)."""
    rng = np.random.default_rng(seed)
    centres = np.array(DISKS[scenario])
    out = []
    while sum(len(o) for o in out) < n:
        m = 2 * n
        k = rng.integers(0, len(centres), m)
        dist = rng.uniform(*band, m)
        bearing = rng.uniform(-np.pi, np.pi, m)
        p = centres[k] + dist[:, None] * np.stack([np.cos(bearing), np.sin(bearing)], 1)
        nearest = np.min(np.linalg.norm(p[:, None, :] - centres[None], axis=2), axis=1)
        p = p[nearest >= band[0]]
        theta = rng.uniform(-np.pi, np.pi, len(p))
        v = rng.uniform(0.0, 2.0, len(p))
        out.append(np.column_stack([p, theta, v]))
    return np.ascontiguousarray(np.concatenate(out)[:n])
