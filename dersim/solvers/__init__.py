"""The solvers of the discrete rod and of the continuum reference, behind one interface.

``solve`` / ``solve_batch`` (``solvers.solve``) run any method; ``solve_to_accuracy``
(``solvers.accuracy``) picks the resolution for an accuracy. The pieces: ``relax`` (the default
relaxation), ``newton`` (Newton-Krylov), ``bvp`` and ``bvp_fold`` (the continuum reference and its
folds), ``stiffness`` (the exact operator ``K``), ``krylov`` and ``lanczos`` (Krylov methods on it),
``stability``, ``ladder`` (retries and fallbacks), ``kernels`` (loading the Warp modules).
"""

from dersim.solvers.accuracy import solve_to_accuracy
from dersim.solvers.solve import METHODS, solve, solve_batch

__all__ = ["solve", "solve_batch", "solve_to_accuracy", "METHODS"]
