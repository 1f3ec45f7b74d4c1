"""hera_sym.export: export of the closed loop and the plant as FMI 2.0 model-exchange FMUs."""
