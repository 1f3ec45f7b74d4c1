"""The ``hera`` console script: the model's subcommands plus ``hera gains``.

This is the one module that knows both packages, so the dependency runs one way:
:mod:`hera_sym.cli` defines ``trim`` and ``envelope`` and never imports :mod:`tuning`;
:mod:`tuning.cli` defines ``gains`` on top of :mod:`hera_sym`; here they are put together.
"""

from __future__ import annotations

from hera_sym import cli as model_cli
from tuning import cli as tuning_cli

COMMANDS = {**model_cli.COMMANDS, **tuning_cli.COMMANDS}


def main(argv=None):
    """Entry point of the ``hera`` console script; returns the exit status."""
    return model_cli.main(argv, commands=COMMANDS)


if __name__ == "__main__":
    raise SystemExit(main())
