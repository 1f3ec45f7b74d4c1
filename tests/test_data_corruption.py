"""Corrupted copies of the bundled dataset: every class gets a one-line DataError that names the
file and the key (aircraft.toml) or the line (CSV), never a traceback or a silent change.

Each case edits a private copy of tables/uera and names what the error must mention: the
file, and the key or the column and line.
"""

from __future__ import annotations

import math
import re
import shutil
import tomllib

import numpy as np
import pytest

from hera_sym import Aircraft, DataError
from hera_sym.model.data import (
    AIRCRAFT_SCHEMA,
    COLUMN_RANGES,
    DEFAULT_DATASET,
    OPTIONAL_KEYS,
    load_dataset,
)

TOML = "aircraft.toml"


# -- editing helpers -----------------------------------------------------------------------
def set_toml(folder, section, key, value):
    """Replace ``value`` of ``[section] key`` in aircraft.toml, keeping everything else."""
    path = folder / TOML
    text = path.read_text()
    pat = re.compile(rf"^({key}\s*=\s*\{{\s*value\s*=\s*)([^,]+)(,)", re.M)
    sect = text.index(f"[{section}]")
    m = pat.search(text, sect)
    assert m, (section, key)
    path.write_text(text[:m.start(2)] + repr(value) + text[m.end(2):])
    assert tomllib.loads(path.read_text())[section][key]["value"] == value


def map_column(folder, fname, column, fn, where=None):
    """Apply ``fn`` to column ``column`` (0-based) of every data row (or the rows where
    ``where(cells)`` is true) of a CSV table."""
    path = folder / fname
    lines = path.read_text().splitlines()
    for i in range(1, len(lines)):
        cells = lines[i].split(",")
        if where is None or where(cells):
            cells[column] = repr(fn(float(cells[column])))
            lines[i] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def column_max(folder, fname, column):
    lines = (folder / fname).read_text().splitlines()[1:]
    return max(float(ln.split(",")[column]) for ln in lines)


# -- the corruption classes ----------------------------------------------------------------
# id -> (edit(folder), file named in the error, strings the message must contain)
def _swap_elevator(f):
    set_toml(f, "limits", "max_elevator", -25.0)
    set_toml(f, "limits", "min_elevator", 20.0)


def _max_below_min_elevator(f):
    set_toml(f, "limits", "max_elevator", -30.0)


def _airspeed_breakpoint_1e30(f):
    last = column_max(f, "thrust.csv", 0)
    map_column(f, "thrust.csv", 0, lambda v: 1e30, where=lambda c: float(c[0]) == last)


def _power_breakpoint_1e30(f):
    last = column_max(f, "thrust.csv", 1)
    map_column(f, "thrust.csv", 1, lambda v: 1e30, where=lambda c: float(c[1]) == last)


def _thrust_times(k):
    return lambda f: map_column(f, "thrust.csv", 3, lambda v: k * v)


