"""Write a gain set: project CSV tables, per-point records, MATLAB, JSBSim and a README.

The schema (file names, axes, units, set id) is :mod:`hera_sym.control.gain_schedule`, which also
reads the set back; this module only writes. :func:`write_all` writes every file into a
temporary folder beside the target and then puts the finished set in its place
(:func:`hera_sym.core.outputs.staged_folder`): a kill at any moment leaves the old set or the new
one. Writing the same result twice gives the same bytes (no wall-clock data, no timestamp in
the ``.mat`` header).

Files of a gain set (the folder named by ``hera-sym gains --out``):

``K_thetaP.csv`` ... ``K_dTI.csv``
    One long-format table per gain in the dataset format (``tables/README.md``): header
    ``airspeed [m/s],altitude [m],K_thetaP [-]``, one row per point of the full (V, h) grid,
    airspeed varying slowest; every value finite (filled points included). Read them with
    ``hera_sym.model.data.load_table(path, [("airspeed", "m/s"), ("altitude", "m")],
    ("K_thetaP", "-"))``.
``records.json``
    Every grid point: status (designed / failed / outside) and reason, trim, plant poles and
    zeros, designed and tabulated gains, closed-loop poles, margins, step metrics and
    pass/fail; plus the design specification, the grid, the fill rule, the fingerprint of the
    aircraft data, the set id and the SHA-256 of every other file of the set.
``gains.mat`` (``scipy.io.savemat``, MATLAB 5 format)
    For Simulink 2-D Lookup Table blocks: ``speeds_mps`` (1 x nV, Breakpoints 1),
    ``altitudes_m`` (1 x nh, Breakpoints 2) and one nV x nh matrix per gain with **rows =
    first breakpoint (airspeed), columns = second breakpoint (altitude)**, i.e. set the block's
    Table data to ``K_thetaP``, Breakpoints 1 to ``speeds_mps`` and Breakpoints 2 to
    ``altitudes_m``, with the block inputs u1 = V [m/s] and u2 = h [m]. Also ``designed``
    (nV x nh, 1 where the point was designed, 0 where filled), ``mass_kg``, ``units``
    (struct of unit strings), ``layout`` (this description) and ``set_id``. The 116-byte
    text header names the writer and the set instead of a creation time.
``gains_jsbsim.xml``
    A JSBSim ``<system>`` with one ``<fcs_function name="fcs/hera/K_...">`` per gain, each a 2-D
    ``<table>`` with ``<independentVar lookup="row">velocities/vt-fps</independentVar>`` and
    ``<independentVar lookup="column">position/h-sl-ft</independentVar>``. JSBSim works in
    English units, so the breakpoints are in ft/s and ft and the throttle gains per lbf
    (K_dTP [1/lbf], K_dTI [1/(lbf*s)]); the pitch gains are per radian as in the CSV tables.
    JSBSim interpolates linearly and holds the edge values outside the table.
``README.md``
    What the files are, the control laws, the grid, the design mass and the set id.
"""

from __future__ import annotations

import io
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from hera_sym.control.gain_schedule import (
    GAIN_DESCRIPTIONS,
    GAIN_FILES,
    GAIN_NAMES,
    GAIN_UNITS,
    JSBSIM_FILE,
    MAT_FILE,
    README_FILE,
    RECORDS_FILE,
    RECORDS_FORMAT,
    TABLE_AXES,
    file_sha256,
    gain_set_id,
)
from hera_sym.core.outputs import staged_folder
from hera_sym.model.data import json_safe, write_table
from hera_sym.model.plant import PARAMS

OWNER = "hera-sym gains"  # the command that writes gain sets (the folders' manifest)

