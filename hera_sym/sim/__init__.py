"""hera_sym.sim: closed-loop simulation: scenarios, the simulator and its results."""