CASES = {
    # trailing edge down at -30 deg: refused by its own range now, before the order check
    "max_elevator_below_min": (_max_below_min_elevator, TOML, ["[limits] max_elevator", "-30"]),
    "elevator_limits_swapped": (_swap_elevator, TOML, ["[limits]", "elevator"]),
    "thrust_airspeed_breakpoint_1e30": (_airspeed_breakpoint_1e30, "thrust.csv",
                                        ["airspeed", "1e+30", "line"]),
    "thrust_power_breakpoint_1e30": (_power_breakpoint_1e30, "thrust.csv",
                                     ["shaft_power", "line"]),
    "thrust_x10": (_thrust_times(10.0), "thrust.csv", ["thrust", "line"]),
    "thrust_x2": (_thrust_times(2.0), "thrust.csv", ["thrust", "figure of merit", "line"]),
    "thrust_div10": (_thrust_times(0.1), "thrust.csv", ["thrust", "figure of merit", "line"]),
    "alpha_in_radians": (lambda f: map_column(f, "aero_lift.csv", 0, math.radians),
                         "aero_lift.csv", ["alpha", "line 1", "spans"]),
    "delta_e_in_radians": (lambda f: map_column(f, "aero_moment.csv", 1, math.radians),
                           "aero_moment.csv", ["delta_e", "line 1"]),
    "P_TE_max_in_kW": (lambda f: map_column(f, "power_thermal_max.csv", 2, lambda v: v / 1e3),
                       "power_thermal_max.csv", ["P_TE_max", "line"]),
    "P_TE_max_in_MW": (lambda f: map_column(f, "power_thermal_max.csv", 2, lambda v: v / 1e6),
                       "power_thermal_max.csv", ["P_TE_max", "line"]),
    "P_EM_max_x10": (lambda f: map_column(f, "power_electric_max.csv", 2, lambda v: 10 * v),
                     "power_electric_max.csv", ["P_EM_max", "electric_power"]),
    "altitude_in_km": (lambda f: map_column(f, "fuel_kerosene.csv", 1, lambda v: v / 1e3),
                       "fuel_kerosene.csv", ["altitude", "line 1"]),
    "airspeed_in_knots": (lambda f: map_column(f, "thrust.csv", 0, lambda v: v / 0.514444),
                          "thrust.csv", ["airspeed", "line"]),
    "kerosene_flow_in_kg_per_h": (lambda f: map_column(f, "fuel_kerosene.csv", 2,
                                                       lambda v: 3600 * v),
                                  "fuel_kerosene.csv", ["kerosene_flow", "line"]),
    "hydrogen_flow_x10": (lambda f: map_column(f, "fuel_hydrogen.csv", 1, lambda v: 10 * v),
                          "fuel_hydrogen.csv", ["hydrogen_flow", "line"]),
    "throttle_axis_in_percent": (lambda f: map_column(f, "hybridization.csv", 0,
                                                      lambda v: 100 * v),
                                 "hybridization.csv", ["throttle", "line"]),
    "lift_sign_flipped": (lambda f: map_column(f, "aero_lift.csv", 2, lambda v: -v),
                          "aero_lift.csv", ["dC_L/dalpha", "lift slope"]),
    "moment_sign_flipped": (lambda f: map_column(f, "aero_moment.csv", 2, lambda v: -v),
                            "aero_moment.csv", ["dC_M/dalpha", "pitch stiffness"]),
    "Phi_above_one": (lambda f: map_column(f, "hybridization.csv", 3, lambda v: 1.6 * v),
                      "hybridization.csv", ["Phi", "line", "full throttle"]),
    "Phi_in_percent": (lambda f: map_column(f, "hybridization.csv", 3, lambda v: 100 * v),
                       "hybridization.csv", ["Phi", "line"]),
    "units_not_a_count": (lambda f: set_toml(f, "propulsion", "units", 2.5), TOML,
                          ["[propulsion] units", "integer"]),
    "negative_thermal_idle_power": (lambda f: set_toml(f, "propulsion", "thermal_idle_power",
                                                       -1.2e5),
                                    TOML, ["[propulsion] thermal_idle_power"]),
    "idle_power_above_rating": (lambda f: set_toml(f, "propulsion", "thermal_idle_power",
                                                   1.5e6),
                                TOML, ["thermal_idle_power", "thermal_power_sl"]),
    "pitch_inertia_4.15e15": (lambda f: set_toml(f, "mass", "pitch_inertia_mtom", 4.15e15),
                              TOML, ["[mass] pitch_inertia_mtom"]),
    "pitch_inertia_x10": (lambda f: set_toml(f, "mass", "pitch_inertia_mtom", 4.15e6),
                          TOML, ["pitch_inertia_mtom", "length"]),
    "mean_chord_x10": (lambda f: set_toml(f, "geometry", "mean_chord", 21.76), TOML,
                       ["[geometry] mean_chord"]),
    "mean_chord_not_S_over_b": (lambda f: set_toml(f, "geometry", "mean_chord", 3.5), TOML,
                                ["mean_chord", "wing_area", "wing_span"]),
    "CM_q_positive": (lambda f: set_toml(f, "aero", "CM_q", 22.0), TOML, ["[aero] CM_q"]),
    "CM_alphadot_positive": (lambda f: set_toml(f, "aero", "CM_alphadot", 7.0), TOML,
                             ["[aero] CM_alphadot"]),
    "gearbox_efficiency_above_1": (lambda f: set_toml(f, "propulsion", "gearbox_efficiency",
                                                      1.2),
                                   TOML, ["[propulsion] gearbox_efficiency"]),
    "gearbox_efficiency_zero": (lambda f: set_toml(f, "propulsion", "gearbox_efficiency", 0.0),
                                TOML, ["[propulsion] gearbox_efficiency"]),
    "gearbox_efficiency_percent": (lambda f: set_toml(f, "propulsion", "gearbox_efficiency",
                                                      97.7),
                                   TOML, ["[propulsion] gearbox_efficiency"]),
    "default_fuel_negative": (lambda f: set_toml(f, "mass", "kerosene_default", -100.0), TOML,
                              ["[mass] kerosene_default"]),
    "default_fuel_above_tank": (lambda f: set_toml(f, "mass", "hydrogen_default", 900.0), TOML,
                                ["hydrogen_default", "hydrogen_capacity"]),
    "default_fuel_above_mtom": (lambda f: (set_toml(f, "mass", "kerosene_default", 5100.0),
                                           set_toml(f, "mass", "hydrogen_default", 800.0)),
                                TOML, ["kerosene_default", "mtom"]),
    "no_default_fuel": (lambda f: (set_toml(f, "mass", "kerosene_default", 0.0),
                                   set_toml(f, "mass", "hydrogen_default", 0.0)),
                        TOML, ["kerosene_default", "hydrogen_default"]),
    "thermal_power_in_kW": (lambda f: set_toml(f, "propulsion", "thermal_power_sl", 2100.0),
                            TOML, ["[propulsion] thermal_power_sl"]),
    "thermal_rating_not_the_table": (lambda f: set_toml(f, "propulsion", "thermal_power_sl",
                                                        4.2e6),
                                     "power_thermal_max.csv", ["thermal_power_sl", "P_TE_max"]),
    "mtom_in_lb": (lambda f: set_toml(f, "mass", "mtom", 60848.0), TOML, ["mtom", "wing_area"]),
    "propeller_diameter_in_feet": (lambda f: set_toml(f, "propulsion", "propeller_diameter",
                                                      12.9),
                                   TOML, ["[propulsion] propeller_diameter"]),
    "propeller_too_small_for_thrust": (lambda f: set_toml(f, "propulsion",
                                                          "propeller_diameter", 1.5),
                                       "thrust.csv", ["propeller_diameter", "figure of merit"]),
    "mach_limit_in_percent": (lambda f: set_toml(f, "limits", "max_operating_mach", 55.0), TOML,
                              ["[limits] max_operating_mach"]),
    "vmo_in_knots": (lambda f: set_toml(f, "limits", "max_operating_cas", 250.0 / 0.514444 * 1.0),
                     TOML, ["[limits] max_operating_cas"]),
    "elevator_limit_beyond_data": (lambda f: set_toml(f, "limits", "max_elevator", 30.0), TOML,
                                   ["max_elevator", "delta_e"]),
    "elevator_time_constant_in_ms": (lambda f: set_toml(f, "actuators",
                                                        "elevator_time_constant", 80.0),
                                     TOML, ["[actuators] elevator_time_constant"]),
    # slips that loaded (found by a review): the elevator limits in radians under "deg" (V_S
    # read 118.9 m/s instead of about 70), its rate in rad/s under "deg/s", V_MO's number in
    # knots under "m/s" (250: no overspeed advisory any more)
    "elevator_limits_in_radians": (lambda f: (set_toml(f, "limits", "max_elevator", 0.349),
                                              set_toml(f, "limits", "min_elevator", -0.436)),
                                   TOML, ["[limits] max_elevator", "0.349"]),
    "elevator_rate_in_rad_per_s": (lambda f: set_toml(f, "actuators", "elevator_rate_limit",
                                                      0.7),
                                   TOML, ["[actuators] elevator_rate_limit"]),
    "vmo_knots_number_in_mps": (lambda f: set_toml(f, "limits", "max_operating_cas", 250.0),
                                TOML, ["max_operating_cas / (max_operating_mach * a_0)",
                                       "knots"]),
}


