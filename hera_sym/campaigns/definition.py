"""Monte Carlo campaigns as data files (``tables/campaigns/*.toml``), validated on load.

A campaign says what is drawn for each run, how each run is simulated and observed, and how
many runs with which seed. The paper's stall-protection campaign (Sect. 5, 2900 runs) is the
shipped default ``stall-protection``; any other study is another file. Keys carry their unit
as a suffix (``_m``, ``_mps``, ``_kg``, ``_s``); ratios and shares are dimensionless::

    name = "stall-protection"
    description = "..."
    runs = 2900                       # sample size (hera-sym mc --runs overrides it)
    seed = 2024                       # hera-sym mc --seed overrides it
    controller = "my-gains.toml"      # optional: controller overrides, relative to this file
    initial_speed_ratio = 1.3         # (V/V_S)_0 of the level trim
    duration_s = 600.0                # simulated time of a run: duration_s + ...
    climb_duration_s_per_m = 0.15     # ... + this * (h_final - h_0) (>= 0; descents add 0)
    output_step_s = 1.0               # output grid of the simulation
    climb_only = true                 # draw again until h_0 <= h_final (default true)

    [observe]                         # optional; these are the defaults
    settling_altitude_fraction = 0.01 # altitude band: this fraction of |h_final - h_0| ...
    settling_altitude_min_m = 2.0     # ... but at least this
    settling_speed_mps = 1.0          # speed band around the speed at the end of the run
    settling_hold_s = 60.0            # bands entered later than this before the end: unsettled
    settling_extension_s = 1800.0     # a run not settled at its end goes on, up to this longer
    protection_threshold = 0.5        # sigma_Vmin above this counts as protection engaged

    [sample.h_0_m]                    # one table per drawn variable (all five required)
    distribution = "uniform"          # uniform: low, high
    low = 0.0                         # normal: mean, std, optional low/high (truncated)
    high = 8000.0                     # triangular: low, mode, high;  constant: value
    [sample.h_final_m]
    [sample.speed_ratio_final]        # (V/V_S)_final commanded
    [sample.mass_kg]                  # total mass at the start
    [sample.hydrogen_share]           # hydrogen share of the fuel mass at the start

    [reference]                       # optional: published statistics shown beside ours
    source = "paper Table 3"
    speed_ratio_min = { mean = 1.118, std = 0.0549, p1 = 1.03, min = 1.01 }

A wrong key, type, unit or value gets a one-line :class:`~hera_sym.core.errors.DataError` naming the
file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from hera_sym.core import toml_files as tf
from hera_sym.core.errors import DataError
from hera_sym.core.outputs import OutputError, resolved
from hera_sym.model.data import DEFAULT_DATASET
from hera_sym.sim.scenarios import MAX_DURATION_S, check_output_points

CAMPAIGN_DIR = DEFAULT_DATASET.parent / "campaigns"  # tables/campaigns, shipped in the wheel
DEFAULT_CAMPAIGN = "stall-protection"
MAX_RUNS = 1_000_000
# drawn variable -> (unit, lowest, highest admissible value)
VARIABLES = {
    "h_0_m": ("m", -500.0, 15000.0),
    "h_final_m": ("m", -500.0, 15000.0),
    "speed_ratio_final": ("-", 0.5, 3.0),
    "mass_kg": ("kg", 100.0, 1e6),
    "hydrogen_share": ("-", 0.0, 1.0),
}
DISTRIBUTIONS = {  # name -> (required keys, optional keys)
    "uniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ("low", "high")),
    "triangular": (("low", "mode", "high"), ()),
    "constant": (("value",), ()),
}
OBSERVE_DEFAULTS = {
    "settling_altitude_fraction": (0.01, 1e-4, 0.5, "-"),
    "settling_altitude_min_m": (2.0, 0.0, 1000.0, "m"),
    "settling_speed_mps": (1.0, 0.01, 50.0, "m/s"),
    "settling_hold_s": (60.0, 0.0, MAX_DURATION_S, "s"),
    # a run not settled at its planned end is continued (steps of EXTENSION_STEP_S) until it
    # settles or has run this much longer; one still unsettled then is reported as such
    "settling_extension_s": (1800.0, 0.0, MAX_DURATION_S, "s"),
    "protection_threshold": (0.5, 0.01, 0.99, "-"),
}
REFERENCE_STATS = ("mean", "std", "p1", "min", "max")
TOP_KEYS = ("name", "description", "runs", "seed", "controller", "initial_speed_ratio",
            "duration_s", "climb_duration_s_per_m", "output_step_s", "climb_only", "observe",
            "sample", "reference")


@dataclass(frozen=True)
class Distribution:
    """How one variable is drawn.

    Attributes
    ----------
    kind : ``uniform``, ``normal`` (truncated to [low, high] by drawing again),
        ``triangular`` or ``constant``
    params : dict of the parameters in the variable's unit (``low``, ``high``, ``mean``,
        ``std``, ``mode``, ``value``)
    """

    kind: str
    params: dict

    def bounds(self):
        """(lowest, highest) value the distribution can give, in the variable's unit."""
        p = self.params
        if self.kind == "constant":
            return p["value"], p["value"]
        return p.get("low", -math.inf), p.get("high", math.inf)

    def draw(self, rng):
        """One value from the numpy Generator ``rng`` (a fixed number of draws per accepted
        value for every kind but the truncated normal, which draws until inside)."""
        p = self.params
        if self.kind == "uniform":
            return float(rng.uniform(p["low"], p["high"]))
        if self.kind == "triangular":
            return float(rng.triangular(p["low"], p["mode"], p["high"]))
        if self.kind == "constant":
            return float(p["value"])
        lo, hi = self.bounds()
        for _ in range(10000):
            v = float(rng.normal(p["mean"], p["std"]))
            if lo <= v <= hi:
                return v
        raise DataError(f"normal(mean {p['mean']:g}, std {p['std']:g}) truncated to "
                        f"[{lo:g}, {hi:g}]: no value inside after 10000 draws")


