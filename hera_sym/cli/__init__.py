"""hera_sym.cli: the hera-sym command line (thin: parse, call the library, write)."""