@pytest.fixture
def folder(tmp_path):
    dst = tmp_path / "uera_corrupt"
    shutil.copytree(DEFAULT_DATASET, dst)
    return dst


@pytest.mark.parametrize("case", list(CASES))
def test_corruption_gets_a_named_one_line_error(folder, case):
    edit, fname, needles = CASES[case]
    edit(folder)
    with pytest.raises(DataError) as info:
        Aircraft.load(folder)  # the path a user takes (hera --dataset)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(folder / fname) in msg, msg
    for s in needles:
        assert s in msg, (s, msg)


def test_utf8_byte_order_mark_is_accepted(folder):
    for name in (TOML, "aero_lift.csv", "thrust.csv"):
        path = folder / name
        path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    ds = load_dataset(folder)
    ref = load_dataset()
    assert ds.const == ref.const
    assert np.array_equal(ds.tables["CL"].values, ref.tables["CL"].values)
    assert np.array_equal(ds.tables["thrust"].values, ref.tables["thrust"].values)


def test_crlf_line_endings_are_accepted(folder):
    path = folder / "aero_drag.csv"
    path.write_bytes(path.read_bytes().replace(b"\n", b"\r\n"))
    assert np.array_equal(load_dataset(folder).tables["CD"].values,
                          load_dataset().tables["CD"].values)


def test_bundled_dataset_is_inside_every_range():
    """Control: the unmodified data pass every plausibility range (with margin, so the
    ranges are not tuned to the bundled values' last digit)."""
    ds = load_dataset()
    for section, keys in AIRCRAFT_SCHEMA.items():
        for key, rng in keys.items():
            if (section, key) in OPTIONAL_KEYS and key not in ds.const[section]:
                continue
            assert rng.contains(ds.const[section][key]), (section, key)
    for tab in ds.tables.values():
        for name, axis in zip(tab.axis_names, tab.axes, strict=True):
            assert np.all(COLUMN_RANGES[name].contains(axis))
        assert np.all(COLUMN_RANGES[tab.value_name].contains(tab.values))


@pytest.mark.parametrize(("section", "key", "value"), [
    ("propulsion", "units", 4), ("propulsion", "gearbox_efficiency", 1.0),
    ("aero", "CM_alphadot", 0.0), ("geometry", "mean_chord", 2.4),
    ("propulsion", "thermal_idle_power", 0.0), ("mass", "pitch_inertia_mtom", 6.0e5),
])
def test_plausible_other_values_still_load(folder, section, key, value):
    """Another regional turboprop's values (a four-engine layout, an ideal gearbox, no
    alpha-dot moment, a tapered wing's MAC, no idle offtake, a longer fuselage's inertia)
    load: the ranges refuse wrong units, not other aircraft."""
    set_toml(folder, section, key, value)
    assert load_dataset(folder).const[section][key] == value
