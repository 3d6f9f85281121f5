"""Control-barrier-function controllers that stay feasible.

Python bindings of the ``feasible`` Rust library, an implementation of
"Learning Feasibility Constraints for Control Barrier Functions" (W. Xiao,
C. G. Cassandras, C. A. Belta, ECC 2023, arXiv:2303.09403). A CBF-CLF-QP keeps
a control-affine system safe while it drives to a goal; under tight control
bounds the QP turns infeasible near obstacles. The method samples states
around each obstacle type, labels each by whether the QP stays feasible,
fits an SVM hypersurface ``H(z) >= 0`` marking the feasible region, enforces
it as one more CBF row, and repeats.

Entry points:

- :class:`Scenario`: ``Scenario.builtin(name)`` (names in :data:`BUILTIN`),
  ``Scenario.from_file(path)``, ``Scenario.from_toml(text)``; then
  ``label``, ``train``, ``evaluate``, ``simulate``;
- :class:`System`: a control-affine system of one's own, defined by
  expressions (strings or sympy expressions), checked and compiled once; it
  behaves as a :class:`Scenario`;
- :class:`Model`: a trained model file (``Model.load``, ``save``, ``h``,
  ``row``, ``quadratic``, ``table``);
- :class:`Trajectory`: one closed-loop run as numpy columns;
- :func:`qp_solve`: the library's exact dense QP solver, with its
  infeasibility verdict and Farkas certificate (:class:`QpResult`).

Arrays go in and out as numpy arrays (float64 inputs that are C-contiguous
are read in place). Long calls release the GIL, run on a rayon pool
(``threads=``; results do not depend on it) and stop on Ctrl-C with
``KeyboardInterrupt``. Bad input raises ``ValueError`` naming the field.

More than one machine: ``label`` and ``train`` take ``executor=``, any
``concurrent.futures``-style executor (Dask's ``client.get_executor()``, a
``ProcessPoolExecutor``); the labels go to its workers in contiguous tasks
(:mod:`feasible._cluster`) and the results are those of a local call.
"""

from ._feasible import (
    BUILTIN,
    Model,
    QpResult,
    Scenario,
    Trajectory,
    __version__,
    qp_solve,
)
from .system import System

__all__ = [
    "BUILTIN",
    "Model",
    "QpResult",
    "Scenario",
    "System",
    "Trajectory",
    "__version__",
    "qp_solve",
]