RECORD_DIGITS = 8  # significant digits of the floats of records.json
# keys of a GridResult summary and of a point's design that depend on the run, not the design
RUN_KEYS = ("elapsed_s", "jobs", "files")
RUN_DESIGN_KEYS = ("time_s",)
MAT_HEADER_BYTES = 116  # the text part of a MATLAB 5 header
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
    (the numbers every check uses, see ``hera_gains.grid``)."""
    return write_table(path, TABLE_AXES, (name, GAIN_UNITS[name]), [speeds, altitudes],
                       values, digits=12)


def _clean(obj):
    """JSON-safe copy with floats at RECORD_DIGITS significant digits (records.json)."""
    return json_safe(obj, digits=RECORD_DIGITS)


def _point(rec):
    """A point record without its wall-clock data."""
    if "design" not in rec:
        return rec
    design = {k: v for k, v in rec["design"].items() if k not in RUN_DESIGN_KEYS}
    return {**rec, "design": design}


def write_records(path, result, set_id, files):
    """``records.json`` of a :class:`hera_gains.grid.GridResult`.

    Parameters
    ----------
    path : output file
    result : hera_gains.grid.GridResult
    set_id : :func:`hera_sym.control.gain_schedule.gain_set_id` of the CSV tables written with it
    files : {file name: SHA-256} of the other files of the set
    """
    doc = {
        "format": RECORDS_FORMAT,
        "set_id": set_id,
        "files": dict(sorted(files.items())),
        "description": "Inner-loop gains designed by hera_gains (hera-sym gains). Gains: "
                       + "; ".join(f"{n} [{GAIN_UNITS[n]}]: {GAIN_DESCRIPTIONS[n]}"
                                   for n in GAIN_NAMES),
        "mass_kg": result.mass_kg,
        "dataset_sha256": result.dataset_sha256,
        "grid": {"speeds_mps": list(result.speeds_mps), "altitudes_m": list(result.altitudes_m)},
        "spec": result.spec.as_dict(),
        "smoothing_weight": result.smoothing_weight,
        "fill_rule": "gains of points that are outside the envelope or missed the target are "
                     "filled, and designed gains regularized, by the thin-plate penalized "
                     "least squares in log space of hera_gains.smoothing",
        "summary": {k: v for k, v in result.summary().items() if k not in RUN_KEYS},
    }
    if result.params is not None:  # a design's set (hera-sym study): the aircraft it belongs to
        doc["design_parameters"] = dict(zip(PARAMS.names, result.params, strict=True))
    # readable header, then one compact line per grid point (diff-friendly, a third the size)
    head = json.dumps(_clean(doc), indent=1, allow_nan=False)
    pts = ",\n".join("  " + json.dumps(_clean(_point(r)), allow_nan=False,
                                       separators=(",", ":"))
                     for r in result.records)
    Path(path).write_text(head[:-2] + ',\n "points": [\n' + pts + "\n ]\n}\n")
    return Path(path)


def write_mat(path, result, set_id=""):
    """``gains.mat`` for Simulink 2-D Lookup Table blocks (module docstring).

    ``scipy.io.savemat`` puts its creation time into the 116-byte text header; the header is
    replaced by a fixed text naming the writer and ``set_id``, so the bytes depend on the
    data only.
    """
    from scipy.io import savemat  # heavy import: scipy

    data = {n: np.asarray(result.gains[n], float) for n in GAIN_NAMES}
    data.update(
        speeds_mps=np.asarray(result.speeds_mps, float)[None, :],
        altitudes_m=np.asarray(result.altitudes_m, float)[None, :],
        designed=(np.asarray(result.status) == "designed").astype(float),
        mass_kg=float(result.mass_kg),
        units={**{n: GAIN_UNITS[n] for n in GAIN_NAMES}, "speeds_mps": "m/s",
               "altitudes_m": "m"},
        layout=MAT_LAYOUT,
        set_id=set_id,
    )
    buf = io.BytesIO()
    savemat(buf, data, oned_as="row")
    raw = bytearray(buf.getvalue())
    text = (f"MATLAB 5.0 MAT-file, written by hera-sym gains (hera_gains.export), gain set "
            f"{set_id[:16]}").encode("ascii")
    raw[:MAT_HEADER_BYTES] = text[:MAT_HEADER_BYTES].ljust(MAT_HEADER_BYTES, b" ")
    Path(path).write_bytes(bytes(raw))
    return Path(path)


def jsbsim_xml(speeds, altitudes, gains, mass_kg, set_id=""):
    """Text of the JSBSim system file (module docstring)."""
    rows_fps = np.asarray(speeds, float) / FT
    cols_ft = np.asarray(altitudes, float) / FT
    out = ['<?xml version="1.0" encoding="utf-8"?>',
           "<!--",
           "  hera-sym scheduled inner-loop gains (hera_gains, hera-sym gains), design mass "
           f"{mass_kg:g} kg, gain set {set_id}.",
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


def write_jsbsim(path, result, set_id=""):
    """``gains_jsbsim.xml`` of a :class:`hera_gains.grid.GridResult`."""
    Path(path).write_text(jsbsim_xml(result.speeds_mps, result.altitudes_m, result.gains,
                                     result.mass_kg, set_id))
    return Path(path)


def readme_text(result, set_id):
    """Text of the set's ``README.md``: the files, the control laws, grid, mass, set id."""
    v, h = np.asarray(result.speeds_mps), np.asarray(result.altitudes_m)
    rows = "\n".join(f"| `{GAIN_FILES[n]}` | {GAIN_DESCRIPTIONS[n]} [{GAIN_UNITS[n]}] |"
                     for n in GAIN_NAMES)
    others = [
        (RECORDS_FILE, "per grid point: status and reason, trim, plant poles and zeros, designed "
                       "and tabulated gains, closed-loop poles, margins, step metrics, "
                       "pass/fail; the design specification, the fill rule, the set id and the "
                       "SHA-256 of the other files"),
        (MAT_FILE, "Simulink 2-D Lookup Table data: `speeds_mps` (Breakpoints 1), "
                   "`altitudes_m` (Breakpoints 2), one matrix per gain with rows = airspeed, "
                   "columns = altitude; `designed`, `mass_kg`, `units`, `layout`, `set_id`"),
        (JSBSIM_FILE, f"JSBSim `<system>`: one `<fcs_function>` with a 2-D `<table>` per gain; "
                      f"rows `{JSBSIM_ROW}` [ft/s], columns `{JSBSIM_COLUMN}` [ft], throttle "
                      "gains per lbf"),
    ]
    other_rows = "\n".join(f"| `{name}` | {text} |" for name, text in others)
    return f"""# Scheduled inner-loop gains

Written by `hera-sym gains` (package `hera_gains`): {len(v)} airspeeds {v[0]:g} to {v[-1]:g} m/s x
{len(h)} altitudes {h[0]:g} to {h[-1]:g} m, design mass {result.mass_kg:g} kg. Every file of
this folder belongs to gain set `{set_id}` (the SHA-256 of the five CSV tables);
`hera_sym.control.gain_schedule` refuses a folder whose files do not match `records.json`, and
`hera_sym.control.gain_schedule.stale_reason()` says when the aircraft data changed since. The
committed set of the bundled dataset is regenerated by `make tables` (or
`hera-sym gains --out tables/uera/gains`).

Control laws (errors are actual - commanded; delta_e > 0 trailing edge down):

    delta_e [rad] = K_thetaP (theta - theta_c) + K_thetaI int(theta - theta_c) dt + K_thetaD q
    delta_T [-]   = K_dTP (T_c - T) + K_dTI int(T_c - T) dt

| file | content |
|---|---|
{rows}
{other_rows}

CSV tables follow the dataset format: header `airspeed [m/s],altitude [m],K_thetaP [-]`, one
row per point of the full grid, airspeed varying slowest, all values finite. Points outside the
envelope (no level trim, or V < 1.1 V_S) are filled, and designed points lightly regularized,
by a thin-plate (second-difference) penalized least-squares fit in log space; `records.json`
says which points are filled and why.
"""


