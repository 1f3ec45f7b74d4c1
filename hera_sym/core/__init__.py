"""hera_sym.core: the bottom layer: named vectors, smooth functions, errors, whole-file output,
TOML reading, interrupts and the smoothness walk."""
