"""Elastic energies of the discrete rod and their analytic gradients, one file per term."""
