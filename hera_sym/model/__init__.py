"""hera_sym.model: the aircraft: data loading, B-spline tables, atmosphere, aerodynamics,
propulsion, the 3-DoF plant and its actuators."""
