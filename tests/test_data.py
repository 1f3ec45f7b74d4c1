"""Dataset loading and validation: every class of bad file gets a DataError that names the
file and the line (CSV) or the key (TOML)."""

from __future__ import annotations

import json
import re
import shutil
import tomllib

import numpy as np
import pytest

from hera_sym import Aircraft, DataError
from hera_sym.model.data import DEFAULT_DATASET, TABLE_SCHEMA, load_dataset


# -- helpers -------------------------------------------------------------------------------
@pytest.fixture
def dataset_copy(tmp_path):
    """A private copy of tables/uera (a fresh path per test, so no load cache is shared)."""
    dst = tmp_path / "uera_copy"
    shutil.copytree(DEFAULT_DATASET, dst)
    return dst


def read_lines(path):
    return path.read_text().splitlines()


def write_lines(path, lines):
    path.write_text("\n".join(lines) + "\n")


def set_cell(path, line_no, column, text):
    """Replace the cell of 1-based ``line_no`` in ``column`` (0-based) by ``text``."""
    lines = read_lines(path)
    cells = lines[line_no - 1].split(",")
    cells[column] = text
    lines[line_no - 1] = ",".join(cells)
    write_lines(path, lines)


def read_toml(folder):
    return tomllib.loads((folder / "aircraft.toml").read_text())


def write_toml(folder, data):
    """Write {section: {key: {value, unit}}} back as TOML inline tables."""
    out = []
    for section, keys in data.items():
        out.append(f"[{section}]")
        for key, entry in keys.items():
            fields = ", ".join(f"{k} = {json.dumps(v)}" for k, v in entry.items())
            out.append(f"{key} = {{ {fields} }}")
        out.append("")
    (folder / "aircraft.toml").write_text("\n".join(out))


def load_error(folder, via_aircraft=False):
    with pytest.raises(DataError) as info:
        if via_aircraft:
            Aircraft.load(folder)
        else:
            load_dataset(folder)
    msg = str(info.value)
    assert "\n" not in msg  # one line for the user
    return msg


def assert_names_file_and_line(msg, path, line=None):
    """The message names ``path`` and a line: any line, the line ``line``, or one of the
    lines in the tuple ``line``."""
    assert str(path) in msg
    if line is None:
        assert re.search(r"line \d+", msg), msg
    else:
        lines = line if isinstance(line, tuple) else (line,)
        assert any(re.search(rf"line {n}\b", msg) for n in lines), msg


# -- the good dataset ----------------------------------------------------------------------
def test_bundled_dataset_loads(ac):
    ds = load_dataset()
    assert set(ds.tables) == set(TABLE_SCHEMA)
    for tab in ds.tables.values():
        assert tab.values.shape == tuple(len(a) for a in tab.axes)
        for a in tab.axes:
            assert np.all(np.diff(a) > 0)
        assert np.all(np.isfinite(tab.values))
    assert ds.const["geometry"]["wing_area"] == pytest.approx(65.6)
    assert ds.const["mass"]["mtom"] == pytest.approx(27600.0)
    assert ac.mtom == ds.const["mass"]["mtom"]


def test_unmodified_copy_loads(dataset_copy):
    ds = load_dataset(dataset_copy)
    ref = load_dataset()
    assert ds.const == ref.const
    for name, tab in ref.tables.items():
        assert np.array_equal(ds.tables[name].values, tab.values)


def test_missing_folder(tmp_path):
    msg = load_error(tmp_path / "nowhere")
    assert str(tmp_path / "nowhere") in msg


def test_missing_table_file(dataset_copy):
    (dataset_copy / "thrust.csv").unlink()
    msg = load_error(dataset_copy)
    assert str(dataset_copy / "thrust.csv") in msg


# -- CSV tables: one test per failure class ------------------------------------------------
def test_missing_column(dataset_copy):
    path = dataset_copy / "aero_lift.csv"
    lines = read_lines(path)
    write_lines(path, [",".join(c for k, c in enumerate(ln.split(",")) if k != 1)
                       for ln in lines])  # drop the delta_e column everywhere
    msg = load_error(dataset_copy)
    assert_names_file_and_line(msg, path, 1)
    assert "delta_e" in msg


