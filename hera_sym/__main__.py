"""``python -m hera_sym``: the hera-sym command line."""

from hera_sym.cli.main import main

raise SystemExit(main())
