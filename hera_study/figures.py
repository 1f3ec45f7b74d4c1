"""The figures of merit a design study computes per design: name -> (unit, description).

Envelope figures are at the maximum take-off mass (the certification case: at a fixed total
mass the zero-fuel mass and the fuel's split do not move them); mission figures are the
optimal mission's (``hera-sym optimize``, free power split) and the TECS-flown Table 2
mission's with the design's own envelope and gain tables; campaign figures are the
stall-protection Monte Carlo's, flown by the design's closed loop.
"""

from __future__ import annotations

from hera_sym.model.plant import PARAMS

FIGURES = {
    # the flight envelope at MTOM (envelope NLP; exact gradients from its lam_p)
    "stall_speed_mps": ("m/s", "1-g stall speed V_S at sea level, MTOM"),
    "service_ceiling_m": ("m", "service ceiling (200 ft/min residual climb), MTOM"),
    "max_climb_rate_mps": ("m/s", "best rate of climb at sea level, MTOM"),
    # the design's inner-loop gain tables
    "gain_points_designed": ("-", "grid points with designed gains"),
    "gain_min_phase_margin_deg": ("deg", "least phase margin over the designed points"),
    "gain_min_gain_margin_db": ("dB", "least gain margin over the designed points"),
    # the optimal mission (exact gradient of its objective from the NLP's lam_p and lam_x)
    "mission_objective": ("objective unit", "the optimal mission's objective (the chain's)"),
    "mission_fuel_kerosene_kg": ("kg", "kerosene burnt by the optimal mission"),
    "mission_fuel_h2_kg": ("kg", "hydrogen burnt by the optimal mission"),
    "mission_co2_kg": ("kg", "CO2 of the optimal mission"),
    "mission_time_s": ("s", "the optimal mission's time"),
    "mission_closed_loop_difference_pct": ("%", "fuel of the optimum flown by the TECS minus "
                                                "the optimum's, over the range"),
    "mission_closed_loop_within_limits": ("-", "1 when the TECS flew the optimum within the "
                                               "mission's theta, gamma, V/V_S, thrust limits"),
    # the Table 2 mission flown by the TECS
    "tecs_fuel_kerosene_kg": ("kg", "kerosene of the TECS-flown Table 2 mission"),
    "tecs_fuel_h2_kg": ("kg", "hydrogen of the TECS-flown Table 2 mission"),
    "tecs_co2_kg": ("kg", "CO2 of the TECS-flown Table 2 mission"),
    "tecs_min_speed_ratio_stall": ("-", "least V/V_S along the TECS-flown Table 2 mission"),
    # the stall-protection Monte Carlo of the design's closed loop
    "campaign_speed_ratio_min": ("-", "least (V/V_S)_min over the campaign's runs"),
    "campaign_speed_ratio_p1": ("-", "1st percentile of (V/V_S)_min over the runs"),
    "campaign_failed_runs": ("-", "campaign runs that failed"),
    "campaign_uncarried_runs": ("-", "campaign runs left out: the design cannot carry their "
                                     "mass (below its zero-fuel mass, or over its tanks) or "
                                     "their altitudes leave its envelope tables (above its "
                                     "ceiling)"),
}
# the figures with exact gradients (what --optimize minimizes and constrains)
DIFFERENTIABLE = ("mission_objective", "stall_speed_mps", "service_ceiling_m",
                  "max_climb_rate_mps")
ENVELOPE = ("stall_speed_mps", "service_ceiling_m", "max_climb_rate_mps")
# the Pareto fronts drawn and reported: (x, y), both minimized
# relative: two values closer than this are equal (solver round-off): the Pareto fronts
# compare with it, and a figure's axis spreading less shows one value
PARETO_TOLERANCE = 1e-6
PARETO = (("mission_fuel_kerosene_kg", "mission_fuel_h2_kg"), ("mission_co2_kg", "mission_time_s"))


OBJECTIVE_UNITS = {"fuel": "kg", "kerosene": "kg", "co2": "kg", "energy": "J", "cost": "currency",
                   "time": "s"}


def objective_unit(objective):
    """The unit of a mission objective (``ci:N``: kg, fuel plus N kg per minute)."""
    return OBJECTIVE_UNITS.get(objective, "kg")


def label(name, objective=None):
    """``name [unit]`` for a table head or an axis (``mission_objective`` in the unit of
    ``objective`` when given)."""
    unit = FIGURES[name][0] if name in FIGURES else "-"
    if name == "mission_objective" and objective is not None:
        unit = objective_unit(objective)
    return f"{name} [{unit}]"


def variable_unit(name):
    """The unit of a design variable (a design parameter's, ``-`` for the others)."""
    return dict(zip(PARAMS.names, PARAMS.units, strict=True)).get(name, "-")