def test_wrong_unit_in_header(dataset_copy):
    path = dataset_copy / "thrust.csv"
    lines = read_lines(path)
    lines[0] = lines[0].replace("airspeed [m/s]", "airspeed [kt]")
    write_lines(path, lines)
    msg = load_error(dataset_copy)
    assert_names_file_and_line(msg, path, 1)
    assert "kt" in msg and "m/s" in msg


def test_nan_value(dataset_copy):
    path = dataset_copy / "aero_drag.csv"
    set_cell(path, 10, 2, "nan")
    msg = load_error(dataset_copy)
    assert_names_file_and_line(msg, path, 10)
    assert "C_D" in msg


def test_non_monotonic_breakpoint_1d(dataset_copy):
    path = dataset_copy / "fuel_hydrogen.csv"
    lines = read_lines(path)
    lines[4], lines[5] = lines[5], lines[4]  # swap lines 5 and 6
    write_lines(path, lines)
    msg = load_error(dataset_copy)
    assert_names_file_and_line(msg, path, (5, 6))
    assert "electric_power" in msg


def test_non_monotonic_breakpoint_2d(dataset_copy):
    path = dataset_copy / "aero_moment.csv"
    lines = read_lines(path)
    alphas = [ln.split(",")[0] for ln in lines[1:]]
    n_de = alphas.count(alphas[0])
    # swap the first two alpha blocks: alpha runs -19, -20, -18, ...
    lines[1:1 + 2 * n_de] = lines[1 + n_de:1 + 2 * n_de] + lines[1:1 + n_de]
    write_lines(path, lines)
    msg = load_error(dataset_copy)
    assert_names_file_and_line(msg, path, (2, 2 + n_de))  # first line of either block
    assert "alpha" in msg


def test_repeated_breakpoint(dataset_copy):
    path = dataset_copy / "aero_lift.csv"
    lines = read_lines(path)
    de_line2 = lines[1].split(",")[1]
    set_cell(path, 3, 1, de_line2)  # line 3 repeats line 2's delta_e
    msg = load_error(dataset_copy)
    # the offending line is line 3 (not a later line where a breakpoint first shows up)
    assert_names_file_and_line(msg, path, 3)


@pytest.mark.parametrize("how", ["missing_row", "duplicated_row"])
def test_missing_or_duplicated_grid_point(dataset_copy, how):
    path = dataset_copy / "aero_lift.csv"
    lines = read_lines(path)
    if how == "missing_row":
        del lines[99]  # line 100 removed
    else:
        lines.insert(100, lines[99])  # line 100 repeated
    write_lines(path, lines)
    msg = load_error(dataset_copy)
    # DESIGN: the error names the file *and the line*
    assert_names_file_and_line(msg, path)


def test_wrong_number_of_values_in_row(dataset_copy):
    path = dataset_copy / "power_thermal_max.csv"
    lines = read_lines(path)
    lines[6] += ",1.0"
    write_lines(path, lines)
    msg = load_error(dataset_copy)
    assert_names_file_and_line(msg, path, 7)
    assert "4" in msg and "3" in msg


def test_short_row(dataset_copy):
    path = dataset_copy / "hybridization.csv"
    lines = read_lines(path)
    lines[11] = ",".join(lines[11].split(",")[:-1])
    write_lines(path, lines)
    msg = load_error(dataset_copy)
    assert_names_file_and_line(msg, path, 12)


def test_non_numeric_cell(dataset_copy):
    path = dataset_copy / "hybridization.csv"
    set_cell(path, 20, 3, "abc")
    msg = load_error(dataset_copy)
    assert_names_file_and_line(msg, path, 20)
    assert "abc" in msg


