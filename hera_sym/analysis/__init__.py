"""hera_sym.analysis: trim, equilibrium problems, linearization, the flight envelope and
its tables."""
