"""Self-weight buckling of the upright rod: the critical weights and modes (``critical``), the bent
branch past them (``post``), and their convergence with N (``study``)."""

from dersim.buckling.critical import (GREENHILL, BucklingResult, critical_weight, critical_weights,
                                      greenhill_sequence, stiffness_eigenvalues, straight_stiffness, weight_scene)
from dersim.buckling.post import PostBucklingPoint, PostBucklingResult, post_buckling
from dersim.buckling.study import convergence_study

__all__ = ["GREENHILL", "BucklingResult", "critical_weight", "critical_weights", "greenhill_sequence",
           "stiffness_eigenvalues", "straight_stiffness", "weight_scene", "PostBucklingPoint", "PostBucklingResult",
           "post_buckling", "convergence_study"]
