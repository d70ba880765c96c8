"""The solvers of the discrete rod and of the continuum reference, behind one interface.

``solve`` / ``solve_batch`` (``solvers.solve``) run any method; ``solve_to_accuracy``
(``solvers.accuracy``) picks the resolution for an accuracy. The pieces: ``relax`` (the default
relaxation), ``newton``, ``bvp``, ``ladder`` (retries, coarse to fine, fallbacks), ``stiffness``
(Jacobians and the low end of the spectrum), ``stability``, ``guards`` (resolution and size).
"""

from dersim.solvers.accuracy import solve_to_accuracy
from dersim.solvers.solve import METHODS, solve, solve_batch

__all__ = ["solve", "solve_batch", "solve_to_accuracy", "METHODS"]
