"""Study files: the design variables, the sample of designs, the chain each design runs
through, the figures' constraints and what ``--optimize`` minimizes (``tables/studies/``).

A study file (TOML; every key below is checked, an unknown key refused in one line naming the
file and the key)::

    name = "hybridization"
    seed = 2026                       # the space-filling designs' seed
    [variables]                       # the design variables and their ranges
    electric_power_scale = { low = 0.7, high = 1.5, levels = [0.7, 1.0, 1.3, 1.5] }
    thermal_power_scale = { low = 0.8, high = 1.2, levels = 3 }
    [fixed]                           # design parameters held at other values than the data's
    [sample]
    kind = "grid"                     # grid (every level combination), sobol, halton or lhs
    points = 16                       # designs of a space-filling sample
    [chain]                           # what each design runs
    mission = "table2"                # the optimal mission (tables/missions)
    objective = "fuel"                # its objective (hera-sym optimize's objectives)
    scenario = "mission"              # the Table 2 mission flown by the TECS
    campaign = "stall-protection"     # the stall-protection Monte Carlo ...
    campaign_runs = 40                # ... this many runs of it (0: none)
    controller = ""                   # every design's controller file (default: the
                                      # dataset's; a controller variable overrides it)
    gain_speeds_mps = "70:160:10"     # the design's gain grid (hera-sym gains --speeds)
    gain_altitudes_m = "0:8000:1000"
    [constraints]                     # a design is feasible when every one holds
    service_ceiling_m = { min = 7600.0 }
    [optimize]
    minimize = "mission_objective"    # a differentiable figure
    [quick]                           # the quick form (--quick): tables merged over these

Design variables: the aircraft's design parameters (``hera_sym.model.plant.PARAMS``:
``zero_fuel_mass`` [kg], ``wing_area`` [m^2], ``lift_scale``, ``thermal_power_scale``,
``electric_power_scale`` [-]), ``hydrogen_share`` [-] (the hydrogen fraction of the mission's
fuel load, the total load held) and ``controller`` (``files = [...]``: controller files
relative to the study file, ``""`` the chain's controller, by default the dataset's; a
categorical variable, grid only).
A continuous variable has ``low`` and ``high`` (within the parameter's admissible range) and,
for a grid, ``levels``: a count (evenly spaced from low to high) or the list of values.

Space-filling samples (``sobol``, ``halton``, ``lhs`` of ``scipy.stats.qmc``) are scrambled
with the study's seed and scaled to the ranges; the designs are numbered in the sample's order
and are the same for the same file whatever executes them.
"""

from __future__ import annotations

import copy
import itertools
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hera_gains.cli import parse_range
from hera_gains.spec import DEFAULT_ALTITUDES, DEFAULT_SPEEDS
from hera_study.figures import DIFFERENTIABLE, FIGURES
from hera_sym.campaigns.definition import load_campaign
from hera_sym.control.parameters import load_controller
from hera_sym.core import toml_files as tf
from hera_sym.core.errors import DataError, HeraError
from hera_sym.model.data import DEFAULT_DATASET
from hera_sym.model.plant import PARAMS, Aircraft
from hera_sym.optimize.missions import check_objective, load_mission
from hera_sym.sim.scenarios import load_scenario

STUDY_DIR = DEFAULT_DATASET.parent / "studies"  # tables/studies, shipped in the wheel
DEFAULT_STUDY = "hybridization"
CONTINUOUS = PARAMS.names + ("hydrogen_share",)
VARIABLE_NAMES = CONTINUOUS + ("controller",)
SAMPLE_KINDS = ("grid", "sobol", "halton", "lhs")
MAX_DESIGNS = 10_000
MAX_LEVELS = 50
MAX_CAMPAIGN_RUNS = 5_000
TOP_KEYS = ("name", "description", "seed", "variables", "fixed", "sample", "chain",
            "constraints", "optimize", "quick")
