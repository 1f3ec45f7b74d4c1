"""The data of the repository, installed as the package ``hera_sym.bundled``.

``pyproject.toml`` maps this folder onto ``hera_sym.bundled`` (``package-dir``) and ships the
dataset files as package data, so ``hera_sym.data.DEFAULT_DATASET`` finds the bundled
aircraft (``uera/``) through :mod:`importlib.resources` in a wheel and in an editable install
alike. Nothing here is meant to be imported directly.
"""
