"""The discrete rod: its model (coefficients), its state (strains), and the map from strains to
centreline and frames; the generalized forces of the equilibrium (``rod.forces``)."""
