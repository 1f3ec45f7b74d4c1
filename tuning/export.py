"""Write and read the gain tables: project CSV tables, per-point records, MATLAB and JSBSim.

Files written to the gains folder (default ``<dataset>/gains``):

``K_thetaP.csv`` ... ``K_dTI.csv``
    One long-format table per gain in the dataset format (``tables/README.md``): header
    ``airspeed [m/s],altitude [m],K_thetaP [-]``, one row per point of the full (V, h) grid,
    airspeed varying slowest; every value finite (filled points included). Read them with
    ``hera_sym.data.load_table(path, [("airspeed", "m/s"), ("altitude", "m")],
    ("K_thetaP", "-"))``.
``records.json``
    Every grid point: status (designed / failed / outside) and reason, trim, plant poles and
    zeros, designed and tabulated gains, closed-loop poles, margins, step metrics and
    pass/fail; plus the design specification, the grid and the fill rule.
``gains.mat`` (``scipy.io.savemat``, MATLAB 5 format)
    For Simulink 2-D Lookup Table blocks: ``speeds_mps`` (1 x nV, Breakpoints 1),
    ``altitudes_m`` (1 x nh, Breakpoints 2) and one nV x nh matrix per gain with **rows =
    first breakpoint (airspeed), columns = second breakpoint (altitude)**, i.e. set the block's
    Table data to ``K_thetaP``, Breakpoints 1 to ``speeds_mps`` and Breakpoints 2 to
    ``altitudes_m``, with the block inputs u1 = V [m/s] and u2 = h [m]. Also ``designed``
    (nV x nh, 1 where the point was designed, 0 where filled), ``mass_kg``, ``units``
    (struct of unit strings) and ``layout`` (this description).
``gains_jsbsim.xml``
    A JSBSim ``<system>`` with one ``<fcs_function name="fcs/hera/K_...">`` per gain, each a 2-D
    ``<table>`` with ``<independentVar lookup="row">velocities/vt-fps</independentVar>`` and
    ``<independentVar lookup="column">position/h-sl-ft</independentVar>``. JSBSim works in
    English units, so the breakpoints are in ft/s and ft and the throttle gains per lbf
    (K_dTP [1/lbf], K_dTI [1/(lbf*s)]); the pitch gains are per radian as in the CSV tables.
    JSBSim interpolates linearly and holds the edge values outside the table.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hera_sym.data import json_safe, write_table
from tuning.spec import GAIN_DESCRIPTIONS, GAIN_NAMES, GAIN_UNITS

TABLE_AXES = [("airspeed", "m/s"), ("altitude", "m")]
RECORDS_FILE = "records.json"
MAT_FILE = "gains.mat"
JSBSIM_FILE = "gains_jsbsim.xml"
FT = 0.3048  # [m]
LBF = 4.4482216152605  # [N]
# JSBSim unit conversion of each gain: value_jsbsim = value_si * factor
JSBSIM_FACTORS = {"K_thetaP": 1.0, "K_thetaI": 1.0, "K_thetaD": 1.0, "K_dTP": LBF, "K_dTI": LBF}
JSBSIM_UNITS = {"K_thetaP": "rad/rad", "K_thetaI": "1/s", "K_thetaD": "s", "K_dTP": "1/lbf",
                "K_dTI": "1/(lbf*s)"}
JSBSIM_ROW = "velocities/vt-fps"
JSBSIM_COLUMN = "position/h-sl-ft"
MAT_LAYOUT = ("2-D lookup tables over (airspeed V [m/s], altitude h [m]): rows = first "
              "breakpoint speeds_mps, columns = second breakpoint altitudes_m (Simulink 2-D "
              "Lookup Table: Table data = K_*, Breakpoints 1 = speeds_mps, Breakpoints 2 = "
              "altitudes_m, u1 = V, u2 = h). Units in the struct 'units'.")


def write_csv(path, speeds, altitudes, name, values):
    """One gain table in the long dataset format (airspeed slowest), 12 significant digits
    (the numbers every check uses, see ``tuning.grid``)."""
    return write_table(path, TABLE_AXES, (name, GAIN_UNITS[name]), [speeds, altitudes],
                       values, digits=12)


def _clean(obj):
    """JSON-safe copy with floats at 8 significant digits (records.json)."""
    return json_safe(obj, digits=8)


def write_records(path, result):
    """``records.json`` of a :class:`tuning.grid.GridResult`."""
    doc = {
        "format": "hera gain-schedule records, version 1",
        "description": "Inner-loop gains designed by tuning (hera gains). Gains: "
                       + "; ".join(f"{n} [{GAIN_UNITS[n]}]: {GAIN_DESCRIPTIONS[n]}"
                                   for n in GAIN_NAMES),
        "mass_kg": result.mass_kg,
        "dataset_sha256": result.dataset_sha256,
        "grid": {"speeds_mps": list(result.speeds_mps), "altitudes_m": list(result.altitudes_m)},
        "spec": result.spec.as_dict(),
        "smoothing_weight": result.smoothing_weight,
        "fill_rule": "gains of points that are outside the envelope or missed the target are "
                     "filled, and designed gains regularized, by the thin-plate penalized "
                     "least squares in log space of tuning.smoothing",
        "summary": {k: v for k, v in result.summary().items() if k != "files"},
    }
    # readable header, then one compact line per grid point (diff-friendly, a third the size)
    head = json.dumps(_clean(doc), indent=1, allow_nan=False)
    pts = ",\n".join("  " + json.dumps(_clean(r), allow_nan=False, separators=(",", ":"))
                     for r in result.records)
    Path(path).write_text(head[:-2] + ',\n "points": [\n' + pts + "\n ]\n}\n")
    return Path(path)


def write_mat(path, result):
    """``gains.mat`` for Simulink 2-D Lookup Table blocks (module docstring)."""
    from scipy.io import savemat

    data = {n: np.asarray(result.gains[n], float) for n in GAIN_NAMES}
    data.update(
        speeds_mps=np.asarray(result.speeds_mps, float)[None, :],
        altitudes_m=np.asarray(result.altitudes_m, float)[None, :],
        designed=(np.asarray(result.status) == "designed").astype(float),
        mass_kg=float(result.mass_kg),
        units={**{n: GAIN_UNITS[n] for n in GAIN_NAMES}, "speeds_mps": "m/s",
               "altitudes_m": "m"},
        layout=MAT_LAYOUT,
    )
    savemat(str(path), data, oned_as="row")
    return Path(path)


def jsbsim_xml(speeds, altitudes, gains, mass_kg):
    """Text of the JSBSim system file (module docstring)."""
    rows_fps = np.asarray(speeds, float) / FT
    cols_ft = np.asarray(altitudes, float) / FT
    out = ['<?xml version="1.0" encoding="utf-8"?>',
           "<!--",
           "  hera scheduled inner-loop gains (tuning, hera gains), design mass "
           f"{mass_kg:g} kg.",
           f"  Rows: true airspeed {JSBSIM_ROW} [ft/s]; columns: altitude {JSBSIM_COLUMN} [ft].",
           "  Control laws (errors are actual - commanded, delta_e > 0 trailing edge down):",
           "    delta_e [rad] = K_thetaP (theta - theta_c) + K_thetaI int(theta - theta_c) dt"
           " + K_thetaD q",
           "    delta_T [-]   = K_dTP (T_c - T) + K_dTI int(T_c - T) dt   (T in lbf here)",
           "-->",
           '<system name="hera-inner-loop-gains">',
           '  <channel name="gain-schedule">']
    head = " " * 20 + "".join(f"{c:14.6f}" for c in cols_ft)
    for n in GAIN_NAMES:
        f = JSBSIM_FACTORS[n]
        out += [f'    <fcs_function name="fcs/hera/{n}">',
                f"      <description>{GAIN_DESCRIPTIONS[n]}; unit {JSBSIM_UNITS[n]}"
                "</description>",
                "      <function>",
                "        <table>",
                f'          <independentVar lookup="row">{JSBSIM_ROW}</independentVar>',
                f'          <independentVar lookup="column">{JSBSIM_COLUMN}</independentVar>',
                "          <tableData>",
                head]
        vals = np.asarray(gains[n], float) * f
        for i, r in enumerate(rows_fps):
            out.append(f"{r:20.6f}" + "".join(f" {v:13.7e}" for v in vals[i]))
        out += ["          </tableData>", "        </table>", "      </function>",
                "    </fcs_function>"]
    out += ["  </channel>", "</system>", ""]
    return "\n".join(out)


def write_jsbsim(path, result):
    """``gains_jsbsim.xml`` of a :class:`tuning.grid.GridResult`."""
    Path(path).write_text(jsbsim_xml(result.speeds_mps, result.altitudes_m, result.gains,
                                     result.mass_kg))
    return Path(path)


def read_jsbsim(path):
    """Parse a JSBSim gain file back to SI: ``{name: (speeds [m/s], altitudes [m], values
    [SI, rows = speeds])}``."""
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    out = {}
    for fn in root.iter("fcs_function"):
        name = fn.get("name").rsplit("/", 1)[-1]
        table = fn.find("function/table")
        lookups = {iv.get("lookup"): iv.text.strip() for iv in table.findall("independentVar")}
        if lookups != {"row": JSBSIM_ROW, "column": JSBSIM_COLUMN}:
            raise ValueError(f"{path}: {name}: unexpected independent variables {lookups}")
        lines = [ln.split() for ln in table.find("tableData").text.strip().splitlines()]
        cols = np.array([float(c) for c in lines[0]]) * FT
        body = np.array([[float(c) for c in ln] for ln in lines[1:]])
        out[name] = (body[:, 0] * FT, cols, body[:, 1:] / JSBSIM_FACTORS.get(name, 1.0))
    return out


def write_all(result, folder):
    """Write every file of the module docstring to ``folder``; returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files = [write_csv(folder / f"{n}.csv", result.speeds_mps, result.altitudes_m, n,
                       result.gains[n]) for n in GAIN_NAMES]
    files.append(write_mat(folder / MAT_FILE, result))
    files.append(write_jsbsim(folder / JSBSIM_FILE, result))
    result.files = files + [folder / RECORDS_FILE]
    write_records(folder / RECORDS_FILE, result)
    return result.files
