"""``python -m hera``: the ``hera`` command line."""

from hera.cli import main

raise SystemExit(main())