@dataclass(frozen=True)
class Campaign:
    """A Monte Carlo campaign (see the module docstring for the keys and their units)."""
    name: str
    description: str
    path: Path | None
    runs: int
    seed: int
    controller: Path | None
    initial_speed_ratio: float
    duration_s: float
    climb_duration_s_per_m: float
    output_step_s: float
    climb_only: bool
    sample: dict  # variable -> Distribution
    observe: dict = field(default_factory=dict)  # OBSERVE_DEFAULTS keys -> float
    reference: dict = field(default_factory=dict)  # observable -> {stat: float}, "source"

    def with_overrides(self, runs=None, seed=None, controller=None):
        """A copy with another sample size, seed and/or controller file (``hera-sym mc --runs
        --seed --controller``)."""

        if controller is not None:
            try:
                controller = tf.check_file(resolved(controller), "controller file")
            except (DataError, OutputError) as err:  # a folder says so, as the commands' own
                raise DataError(f"--controller {err}") from None
        return replace(self, runs=self.runs if runs is None else int(runs),
                       seed=self.seed if seed is None else int(seed),
                       controller=self.controller if controller is None else controller)

    def run_duration(self, h_0, h_final):
        """Simulated time of one run [s] for a step from ``h_0`` to ``h_final`` [m]."""
        return self.duration_s + self.climb_duration_s_per_m * max(h_final - h_0, 0.0)

    def definition(self):
        """Everything that determines the samples and the observables, as plain data (the
        campaign's identity for ``--resume``; ``runs`` is not part of it: runs are drawn
        from (seed, run index) only, so a campaign can be extended)."""
        return {
            "name": self.name, "seed": self.seed,
            "initial_speed_ratio": self.initial_speed_ratio, "duration_s": self.duration_s,
            "climb_duration_s_per_m": self.climb_duration_s_per_m,
            "output_step_s": self.output_step_s, "climb_only": self.climb_only,
            "sample": {k: {"distribution": d.kind, **d.params}
                       for k, d in sorted(self.sample.items())},
            "observe": dict(sorted(self.observe.items())),
        }


def _distribution(path, name, raw):
    where = f"[sample.{name}]"
    unit, lo, hi = VARIABLES[name]
    if not isinstance(raw, dict):
        raise DataError(f"{path}: {where}: expected a table")
    kind = tf.check_choice(path, f"{where} distribution", raw.get("distribution"),
                           tuple(DISTRIBUTIONS))
    req, opt = DISTRIBUTIONS[kind]
    tf.check_keys(path, where, raw, ("distribution", *req, *opt), req)
    params = {}
    for k in (*req, *opt):
        if k in raw:
            span = (0.0, hi - lo) if k == "std" else (lo, hi)
            params[k] = tf.check_number(path, f"{where} {k}", raw[k], *span, unit)
    if kind == "normal" and params["std"] <= 0.0:
        raise DataError(f"{path}: {where} std: expected a positive number [{unit}]")
    if "low" in params and "high" in params and not params["low"] <= params["high"]:
        raise DataError(f"{path}: {where}: low {params['low']:g} is above high "
                        f"{params['high']:g} [{unit}]")
    if kind == "triangular" and not params["low"] <= params["mode"] <= params["high"]:
        raise DataError(f"{path}: {where}: expected low <= mode <= high [{unit}]")
    if kind in ("triangular", "normal") and "low" in params and "high" in params \
            and params["low"] == params["high"]:
        raise DataError(f"{path}: {where}: low = high = {params['low']:g} [{unit}]: a "
                        f"{kind} distribution needs low < high (one value is distribution = "
                        "\"constant\")")
    if kind == "normal":
        lo_, hi_ = params.get("low", -math.inf), params.get("high", math.inf)
        if params["mean"] + 4 * params["std"] < lo_ or params["mean"] - 4 * params["std"] > hi_:
            raise DataError(f"{path}: {where}: the truncation [low, high] lies more than 4 std "
                            "from the mean (almost no draw would be accepted)")
    return Distribution(kind, params)


