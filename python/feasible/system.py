"""A control-affine system of one's own, defined by expressions.

``System(...)`` takes the same fields as a scenario file with
``system = "expr"`` (see ``scenarios/double_integrator.toml`` and the README's
"Bring your own system"): expressions are strings, or anything whose ``str``
is an expression (sympy expressions print as ``x**2``, ``sqrt(x)``,
``Abs(x)``, all of which the language reads). The system is checked and
compiled once, by the same code as a file, and then behaves as a
:class:`feasible.Scenario` (``label``, ``train``, ``evaluate``,
``simulate``, ...).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from ._feasible import Scenario

__all__ = ["System"]


def _expr(value: Any, field: str) -> str:
    """An expression text: a string, a number, or anything that prints as one (sympy)."""
    if isinstance(value, bool):
        raise ValueError(f"{field}: expected an expression, got the bool {value!r}")
    if isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        if not math.isfinite(value):
            raise ValueError(f"{field}: {value!r} is not a finite number")
        return repr(float(value))
    text = str(value)
    if not text or text.startswith("<"):
        raise ValueError(f"{field}: {type(value).__name__} does not print as an expression")
    return text


def _value(value: Any, field: str) -> Any:
    """A number stays a number (exact); anything else becomes an expression text."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return _expr(value, field)


def _list(values: Any, field: str) -> list:
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
        raise ValueError(f"{field}: expected a list, got {type(values).__name__}")
    return list(values)


def _bounds(bounds: Any) -> dict:
    if isinstance(bounds, Mapping):
        if set(bounds) == {"lo", "hi"}:
            return {
                "lo": [_value(v, f"bounds.lo[{j}]") for j, v in enumerate(_list(bounds["lo"], "bounds.lo"))],
                "hi": [_value(v, f"bounds.hi[{j}]") for j, v in enumerate(_list(bounds["hi"], "bounds.hi"))],
            }
        if set(bounds) == {"a", "b"}:
            return {
                "a": [
                    [_value(v, f"bounds.a[{r}][{j}]") for j, v in enumerate(_list(row, f"bounds.a[{r}]"))]
                    for r, row in enumerate(_list(bounds["a"], "bounds.a"))
                ],
                "b": [_value(v, f"bounds.b[{r}]") for r, v in enumerate(_list(bounds["b"], "bounds.b"))],
            }
        raise ValueError(
            f"bounds: expected keys lo, hi (a box) or a, b (a polytope A u <= b), got {sorted(bounds)}"
        )
    lo, hi = _list(bounds, "bounds")  # (lo, hi)
    return _bounds({"lo": lo, "hi": hi})


