"""Type stubs of the native module ``feasible._feasible`` (re-exported by ``feasible``)."""

import os
from typing import Any, Callable, Dict, List, Optional, Protocol, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str
BUILTIN: Tuple[str, ...]
"""Names of the built-in scenarios: robot-regular, robot-irregular, overtaking, acc."""

_Path = Union[str, "os.PathLike[str]"]
_Progress = Union[bool, None, Callable[[str, int, int], Any]]
_Floats = npt.ArrayLike

class _Executor(Protocol):
    """Anything with ``submit(fn, *args)`` returning a future with ``result()``."""

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Any: ...

class Scenario:
    """A scenario of any built-in system (robot, overtaking car, adaptive cruise
    control), loaded by built-in name, from a TOML file or from TOML text."""

    @staticmethod
    def builtin(name: str) -> "Scenario":
        """The built-in scenario ``name`` (one of :data:`BUILTIN`); ``ValueError`` otherwise."""
    @staticmethod
    def from_file(path: _Path) -> "Scenario":
        """The scenario in the TOML file at ``path``."""
    @staticmethod
    def from_toml(text: str, name: str = "<string>") -> "Scenario":
        """The scenario in TOML ``text``; ``name`` names it in error messages."""
    @staticmethod
    def from_json(text: str, name: str = "<json>") -> "Scenario":
        """The scenario in JSON ``text`` with the fields of its TOML file (``feasible.System``)."""
    @property
    def name(self) -> str:
        """The scenario's name."""
    @property
    def system(self) -> str:
        """``"unicycle"``, ``"car"`` or ``"acc"``."""
    @property
    def sample_names(self) -> List[str]:
        """Columns of a labelled state, e.g. ``["dx", "dy", "theta", "v"]`` (robot,
        relative to the training reference point)."""
    @property
    def warnings(self) -> List[str]:
        """What the scenario allows but probably does not mean."""
    @property
    def horizon(self) -> int:
        """Default label horizon of the scenario's learning problem."""
    @property
    def obstacles(self) -> List[Dict[str, Any]]:
        """Robot: ``{"label", "type", "disks": [(x, y, safe_radius), ...]}`` per obstacle."""
    @property
    def start(self) -> Optional[Tuple[float, float, float, float]]:
        """Robot: the start state ``(x, y, theta, v)``."""
    @property
    def destination(self) -> Optional[Tuple[float, float]]:
        """Robot: the destination ``(x, y)``."""
    @property
    def training_reference(self) -> Optional[Tuple[Tuple[float, float], Tuple[float, float]]]:
        """Robot: the training reference point (origin of ``dx, dy``) and the labelling destination."""
    def sample(
        self, n: int, region: str = "band", seed: Optional[int] = 0
    ) -> npt.NDArray[np.float64]:
        """``n`` states drawn as training draws them, from the band (``region="band"``)
        or the generalization band (``"generalization"``), seeded: an ``(n, k)`` array
        in the columns :attr:`sample_names`, for :meth:`label`."""
    def load_model(self, path: _Path) -> "Model":
        """The model file at ``path``, checked for this scenario."""
    def label(
        self,
        states: _Floats,
        horizon: Optional[int] = None,
        model: Union["Model", _Path, None] = None,
        threads: Optional[int] = None,
        executor: Optional[_Executor] = None,
        task_size: Optional[int] = None,
    ) -> npt.NDArray[np.int8]:
        """Labels ``(n, k)`` states (columns :attr:`sample_names`): ``1`` feasible for
        ``horizon`` QPs in a row, ``-1`` infeasible within them, ``0`` not admissible.
        ``threads`` sizes the rayon pool (labels do not depend on it). With ``executor``
        (``submit(fn, *args)`` returning futures: ``concurrent.futures``, Dask's
        ``client.get_executor()``), contiguous tasks of ``task_size`` states are
        labelled on its workers and merged in order: the same labels."""
    def viability(
        self,
        states: _Floats,
        horizon: Optional[int] = None,
        threads: Optional[int] = None,
    ) -> npt.NDArray[np.int8]:
        """Labels ``(n, k)`` states with the viability oracle (docs/method.md,
        section 9.1): ``1`` where the plain QP stays feasible for ``horizon`` steps or
        some control sequence holding input vertices keeps every hard row satisfiable,
        ``-1`` where neither, ``0`` not admissible."""
    def train(
        self,
        features: Optional[str] = None,
        seed: Optional[int] = 1,
        progress: _Progress = True,
        threads: Optional[int] = None,
        executor: Optional[_Executor] = None,
        task_size: Optional[int] = None,
    ) -> "Model":
        """Feedback training from ``seed`` (``feasible train SCENARIO --seed SEED``).
        ``features``: ``"paper"``/``"relative"``, ``"polar"``, ``"bearing"``, ``"oriented"``,
        ``"nearest"``, ``"oriented-quartic"`` (robot); ``"paper"``/``"relative"``,
        ``"polar"``, ``"closing"``, ``"polar-quartic"`` (overtaking). ``progress``: print
        stages on stderr, or a callable ``f(phase, done, total)``. With ``executor``, every labelling call of the loop
        runs on its workers (sampling and fits stay here): the same model file."""
    def evaluate(
        self,
        model: Union["Model", _Path],
        samples: Optional[int] = 25000,
        seed: Optional[int] = 2,
        threads: Optional[int] = None,
    ) -> Dict[str, Dict[str, float]]:
        """In-band rate, generalization rate, ``H >= 0`` share and coverage, each
        ``{"value", "count", "of"}``."""
    def simulate(
        self,
        model: Union["Model", _Path, None] = None,
        destination: Optional[Tuple[float, float]] = None,
        seed: Optional[int] = 0,
        relax_bounds: bool = False,
        detour_clearance: Optional[float] = None,
        all_cases: bool = False,
        out: Optional[_Path] = None,
        controller: Optional[str] = None,
    ) -> Union["Trajectory", Dict[str, "Trajectory"]]:
        """One closed-loop run (``feasible simulate``); ``controller``: ``"default"``
        (our closed loop) or ``"paper"``; robot options: ``destination``,
        sensor ``seed``, ``relax_bounds``, ``detour_clearance``, ``all_cases`` (every
        test case, ``--all-destinations``: returns a dict case -> ``Trajectory``).
        With ``out``, writes the files ``feasible simulate --out OUT`` writes."""
    def montecarlo(
        self,
        constraints: Optional[List[Union["Model", _Path, List[Union["Model", _Path]]]]] = None,
        episodes: Optional[int] = 1000,
        seed: Optional[int] = 1,
        mix: Optional[str] = None,
        out: Optional[_Path] = None,
        export_episodes: Optional[List[int]] = None,
        braking_gain: float = 1.0,
        grid_samples: Optional[int] = 10000,
        progress: Union[bool, None, Callable[[str, int, int], object]] = False,
        threads: Optional[int] = None,
        controller: Optional[str] = None,
    ) -> Dict[str, Any]:
        """The random-map study (``feasible montecarlo``, robot scenarios), one learned
        controller per entry of ``constraints`` (a ``Model`` or a model file; a list
        of them for a model per obstacle type): returns
        ``{"controllers": [...], "table": str}``; with ``out`` writes ``episodes.csv``,
        ``montecarlo.svg`` and the ``export_episodes`` as scenario files."""

