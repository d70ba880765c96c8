"""Branches of equilibria: continuation in a parameter, folds and branch points, branch switching.

``continuation`` follows one equilibrium (``branch.continuation``); ``switch`` starts the branches
that meet a branch point (``branch.switching``); ``locus`` follows a fold or a branch point in two
parameters (``branch.locus``); ``all_states`` lists the distinct equilibria at one point
(``branch.deflation``). The problem (the residual and its exact Jacobian in scaled variables) is
``branch.problem``; the parameters are ``branch.params``.
"""

from dersim.branch.continuation import Branch, BranchEvent, BranchPoint, continuation
from dersim.branch.params import PARAMETERS

__all__ = ["Branch", "BranchEvent", "BranchPoint", "continuation", "PARAMETERS"]