# the keys of each table of a study file (the loader checks them; the docs list them)
CONTINUOUS_KEYS = ("low", "high", "levels")  # [variables.<a design parameter or share>]
CATEGORICAL_KEYS = ("files",)  # [variables.controller]
SAMPLE_KEYS = ("kind", "points")
DEFAULT_POINTS = 8  # designs of a space-filling sample
OPTIMIZE_KEYS = ("minimize",)
BOUND_KEYS = ("min", "max")  # [constraints] <figure> = { min, max }
QUICK_KEYS = TOP_KEYS[2:-1]  # the tables [quick] may override
CHAIN_DEFAULTS = {"mission": "table2", "objective": "fuel", "scenario": "mission",
                  "campaign": "stall-protection", "campaign_runs": 40, "controller": "",
                  "gain_speeds_mps": DEFAULT_SPEEDS, "gain_altitudes_m": DEFAULT_ALTITUDES}


@dataclass(frozen=True)
class Variable:
    """One design variable: ``name``, ``low``/``high`` (SI; None for ``controller``),
    ``levels`` (the grid's values: floats, or controller file paths as str, "" = default)."""

    name: str
    low: float | None
    high: float | None
    levels: tuple

    @property
    def continuous(self):
        return self.name != "controller"


@dataclass(frozen=True)
class Study:
    """A loaded study file (see the module docstring); ``designs`` is the list of design
    dicts (variable -> value) in index order."""

    name: str
    description: str
    path: Path | None
    seed: int
    variables: tuple
    fixed: dict
    sample_kind: str
    points: int
    chain: dict
    constraints: dict  # figure -> (min or None, max or None)
    minimize: str
    designs: tuple
    quick: bool = False

    def variable(self, name):
        return next(v for v in self.variables if v.name == name)

    @property
    def continuous(self):
        """The continuous variables' names (what ``--optimize`` moves)."""
        return tuple(v.name for v in self.variables if v.continuous)

    def definition(self):
        """What identifies the study's designs and figures (JSON-ready, for the
        fingerprint)."""
        return {"name": self.name, "seed": self.seed, "quick": self.quick,
                "variables": [[v.name, v.low, v.high, list(v.levels)] for v in self.variables],
                "fixed": dict(sorted(self.fixed.items())), "sample": self.sample_kind,
                "points": self.points, "chain": dict(sorted(self.chain.items())),
                "constraints": {k: list(v) for k, v in sorted(self.constraints.items())},
                "minimize": self.minimize, "designs": [dict(d) for d in self.designs]}


class StudyError(HeraError):
    """A study cannot run (its file, its output folder)."""


def _merge(base, over):
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and k != "variables":
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _check_controller(path, where, file):
    """Read the controller ``file`` as a design will (over the bundled dataset's defaults): a
    bad key or value is refused on load, naming the study file, ``where`` and the file (it
    failed every design at its closed-loop stage)."""
    try:
        load_controller(DEFAULT_DATASET, file)
    except DataError as err:
        raise DataError(f"{path}: {where}: {err}") from None


def _variable(path, name, raw, ranges):
    where = f"[variables.{name}]"
    if name == "controller":
        tf.check_keys(path, where, raw, CATEGORICAL_KEYS, CATEGORICAL_KEYS)
        files = raw["files"]
        if not isinstance(files, list) or not files:
            raise DataError(f"{path}: {where} files: expected a list of controller files")
        levels = []
        for f in files:
            tf.check_text(path, f"{where} files", f)
            if f:
                p = (Path(path).parent / f).resolve()
                if not p.is_file():
                    raise DataError(f"{path}: {where} files: {p} not found")
                _check_controller(path, f"{where} files", p)
                levels.append(str(p))
            else:
                levels.append("")
        return Variable(name, None, None, tuple(levels))
    tf.check_keys(path, where, raw, CONTINUOUS_KEYS, CONTINUOUS_KEYS[:2])
    lo_ok, hi_ok, unit = ranges[name]
    limit = ranges.get(f"{name}:why")
    high_raw = raw["high"]
    if limit and isinstance(high_raw, (int, float)) and high_raw > hi_ok:
        raise DataError(f"{path}: {where} high: {high_raw:g}: {limit}")
    low = tf.check_number(path, f"{where} low", raw["low"], lo_ok, hi_ok, unit)
    high = tf.check_number(path, f"{where} high", raw["high"], lo_ok, hi_ok, unit)
    if not high > low:
        raise DataError(f"{path}: {where}: high {high:g} must be above low {low:g}")
    lv = raw.get("levels", 3)
    if isinstance(lv, list):
        if not 1 <= len(lv) <= MAX_LEVELS:
            raise DataError(f"{path}: {where} levels: 1 to {MAX_LEVELS} values expected")
        levels = tuple(tf.check_number(path, f"{where} levels", x, low, high, unit) for x in lv)
        if any(b <= a for a, b in itertools.pairwise(levels)):
            raise DataError(f"{path}: {where} levels: not strictly increasing")
    else:
        n = tf.check_number(path, f"{where} levels", lv, 1, MAX_LEVELS, "levels", integer=True)
        levels = (0.5 * (low + high),) if n == 1 else tuple(
            float(x) for x in np.linspace(low, high, n))
    return Variable(name, low, high, levels)