def test_bad_table_through_aircraft_load(dataset_copy):
    path = dataset_copy / "fuel_kerosene.csv"
    set_cell(path, 5, 2, "inf")
    msg = load_error(dataset_copy, via_aircraft=True)
    assert_names_file_and_line(msg, path, 5)


# -- aircraft.toml: one test per failure class ---------------------------------------------
def test_unknown_toml_key(dataset_copy):
    data = read_toml(dataset_copy)
    data["geometry"]["wing_sweep"] = {"value": 25.0, "unit": "deg"}
    write_toml(dataset_copy, data)
    msg = load_error(dataset_copy)
    assert str(dataset_copy / "aircraft.toml") in msg
    assert "[geometry]" in msg and "wing_sweep" in msg


def test_unknown_toml_section(dataset_copy):
    data = read_toml(dataset_copy)
    data["landing_gear"] = {"track": {"value": 8.0, "unit": "m"}}
    write_toml(dataset_copy, data)
    msg = load_error(dataset_copy)
    assert str(dataset_copy / "aircraft.toml") in msg and "landing_gear" in msg


def test_missing_toml_key(dataset_copy):
    data = read_toml(dataset_copy)
    del data["geometry"]["wing_area"]
    write_toml(dataset_copy, data)
    msg = load_error(dataset_copy)
    assert str(dataset_copy / "aircraft.toml") in msg
    assert "wing_area" in msg and "missing" in msg


def test_wrong_toml_unit(dataset_copy):
    data = read_toml(dataset_copy)
    data["mass"]["mtom"]["unit"] = "lb"
    write_toml(dataset_copy, data)
    msg = load_error(dataset_copy)
    assert str(dataset_copy / "aircraft.toml") in msg
    assert "mtom" in msg and "'lb'" in msg and "'kg'" in msg


@pytest.mark.parametrize(("section", "key", "value"),
                         [("geometry", "wing_area", 0.0), ("mass", "pitch_inertia_mtom", -4e5)])
def test_non_positive_toml_value(dataset_copy, section, key, value):
    data = read_toml(dataset_copy)
    data[section][key]["value"] = value
    write_toml(dataset_copy, data)
    msg = load_error(dataset_copy)
    assert str(dataset_copy / "aircraft.toml") in msg
    assert f"[{section}] {key}: value {value:g}" in msg and "plausible range" in msg


def test_non_numeric_toml_value(dataset_copy):
    data = read_toml(dataset_copy)
    data["aero"]["CM_q"]["value"] = "minus twenty-two"
    write_toml(dataset_copy, data)
    msg = load_error(dataset_copy)
    assert str(dataset_copy / "aircraft.toml") in msg and "CM_q" in msg


def test_zero_fuel_mass_above_mtom(dataset_copy):
    data = read_toml(dataset_copy)
    data["mass"]["zero_fuel_mass"]["value"] = 30000.0
    write_toml(dataset_copy, data)
    msg = load_error(dataset_copy)
    assert "zero_fuel_mass" in msg and "mtom" in msg


def test_rewritten_toml_roundtrip(dataset_copy):
    """Control for the TOML tests: rewriting the file unchanged keeps it valid."""
    write_toml(dataset_copy, read_toml(dataset_copy))
    assert load_dataset(dataset_copy).const == load_dataset().const


def test_implausible_value_is_refused(tmp_path):
    folder = tmp_path / "uera_big"
    shutil.copytree(DEFAULT_DATASET, folder)
    path = folder / "hybridization.csv"
    lines = path.read_text().splitlines()
    cells = lines[40].split(",")
    cells[-1] = "1e300"
    lines[40] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError) as info:
        load_dataset(folder)
    msg = str(info.value)
    assert "hybridization.csv" in msg and "plausible range" in msg and "Phi" in msg


def test_non_utf8_file_is_refused(tmp_path):
    folder = tmp_path / "uera_bin"
    shutil.copytree(DEFAULT_DATASET, folder)
    (folder / "aircraft.toml").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(DataError) as info:
        load_dataset(folder)
    assert "aircraft.toml" in str(info.value) and "UTF-8" in str(info.value)
