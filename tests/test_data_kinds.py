"""Values of the wrong kind in every data file a user edits: each key of every shipped
scenario, campaign, training set, controller file and aircraft.toml in turn holds a list, a
table, a string, a boolean, a huge, a negative or a zero number. The loader either accepts
the file or refuses it with a named error (:class:`hera_sym.core.errors.HeraError`); never
another exception (before: ``unit = ["deg"]`` or ``distribution = ["uniform"]`` raised
``TypeError: unhashable type``)."""

from __future__ import annotations

import copy
import json
import shutil
import tomllib
from pathlib import Path

import pytest

from hera_sym.campaigns.definition import load_campaign
from hera_sym.control.parameters import load_controller
from hera_sym.core.errors import HeraError
from hera_sym.model.data import DEFAULT_DATASET, load_dataset
from hera_sym.optimize.tecs_tuner import load_training_set
from hera_sym.sim.scenarios import load_scenario

TABLES = Path(__file__).resolve().parent.parent / "tables"
WRONG = (["deg"], {"a": 1}, "x", True, 1e300, -1, 0)


def toml_text(data):
    """``data`` as TOML: every table inline (an array of tables as an array of inline
    tables, which TOML reads the same)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(e) for e in v) + "]"
        return "{" + ", ".join(f"{json.dumps(k)} = {value(e)}" for k, e in v.items()) + "}"
    return "".join(f"{json.dumps(k)} = {value(v)}\n" for k, v in data.items())


def leaves(d, path=()):
    """The paths of every value in ``d`` that is not a table (and of each list element)."""
    items = d.items() if isinstance(d, dict) else enumerate(d)
    for k, v in items:
        if isinstance(v, (dict, list)) and v:
            if isinstance(v, list) and not all(isinstance(e, (dict, list)) for e in v):
                yield path + (k,)  # the list itself, then each element
            yield from leaves(v, path + (k,))
        else:
            yield path + (k,)


def replaced(raw, path, v):
    d = copy.deepcopy(raw)
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = v
    return d


def _load_dataset_with(folder, name, text):
    ds = folder / "ds"
    shutil.copytree(DEFAULT_DATASET, ds, ignore=shutil.ignore_patterns("gains"))
    (ds / name).write_text(text)
    load_dataset(ds)
    load_controller(ds)


FILES = {  # file -> how it is loaded: (folder, file name, text) -> None
    **{f"scenarios/{p.name}": lambda f, n, t: load_scenario(_write(f, n, t))
       for p in sorted((TABLES / "scenarios").glob("*.toml"))},
    "campaigns/stall-protection.toml": lambda f, n, t: load_campaign(_write(f, n, t)),
    "training/tecs-core.toml": lambda f, n, t: load_training_set(_write(f, n, t)),
    "uera/controller.toml": lambda f, n, t: load_controller(DEFAULT_DATASET, _write(f, n, t)),
    "uera/aircraft.toml": _load_dataset_with,
}


def _write(folder, name, text):
    path = folder / name
    path.write_text(text)
    return path


def _cases():
    for rel in FILES:
        raw = tomllib.loads((TABLES / rel).read_text())
        for path in leaves(raw):
            yield pytest.param(rel, path, id=f"{rel}:{'.'.join(map(str, path))}")


@pytest.mark.parametrize("rel,path", list(_cases()))
def test_a_value_of_the_wrong_kind_is_refused_by_name(tmp_path, rel, path):
    raw = tomllib.loads((TABLES / rel).read_text())
    for i, wrong in enumerate(WRONG):
        folder = tmp_path / str(i)
        folder.mkdir()
        try:
            FILES[rel](folder, Path(rel).name, toml_text(replaced(raw, path, wrong)))
        except HeraError as err:
            assert "\n" not in str(err) and Path(rel).name in str(err), (wrong, str(err))


def test_the_toml_writer_round_trips_every_file():
    for rel in FILES:
        raw = tomllib.loads((TABLES / rel).read_text())
        assert tomllib.loads(toml_text(raw)) == raw, rel
