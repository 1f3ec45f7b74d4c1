"""hera_sym.control: the TECS controller, one module per block of the paper's Figs. 3 and 5:
commands generator with envelope protection, TECS core, inner loops, controller parameters,
gain and envelope schedules, and the closed loop that wires them."""