def _reference(path, raw):
    tf.check_keys(path, "[reference]", raw, ("source", "speed_ratio_min", "speed_ratio_final",
               "altitude_ratio_max"))
    out = {"source": str(raw.get("source", ""))}
    for key, stats in raw.items():
        if key == "source":
            continue
        tf.check_keys(path, f"[reference] {key}", stats, REFERENCE_STATS)
        out[key] = {s: tf.check_number(path, f"[reference] {key}.{s}", v, 0.0, 100.0, "-")
                    for s, v in stats.items()}
    return out


def load_campaign(name_or_path=None):
    """A :class:`Campaign` from a shipped name (default ``stall-protection``) or a ``.toml``
    path. Raises :class:`~hera_sym.core.errors.DataError` (one line naming the file and the key)."""
    name_or_path = DEFAULT_CAMPAIGN if name_or_path is None else name_or_path
    path = tf.resolve(name_or_path, CAMPAIGN_DIR, "campaign")
    raw = tf.read_toml(path, "campaign file")
    tf.check_keys(path, "top level", raw, TOP_KEYS, ("runs", "seed", "duration_s", "sample"))
    sample = raw["sample"]
    tf.check_keys(path, "[sample]", sample, tuple(VARIABLES), tuple(VARIABLES))
    dists = {k: _distribution(path, k, sample[k]) for k in VARIABLES}
    observe_raw = raw.get("observe", {})
    tf.check_keys(path, "[observe]", observe_raw, tuple(OBSERVE_DEFAULTS))
    observe = {k: tf.check_number(path, f"[observe] {k}", observe_raw.get(k, d), lo, hi, unit)
               for k, (d, lo, hi, unit) in OBSERVE_DEFAULTS.items()}
    controller = raw.get("controller")
    if controller is not None:
        if not isinstance(controller, str) or not controller:
            raise DataError(f"{path}: controller: expected a file name (relative to the "
                            "campaign file)")
        try:
            controller = resolved(path.parent / controller)
        except OutputError as err:  # a loop of links
            raise DataError(f"{path}: controller: {err}") from None
        if not controller.is_file():
            raise DataError(f"{path}: controller: {controller} not found")
    climb_only = raw.get("climb_only", True)
    if not isinstance(climb_only, bool):
        raise DataError(f"{path}: climb_only: {climb_only!r}, expected true or false")
    if climb_only:
        lo0 = dists["h_0_m"].bounds()[0]
        hif = dists["h_final_m"].bounds()[1]
        if lo0 > hif:
            raise DataError(f"{path}: climb_only: h_0_m is never below h_final_m (lowest h_0 "
                            f"{lo0:g} m, highest h_final {hif:g} m)")
    dt = tf.check_number(path, "output_step_s", raw.get("output_step_s", 1.0), 0.01, 60.0, "s")
    duration = tf.check_number(path, "duration_s", raw["duration_s"], 10 * dt, MAX_DURATION_S,
                               "s")
    per_m = tf.check_number(path, "climb_duration_s_per_m",
                            raw.get("climb_duration_s_per_m", 0.0), 0.0, 10.0, "s/m")
    # the largest climb the sample can draw (an unbounded normal: the variables' ranges)
    climb = max(min(dists["h_final_m"].bounds()[1], VARIABLES["h_final_m"][2])
                - max(dists["h_0_m"].bounds()[0], VARIABLES["h_0_m"][1]), 0.0)
    # the longest run the sample can draw, with its extension to settle
    longest = duration + per_m * climb + observe["settling_extension_s"]
    if longest > MAX_DURATION_S:
        raise DataError(f"{path}: duration_s + climb_duration_s_per_m x the largest climb "
                        f"({climb:g} m) + [observe] settling_extension_s = {longest:g} s, at "
                        f"most {MAX_DURATION_S:g} s")
    check_output_points(f"{path}: the longest run (duration_s + climb_duration_s_per_m x "
                        f"{climb:g} m + settling_extension_s)", longest, dt)
    return Campaign(
        name=tf.data_name(path, raw),
        description=tf.check_text(path, "description", raw.get("description", "")),
        path=path,
        runs=tf.check_number(path, "runs", raw["runs"], 1, MAX_RUNS, "runs", integer=True),
        seed=tf.check_number(path, "seed", raw["seed"], 0, 2**63 - 1, "", integer=True),
        controller=controller,
        initial_speed_ratio=tf.check_number(path, "initial_speed_ratio",
                                         raw.get("initial_speed_ratio", 1.3), 1.0, 3.0, "-"),
        duration_s=duration, climb_duration_s_per_m=per_m,
        output_step_s=dt, climb_only=climb_only, sample=dists, observe=observe,
        reference=_reference(path, raw.get("reference", {})))


def shipped_campaigns():
    """Names of the campaigns shipped with hera (sorted)."""
    return tf.shipped(CAMPAIGN_DIR)
