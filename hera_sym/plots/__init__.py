"""hera_sym.plots: figures in the paper's layouts (matplotlib)."""
