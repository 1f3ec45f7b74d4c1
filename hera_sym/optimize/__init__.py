"""hera_sym.optimize: optimization on the closed loop: the TECS-core tuner and its training
cost."""