# a power scale beyond what the fuel-flow table covers would fly outside the data: the scale's
# largest value is the fuel table's power axis over the largest rated power of the deck
DATA_LIMITS = {"electric_power_scale": ("P_EM_max", "fuel_hydrogen"),
               "thermal_power_scale": ("P_TE_max", "fuel_kerosene")}


def data_limit(ac, name):
    """The largest ``name`` (a power scale) whose rated power stays within the fuel-flow
    table's power axis (the thermal power with the idle power to on-board systems, which the
    engine delivers on top): ``(limit, text)`` naming the tables."""
    power, fuel = DATA_LIMITS[name]
    top = float(np.max(ac.dataset.tables[power].values))
    axis = float(ac.dataset.tables[fuel].ranges[0][1])
    extra = ac.const["propulsion"]["thermal_idle_power"] if name == "thermal_power_scale" \
        else 0.0
    limit = (axis - extra) / top
    return limit, (f"{power} up to {top:.4g} W x the scale"
                   + (f" + {extra:.4g} W idle power" if extra else "")
                   + f" leaves the {fuel} table's power axis (up to {axis:.4g} W) above "
                     f"{limit:.4g}")


def _check_power(path, ac, variables, fixed):
    """Refuse a design box whose largest shaft power leaves the thrust table's power axis
    (both power scales at their highest)."""
    prop = ac.const["propulsion"]
    top = {n: float(np.max(ac.dataset.tables[t].values)) for n, (t, _) in DATA_LIMITS.items()}
    hi = {}
    for n in DATA_LIMITS:
        var = next((v for v in variables if v.name == n), None)
        hi[n] = var.high if var is not None else fixed.get(n, 1.0)
    shaft = prop["gearbox_efficiency"] * sum(hi[n] * top[n] for n in DATA_LIMITS)
    axis = float(ac.dataset.tables["thrust"].ranges[1][1])
    if shaft > axis:
        raise DataError(f"{path}: [variables]: the power scales at their highest give "
                        f"{shaft:.4g} W of shaft power per unit, beyond the thrust table's "
                        f"axis ({axis:.4g} W)")


def admissible_ranges(ac, mission=None):
    """name -> (low, high, unit) of every continuous design variable on the aircraft ``ac``:
    the design parameters' admissible ranges (the power scales' tops where the fuel-flow
    tables end, :func:`data_limit`; ``"<name>:why"`` says why) and the hydrogen shares of the
    ``mission``'s fuel load that both tanks hold ([0, 1] without a mission)."""
    out = {s.name: (s.lower, s.upper, s.unit) for s in ac.params}
    for name in DATA_LIMITS:
        lo, hi, unit = out[name]
        top, why = data_limit(ac, name)
        if top < hi:
            out[name] = (lo, top, unit)
            out[f"{name}:why"] = why
    out["hydrogen_share"] = (0.0, 1.0, "-")
    if mission is not None:
        m = ac.const["mass"]
        total = mission.start["kerosene_kg"] + mission.start["hydrogen_kg"]
        lo = max(0.0, 1.0 - m["kerosene_capacity"] / total)
        hi = min(1.0, m["hydrogen_capacity"] / total)
        out["hydrogen_share"] = (lo, hi, "-")
        if hi < 1.0:
            out["hydrogen_share:why"] = (f"the hydrogen tank holds {m['hydrogen_capacity']:g} "
                                         f"kg of the mission's {total:g} kg of fuel: a share "
                                         f"above {hi:.4g}")
    return out


