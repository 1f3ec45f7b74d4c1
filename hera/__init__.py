"""hera: the command-line application over :mod:`hera_sym` (the model) and :mod:`tuning`
(the gain design). The ``hera`` console script is :func:`hera.cli.main`; ``python -m hera``
does the same."""