def write_readme(path, result, set_id):
    """``README.md`` of the set (:func:`readme_text`)."""
    Path(path).write_text(readme_text(result, set_id), encoding="utf-8")
    return Path(path)


def read_jsbsim(path):
    """Parse a JSBSim gain file back to SI: ``{name: (speeds [m/s], altitudes [m], values
    [SI, rows = speeds])}``."""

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
    """Write the gain set of ``result`` (:class:`hera_gains.grid.GridResult`) as the folder
    ``folder``, replacing any set there whole (module docstring).

    Returns
    -------
    list of Path
        The files of the set, in ``folder``; also stored as ``result.files``.
    """
    folder = Path(folder)
    with staged_folder(folder, OWNER) as tmp:
        for n in GAIN_NAMES:
            write_csv(tmp / GAIN_FILES[n], result.speeds_mps, result.altitudes_m, n,
                      result.gains[n])
        set_id = gain_set_id(tmp)
        write_mat(tmp / MAT_FILE, result, set_id)
        write_jsbsim(tmp / JSBSIM_FILE, result, set_id)
        write_readme(tmp / README_FILE, result, set_id)
        others = (MAT_FILE, JSBSIM_FILE, README_FILE)
        write_records(tmp / RECORDS_FILE, result, set_id,
                      {name: file_sha256(tmp / name) for name in others})
    names = [GAIN_FILES[n] for n in GAIN_NAMES] + list(others) + [RECORDS_FILE]
    result.files = [folder / name for name in names]
    return result.files
