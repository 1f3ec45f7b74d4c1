"""Reading the project's small TOML data files (scenarios, campaigns, training sets, controller
files) with one-line errors that name the file and the key.

Every reader resolves a shipped name or a path (:func:`resolve`), reads the file
(:func:`read_toml`; :func:`check_file` tells a missing path from a folder) and checks its
tables and numbers (:func:`check_keys`, :func:`check_number`), each raising
:class:`~hera_sym.core.errors.DataError`.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

from hera_sym.core.errors import DataError


def shipped(folder):
    """Names of the ``*.toml`` files of ``folder`` (sorted)."""
    return sorted(p.stem for p in Path(folder).glob("*.toml"))


def resolve(name_or_path, folder, kind):
    """The path of ``name_or_path``: a ``.toml`` path as given, otherwise the shipped file
    ``folder/<name>.toml``; ``kind`` names the thing in the error (e.g. ``"scenario"``). The
    one-line error says whether the name is a folder, a file without ``.toml`` or nothing at
    all, and lists the shipped names."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        return path
    found = Path(folder) / f"{name_or_path}.toml"
    if found.is_file():
        return found
    names = f"shipped: {', '.join(shipped(folder))}"
    if path.is_dir():
        raise DataError(f"{kind} '{name_or_path}': is a folder, expected a .toml file or a "
                        f"shipped {kind} ({names})")
    if path.exists():
        raise DataError(f"{kind} '{name_or_path}': is not a .toml file, expected a file "
                        f"named *.toml or a shipped {kind} ({names})")
    raise DataError(f"{kind} '{name_or_path}': no such file or shipped {kind} ({names})")


def check_file(path, kind):
    """``path`` as a :class:`~pathlib.Path`, refused unless it is a file: the one-line error
    tells a missing path from a folder or another non-file; ``kind`` names the file (e.g.
    ``"scenario file"``)."""
    path = Path(path)
    if path.is_file():
        return path
    if path.is_dir():
        raise DataError(f"{path}: is a folder, expected a {kind} (a .toml file)")
    if path.exists():
        raise DataError(f"{path}: is not a regular file, expected a {kind} (a .toml file)")
    raise DataError(f"{path}: {kind} not found")


def read_toml(path, kind):
    """The parsed TOML of ``path`` (a byte-order mark is accepted); ``kind`` names the file in
    the error when it is missing or not a file (e.g. ``"scenario file"``, see
    :func:`check_file`)."""
    path = check_file(path, kind)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except UnicodeDecodeError:
        raise DataError(f"{path}: not UTF-8 text, expected a TOML file") from None
    except tomllib.TOMLDecodeError as err:
        raise DataError(f"{path}: not valid TOML ({err})") from None


_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


def check_name(path, where, value):
    """``value`` as a name that can become a file or folder name (of at most 100 letters,
    digits, ``.``, ``_``, ``-``, starting with a letter or digit: never empty, ``.``, ``..`` or
    a path), refused otherwise."""
    if not isinstance(value, str) or not _NAME.fullmatch(value):
        raise DataError(f"{path}: {where}: {value!r} is not a plain name (1 to 100 letters, "
                        "digits, '.', '_', '-', starting with a letter or digit)")
    return value


def data_name(path, raw):
    """The ``name`` of a data file: its ``name`` key, or without one the file's stem, checked
    by :func:`check_name` (it becomes a default output folder)."""
    if "name" in raw:
        return check_name(path, "name", raw["name"])
    return check_name(path, "name (none given: the file name)", Path(path).stem)


def check_text(path, where, value):
    """``value`` as a string, refused otherwise (a list or table where text belongs)."""
    if not isinstance(value, str):
        raise DataError(f"{path}: {where}: {value!r} is not a string")
    return value


def check_choice(path, where, value, choices):
    """``value`` as one of the strings ``choices``, refused otherwise (also a value of another
    kind: a list or table where a unit or a distribution name belongs)."""
    if not isinstance(value, str) or value not in choices:
        raise DataError(f"{path}: {where}: {value!r}, expected one of "
                        f"{', '.join(repr(c) for c in choices)}")
    return value


def check_number(path, where, value, lo, hi, unit, integer=False):
    """``value`` as a float (an int with ``integer``), refused unless it is a finite number in
    [lo, hi] ``unit``."""
    if integer:
        if isinstance(value, bool) or not isinstance(value, int):
            raise DataError(f"{path}: {where}: {value!r} is not an integer")
    elif isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        raise DataError(f"{path}: {where}: {value!r} is not a finite number [{unit}]")
    if not lo <= value <= hi:
        raise DataError(f"{path}: {where}: {value:g} {unit} is outside [{lo:g}, {hi:g}] {unit}")
    return int(value) if integer else float(value)


def check_keys(path, where, table, allowed, required=()):
    """Refuse ``table`` unless it is a TOML table whose keys are among ``allowed`` and include
    every key of ``required``."""
    if not isinstance(table, dict):
        raise DataError(f"{path}: {where}: expected a table")
    for k in table:
        if k not in allowed:
            raise DataError(f"{path}: {where}: unknown key '{k}', expected one of "
                            f"{', '.join(allowed)}")
    for k in required:
        if k not in table:
            raise DataError(f"{path}: {where}: missing key '{k}'")