def sample_designs(variables, kind, points, seed):
    """The design dicts (variable -> value) of the sample, in index order."""
    if kind == "grid":
        return [dict(zip([v.name for v in variables], combo, strict=True))
                for combo in itertools.product(*[v.levels for v in variables])]
    from scipy.stats import qmc  # heavy: only for a space-filling sample

    engine = {"sobol": qmc.Sobol, "halton": qmc.Halton,
              "lhs": qmc.LatinHypercube}[kind](d=len(variables), scramble=True, rng=seed)
    with warnings.catch_warnings():  # Sobol's balance warning for a count not a power of 2
        warnings.simplefilter("ignore", UserWarning)
        u = engine.random(points)
    lo = np.array([v.low for v in variables])
    hi = np.array([v.high for v in variables])
    x = qmc.scale(u, lo, hi)
    return [dict(zip([v.name for v in variables], (float(a) for a in row), strict=True))
            for row in x]


def load_study(name_or_path=None, quick=False, ac=None):
    """A :class:`Study` from a shipped name (default ``hybridization``) or a ``.toml`` path;
    ``quick``: its ``[quick]`` tables merged over it. ``ac``: the aircraft whose admissible
    ranges bound the variables (default the bundled one). Raises
    :class:`~hera_sym.core.errors.DataError` in one line naming the file and the key."""
    ac = Aircraft.load() if ac is None else ac
    name_or_path = DEFAULT_STUDY if name_or_path is None else name_or_path
    path = tf.resolve(name_or_path, STUDY_DIR, "study")
    raw = tf.read_toml(path, "study file")
    tf.check_keys(path, "top level", raw, TOP_KEYS, ("variables",))
    if "quick" in raw:
        tf.check_keys(path, "[quick]", raw["quick"], QUICK_KEYS)
    elif quick:
        raise DataError(f"{path}: --quick: the study has no [quick] table")
    main = None if quick else _study(path, raw, False, ac)
    if "quick" in raw:  # checked whether or not it is used, its errors named its own
        try:
            fast = _study(path, _merge({k: v for k, v in raw.items() if k != "quick"},
                                       raw["quick"]), True, ac)
        except DataError as err:
            raise DataError(f"{path}: the [quick] form: "
                            f"{str(err).removeprefix(f'{path}: ')}") from None
        if quick:
            return fast
    return main


def _study(path, raw, quick, ac):
    """The :class:`Study` of the study file ``path``'s tables ``raw`` (its ``[quick]`` form
    merged already when ``quick``)."""
    chain = _chain(path, raw.get("chain", {}))
    ranges = admissible_ranges(ac, load_mission(chain["mission"]))
    tf.check_keys(path, "[variables]", raw["variables"], VARIABLE_NAMES)
    if not raw["variables"]:
        raise DataError(f"{path}: [variables]: no design variable")
    variables = tuple(_variable(path, n, v, ranges) for n, v in raw["variables"].items())
    fixed_raw = raw.get("fixed", {})
    tf.check_keys(path, "[fixed]", fixed_raw, CONTINUOUS)
    fixed = {}
    for n, v in fixed_raw.items():
        if n in raw["variables"]:
            raise DataError(f"{path}: [fixed] {n}: also a design variable")
        lo, hi, unit = ranges[n]
        fixed[n] = tf.check_number(path, f"[fixed] {n}", v, lo, hi, unit)
    sample = raw.get("sample", {})
    tf.check_keys(path, "[sample]", sample, SAMPLE_KEYS)
    kind = tf.check_choice(path, "[sample] kind", sample.get("kind", "grid"), SAMPLE_KINDS)
    points = tf.check_number(path, "[sample] points", sample.get("points", DEFAULT_POINTS), 1,
                             MAX_DESIGNS, "designs", integer=True)
    if kind != "grid" and any(not v.continuous for v in variables):
        raise DataError(f"{path}: [variables.controller]: a categorical variable needs "
                        "[sample] kind = 'grid'")
    seed = tf.check_number(path, "seed", raw.get("seed", 0), 0, 2**63 - 1, "", integer=True)
    size = math.prod(len(v.levels) for v in variables)
    if kind == "grid" and size > MAX_DESIGNS:  # counted before any design is made
        raise DataError(f"{path}: [variables]: the grid has {size} designs, at most "
                        f"{MAX_DESIGNS}")
    _check_power(path, ac, variables, fixed)
    designs = sample_designs(variables, kind, points, seed)
    constraints = _constraints(path, raw.get("constraints", {}), chain)
    opt = raw.get("optimize", {})
    tf.check_keys(path, "[optimize]", opt, OPTIMIZE_KEYS)
    minimize = tf.check_choice(path, "[optimize] minimize",
                               opt.get("minimize", "mission_objective"), DIFFERENTIABLE)
    return Study(name=tf.data_name(path, raw),
                 description=tf.check_text(path, "description", raw.get("description", "")),
                 path=path, seed=seed, variables=variables, fixed=fixed, sample_kind=kind,
                 points=points, chain=chain, constraints=constraints, minimize=minimize,
                 designs=tuple(designs), quick=bool(quick))