class System:
    """A control-affine system ``dx/dt = f(x, t) + g(x, t) u`` with its barriers,
    objective, bounds and learning settings, defined by expressions.

    Every argument is a field of a scenario file with ``system = "expr"``;
    the checks (counts, shapes, unknown symbols, relative degrees found by
    automatic differentiation, non-finite values at sampled states, CLFs
    without a control term) raise ``ValueError`` naming the field.

    Example (a double integrator around a disk)::

        di = feasible.System(
            name="double-integrator", states=["px", "py", "vx", "vy"], controls=["ax", "ay"],
            f=["vx", "vy", 0, 0], g=[[0, 0], [0, 0], [1, 0], [0, 1]],
            dt=0.1, t_f=30.0, start=[0, 0, 0, 0], bounds=([-1, -1], [1, 1]),
            barriers={"disk": dict(parameters=["cx", "cy", "r"],
                                   b="(px-cx)^2 + (py-cy)^2 - r^2", gains=[1, 1])},
            obstacles=[dict(type="disk", params=dict(cx=5, cy=0, r=2))],
            reference=["-0.5*(px - 10) - vx", "-0.5*(py - 0.3) - vy"],
            training=dict(band=[[0, 10], [-4, 4], [-2.5, 2.5], [-2.5, 2.5]], horizon=30),
        )
        model = di.train(seed=1)
    """

    def __init__(
        self,
        *,
        name: str,
        states: Sequence[str],
        controls: Sequence[str],
        f: Sequence[Any],
        g: Sequence[Sequence[Any]],
        dt: float,
        t_f: float,
        start: Sequence[float],
        bounds: Any,
        barriers: Mapping[str, Mapping[str, Any]],
        obstacles: Sequence[Mapping[str, Any]] = (),
        parameters: Mapping[str, float] | None = None,
        clf: Sequence[Mapping[str, Any]] = (),
        reference: Sequence[Any] | None = None,
        goal: Mapping[str, Any] | None = None,
        control_weight: Sequence[Any] | None = None,
        delta_weight: float | None = None,
        p_h: float | None = None,
        training: Mapping[str, Any] | None = None,
        learning: Mapping[str, Any] | None = None,
    ) -> None:
        spec: dict[str, Any] = {
            "system": "expr",
            "name": str(name),
            "states": [str(s) for s in _list(states, "states")],
            "controls": [str(c) for c in _list(controls, "controls")],
            "f": [_expr(e, f"f[{i}]") for i, e in enumerate(_list(f, "f"))],
            "g": [
                [_expr(e, f"g[{i}][{j}]") for j, e in enumerate(_list(row, f"g[{i}]"))]
                for i, row in enumerate(_list(g, "g"))
            ],
            "dt": float(dt),
            "t_f": float(t_f),
            "start": [float(v) for v in _list(start, "start")],
            "bounds": _bounds(bounds),
            "barriers": {},
            "obstacles": [],
        }
        for kind, b in dict(barriers).items():
            entry = {
                "b": _expr(b["b"], f"barriers.{kind}.b"),
                "gains": [float(p) for p in _list(b["gains"], f"barriers.{kind}.gains")],
                "parameters": [str(p) for p in b.get("parameters", [])],
            }
            if b.get("clearance") is not None:
                entry["clearance"] = _expr(b["clearance"], f"barriers.{kind}.clearance")
            unknown = set(b) - {"b", "gains", "parameters", "clearance"}
            if unknown:
                raise ValueError(f"barriers.{kind}: unknown keys {sorted(unknown)}")
            spec["barriers"][str(kind)] = entry
        for k, o in enumerate(_list(obstacles, "obstacles")):
            entry = {
                "type": str(o["type"]),
                "params": {
                    str(p): _value(v, f"obstacles[{k}].params.{p}")
                    for p, v in dict(o.get("params", {})).items()
                },
            }
            if o.get("label") is not None:
                entry["label"] = str(o["label"])
            spec["obstacles"].append(entry)
        if parameters:
            spec["parameters"] = {str(k): float(v) for k, v in dict(parameters).items()}
        if clf:
            spec["clf"] = [
                {"V": _expr(c["V"], f"clf[{k}].V"), "rate": float(c["rate"])}
                for k, c in enumerate(_list(clf, "clf"))
            ]
        if reference is not None:
            spec["reference"] = [_expr(e, f"reference[{j}]") for j, e in enumerate(_list(reference, "reference"))]
        if goal is not None:
            spec["goal"] = {
                "distance": _expr(goal["distance"], "goal.distance"),
                "radius": float(goal["radius"]),
            }
            if goal.get("speed") is not None:
                spec["goal"]["speed"] = _expr(goal["speed"], "goal.speed")
        if control_weight is not None:
            spec["control_weight"] = [
                _value(w, f"control_weight[{j}]") for j, w in enumerate(_list(control_weight, "control_weight"))
            ]
        for key, value in (("delta_weight", delta_weight), ("p_h", p_h)):
            if value is not None:
                spec[key] = float(value)
        if training is not None:
            t = dict(training)
            for key in ("features", "admissible"):
                if key in t:
                    t[key] = [_expr(e, f"training.{key}[{i}]") for i, e in enumerate(_list(t[key], f"training.{key}"))]
            spec["training"] = t
        if learning is not None:
            spec["learning"] = dict(learning)
        self.spec = spec
        self._scenario = Scenario.from_json(json.dumps(spec, allow_nan=True), spec["name"])

    @property
    def scenario(self) -> Scenario:
        """The checked scenario this system is."""
        return self._scenario

    def to_json(self) -> str:
        """The system as JSON (the same fields as a scenario file)."""
        return json.dumps(self.spec, indent=2)

    def __getattr__(self, attr: str) -> Any:
        # Everything a Scenario does (label, train, evaluate, simulate, ...).
        if attr.startswith("__") or attr in ("spec", "_scenario"):
            raise AttributeError(attr)
        return getattr(self._scenario, attr)

    def __repr__(self) -> str:
        return f"System({self.spec['name']!r}, states={self.spec['states']}, controls={self.spec['controls']})"