class Model:
    """A trained model file (``feasible-model/1``) of any system."""

    @staticmethod
    def load(path: _Path) -> "Model":
        """The model file at ``path``, of any system."""
    def save(self, path: _Path) -> None:
        """Writes the model file (the bytes ``feasible train`` writes)."""
    def to_json(self) -> str:
        """The model file as JSON text."""
    @property
    def kind(self) -> str:
        """``"robot"``, ``"car"`` or ``"acc"``."""
    @property
    def features(self) -> List[str]:
        """Feature names, in the order of ``z``."""
    @property
    def horizon(self) -> int: ...
    @property
    def scenario(self) -> str:
        """The scenario it was trained on."""
    @property
    def seed(self) -> int: ...
    @property
    def table(self) -> List[Dict[str, Any]]:
        """The training table, one dict per iteration."""
    @property
    def evaluation(self) -> Dict[str, Dict[str, float]]: ...
    @property
    def settings(self) -> Dict[str, Any]: ...
    @property
    def quadratic(
        self,
    ) -> List[Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float]]:
        """``(Q, q, c)`` of every surface the QP uses: ``H(z) = zᵀQz + qᵀz + c``."""
    def h(
        self,
        z: _Floats,
        scenario: Optional[Scenario] = None,
        per_surface: bool = False,
    ) -> Any:
        """``H`` at feature vectors ``z`` ``(n, D)`` (min over surfaces; ``(n, S)`` with
        ``per_surface``), or at states in ``scenario.sample_names`` coordinates."""
    def row(
        self, state: _Floats, scenario: Scenario
    ) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """The learned CBF rows ``a · u + c >= 0`` at ``state`` (``(k,)`` → ``a (S, M)``,
        ``c (S,)``; ``(n, k)`` → ``(n, S, M)``, ``(n, S)``)."""

class Trajectory:
    """One closed-loop run as numpy columns."""

    t: npt.NDArray[np.float64]
    states: npt.NDArray[np.float64]
    controls: npt.NDArray[np.float64]
    status: npt.NDArray[np.str_]
    state_names: List[str]
    control_names: List[str]
    outcome: str
    summary: str
    min_clearance: float
    infeasible_at: Optional[float]
    blocking: List[str]
    csv: str
    facts: Dict[str, Any]
    def __len__(self) -> int: ...

class QpResult:
    """The answer of :func:`qp_solve`."""

    status: str
    x: Optional[npt.NDArray[np.float64]]
    objective: float
    multipliers: Optional[npt.NDArray[np.float64]]
    active_set: List[int]
    certificate: Optional[npt.NDArray[np.float64]]
    iterations: int
    @property
    def feasible(self) -> bool: ...

def qp_solve(
    P: _Floats,
    q: _Floats,
    A: _Floats,
    b: _Floats,
    *,
    feasibility_tol: Optional[float] = None,
) -> QpResult:
    """``minimize ½xᵀPx + qᵀx s.t. A x >= b`` exactly; ``status`` ``"solved"`` or
    ``"infeasible"`` (with a Farkas certificate)."""

def _label_task(task: str, states: npt.NDArray[np.float64]) -> npt.NDArray[np.int8]:
    """The worker side of ``executor=``: labels one shard of an executor task
    (``feasible._cluster.label_shard``)."""

def _cancel_requested() -> bool:
    """Whether Ctrl-C asked the work under way to stop."""