def _chain(path, raw):
    tf.check_keys(path, "[chain]", raw, tuple(CHAIN_DEFAULTS))
    c = {**CHAIN_DEFAULTS, **raw}
    for k in ("mission", "scenario", "campaign", "controller", "gain_speeds_mps",
              "gain_altitudes_m", "objective"):
        tf.check_text(path, f"[chain] {k}", c[k])
    c["objective"] = check_objective(f"{path}: [chain] objective", c["objective"])
    for k in ("mission", "scenario", "campaign"):  # a file is relative to the study file
        if c[k].endswith(".toml"):
            c[k] = str((Path(path).parent / c[k]).resolve())
    try:
        load_mission(c["mission"])
        load_scenario(c["scenario"])
        load_campaign(c["campaign"])
    except DataError as err:
        raise DataError(f"{path}: [chain]: {err}") from None
    c["campaign_runs"] = tf.check_number(path, "[chain] campaign_runs", c["campaign_runs"], 0,
                                         MAX_CAMPAIGN_RUNS, "runs", integer=True)
    if c["controller"]:
        p = (Path(path).parent / c["controller"]).resolve()
        if not p.is_file():
            raise DataError(f"{path}: [chain] controller: {p} not found")
        _check_controller(path, "[chain] controller", p)
        c["controller"] = str(p)
    for k, positive, axis in (("gain_speeds_mps", True, "airspeed"),
                              ("gain_altitudes_m", False, "altitude")):
        try:
            parse_range(c[k], f"{path}: [chain] {k}", positive=positive, axis=axis)
        except HeraError as err:
            raise DataError(str(err)) from None
    return c


def _constraints(path, raw, chain):
    tf.check_keys(path, "[constraints]", raw, tuple(FIGURES))
    out = {}
    for name, bound in raw.items():
        where = f"[constraints] {name}"
        if name.startswith("campaign_") and chain["campaign_runs"] == 0:
            raise DataError(f"{path}: {where}: [chain] campaign_runs = 0 runs no campaign, "
                            "so no design could meet it")
        tf.check_keys(path, where, bound, BOUND_KEYS)
        if not bound:
            raise DataError(f"{path}: {where}: expected min or max")
        unit = FIGURES[name][0]
        lo = bound.get("min")
        hi = bound.get("max")
        lo = None if lo is None else tf.check_number(path, f"{where} min", lo, -math.inf,
                                                     math.inf, unit)
        hi = None if hi is None else tf.check_number(path, f"{where} max", hi, -math.inf,
                                                     math.inf, unit)
        if lo is not None and hi is not None and hi < lo:
            raise DataError(f"{path}: {where}: max {hi:g} is below min {lo:g}")
        out[name] = (lo, hi)
    return out


def shipped_studies():
    """Names of the studies shipped with hera (sorted)."""
    return tf.shipped(STUDY_DIR)
