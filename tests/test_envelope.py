"""Flight-envelope boundaries: physics relations, sensitivities, tables and the CLI."""

import json
import math

import numpy as np
import pytest

from hera_sym import Aircraft
from hera_sym.analysis.envelope import (
    DESIGN_PARAMS,
    SERVICE_ROC,
    EnvelopeError,
    ceilings,
    envelope,
    max_speed,
    operating_speed_limit,
    solve_boundary,
    stall_speed,
    tas_from_cas,
)
from hera_sym.analysis.trim import trim, trim_batch
from hera_sym.cli.main import main
from hera_sym.control.envelope_schedule import (
    ENVELOPE_FILES,
    SPEED_WIDTH,
    best_climb_speed,
    gamma_max,
    load_envelope_tables,
    max_thrust_speed,
    min_level_speed,
    operating_speed,
    protection_max_speed,
    protection_min_speed,
)
from hera_sym.control.envelope_schedule import stall_speed as table_stall_speed
from hera_sym.core.errors import DataError
from hera_sym.model.atmosphere import G0, density
from hera_sym.model.plant import PARAMS


@pytest.fixture(scope="module")
def ac():
    return Aircraft.load()


@pytest.fixture(scope="module")
def ceil(ac):
    return ceilings(ac, 26000.0)


def test_stall_speed_times_sqrt_rho_is_constant(ac):
    vals = [stall_speed(ac, h, 26000.0).speed * math.sqrt(float(density(h)))
            for h in (0.0, 3000.0, 6000.0, 9000.0)]
    assert np.ptp(vals) / np.mean(vals) < 1e-4


@pytest.mark.parametrize("mass", [26000.0, 27600.0])
def test_stall_speed_beyond_the_propulsion_data_scales_with_the_density(ac, mass):
    """High up the stall's thrust needs more than the deck's highest throttle (1.2): V_S
    there is the aerodynamic one, V_S sqrt(rho) as low down (it read 2 % high at 12000 m with
    the throttle held at the data's end, and had no answer at 12900 m)."""
    low = stall_speed(ac, 3000.0, mass)
    assert not low.beyond_deck and low.throttle < 1.0
    ref = low.speed * math.sqrt(float(density(3000.0)))
    for h in (11500.0, 12000.0, 12900.0, 13000.0):
        b = stall_speed(ac, h, mass)
        assert b.beyond_deck and b.throttle == ac.dataset.tables["Phi"].ranges[0][1]
        assert b.speed * math.sqrt(float(density(h))) == pytest.approx(ref, rel=1e-6)
        assert b.altitude == h and b.alpha == pytest.approx(low.alpha, rel=1e-6)
    # where the stall reaches the data's end (the envelope guide says it)
    below, above = {26000.0: (10500.0, 11000.0), 27600.0: (10000.0, 10500.0)}[mass]
    assert not stall_speed(ac, below, mass).beyond_deck
    assert stall_speed(ac, above, mass).beyond_deck


def test_a_stall_no_altitude_of_the_data_has_thrust_for_is_named(ac):
    """With 15 % of the power the stall's thrust is beyond the data even at -1000 m: the
    error names both altitudes. With a third, the stall at 5000 m is the aerodynamic one,
    scaled from -1000 m; with a tenth IPOPT finds no stall anywhere: its own reason."""
    weak = ac.params.pack({"thermal_power_scale": 0.15, "electric_power_scale": 0.15})
    with pytest.raises(EnvelopeError, match=r"stall boundary not found at 26000 kg and 5000 m "
                       r"\(.*\), nor at 26000 kg and -1000 m \(the thrust it needs is beyond "
                       r"the propulsion data's throttle 1.2 in their densest air\)$"):
        stall_speed(ac, 5000.0, 26000.0, p=weak)
    third = ac.params.pack({"thermal_power_scale": 0.3, "electric_power_scale": 0.3})
    b = stall_speed(ac, 5000.0, 26000.0, p=third)
    assert b.beyond_deck and b.speed == pytest.approx(stall_speed(ac, 5000.0, 26000.0).speed,
                                                      rel=1e-6)
    tenth = ac.params.pack({"thermal_power_scale": 0.1, "electric_power_scale": 0.1})
    with pytest.raises(EnvelopeError, match=r"not found at 26000 kg and 5000 m \([A-Za-z_]+\)$"):
        stall_speed(ac, 5000.0, 26000.0, p=tenth)


def test_stall_speed_scales_with_sqrt_mass(ac):
    v1 = stall_speed(ac, 2000.0, 23000.0).speed
    v2 = stall_speed(ac, 2000.0, 27600.0).speed
    assert v2 / v1 == pytest.approx(math.sqrt(27600.0 / 23000.0), rel=1e-4)


def test_stall_is_at_maximum_lift(ac):
    """Just above V_S the level trim exists; just below it does not."""
    vs = stall_speed(ac, 1000.0, 26000.0)
    op = trim(ac, speed=vs.speed * 1.002, altitude=1000.0, mass=26000.0)
    assert op.residual_norm < 1e-9
    # lift coefficient at the stall equals W/(qbar S) with the thrust share, and alpha sits
    # beyond the attached-flow range (> 12 deg)
    assert math.degrees(vs.alpha) > 12.0
    res = trim_batch(ac, [vs.speed * 0.99], [1000.0], [26000.0])
    assert not res["success"][0] or res["alpha"][0] > vs.alpha


def test_ceilings_residual_rate_of_climb(ac, ceil):
    service, absolute = ceil
    assert service.value < absolute.value
    roc_s = solve_boundary(ac, "roc", 26000.0, service.value).value
    roc_a = solve_boundary(ac, "roc", 26000.0, absolute.value).value
    assert roc_s == pytest.approx(SERVICE_ROC, abs=1e-4)
    assert roc_a == pytest.approx(0.0, abs=1e-4)


def test_gamma_max_consistent_with_excess_thrust(ac):
    """sin(gamma) = (T cos(alpha + mu_T) - D) / W at the full-throttle climb point."""
    mu = math.radians(ac.const["geometry"]["thrust_inclination"])
    for kind in ("gamma_max", "roc"):
        b = solve_boundary(ac, kind, 26000.0, 2000.0)
        op = trim(ac, speed=b.speed, altitude=2000.0, mass=26000.0, throttle=1.0)
        assert op.gamma == pytest.approx(b.gamma, abs=1e-6)
        o = op.outputs
        excess = (o["thrust"] * math.cos(op.alpha + mu) - o["drag"]) / (26000.0 * G0)
        assert math.sin(op.gamma) == pytest.approx(excess, abs=1e-9)


def test_gamma_max_at_stall_speed_and_decreasing_with_altitude(ac):
    prev = None
    for h in (0.0, 1000.0, 3000.0, 6000.0, 9000.0):
        b = solve_boundary(ac, "gamma_max", 26000.0, h)
        vs = stall_speed(ac, h, 26000.0).speed
        # at low altitude at the stall speed (paper, Sect. 4.2); higher up, where the power
        # lapses, the best angle moves to faster speeds (excess thrust peaks above V_S)
        if h <= 1000.0:
            assert 0.97 * vs < b.speed < 1.03 * vs
        assert b.speed >= 0.97 * vs
        if prev is not None:
            assert b.value < prev
        prev = b.value


def test_best_climb_speed_against_a_scan(ac):
    h, m = 3000.0, 26000.0
    b = solve_boundary(ac, "roc", m, h)
    v = np.linspace(70.0, 160.0, 361)
    res = trim_batch(ac, v, h, m, throttle=1.0)
    roc = v * np.sin(res["gamma"])
    roc[~(res["residual_norm"] < 1e-8)] = -np.inf
    assert b.value == pytest.approx(roc.max(), abs=2e-4)
    assert b.speed == pytest.approx(v[int(np.argmax(roc))], abs=0.5)
    assert b.throttle == pytest.approx(1.0, abs=1e-6)


def test_max_speed_is_full_throttle_or_operating_limit(ac):
    for h in (0.0, 8000.0):
        vmax, b, lim = max_speed(ac, h, 26000.0)
        op = trim(ac, speed=b.value * (1 - 1e-6), altitude=h, mass=26000.0)
        assert op.throttle == pytest.approx(1.0, abs=1e-4)
        assert vmax == pytest.approx(min(b.value, lim))
    # V_MO binds at sea level, the thrust limit at 8000 m (for this aircraft)
    assert max_speed(ac, 0.0, 26000.0)[0] == pytest.approx(tas_from_cas(128.6, 0.0), rel=1e-9)
    assert operating_speed_limit(ac, 0.0) == pytest.approx(128.6, rel=1e-6)
    assert max_speed(ac, 8000.0, 26000.0)[1].value < operating_speed_limit(ac, 8000.0)


@pytest.mark.parametrize("kind,altitude", [("stall", 2000.0), ("stall", 12000.0), ("roc", 4000.0),
                                           ("gamma_max", 1000.0), ("ceiling", None)])
def test_sensitivities_against_finite_differences(ac, kind, altitude):
    m = 26000.0
    b = solve_boundary(ac, kind, m, altitude)
    prop = ac.const["propulsion"]
    # sensitivity key -> (design parameter, step, its size per unit of the parameter)
    cases = {"mass_kg": ("zero_fuel_mass", 20.0, 1.0), "wing_area_m2": ("wing_area", 0.2, 1.0),
             "lift_scale": ("lift_scale", 1e-3, 1.0),
             "thermal_power_w": ("thermal_power_scale", 1e-3, prop["thermal_power_sl"]),
             "electric_power_w": ("electric_power_scale", 1e-3, prop["electric_power"])}
    assert set(cases) == set(DESIGN_PARAMS) == set(b.sensitivities)
    base = ac.params.defaults
    for name, (param, step, per) in cases.items():
        p_hi = ac.params.pack({param: PARAMS.view(base)[param] + step})
        p_lo = ac.params.pack({param: PARAMS.view(base)[param] - step})
        # mass: the zero-fuel mass rises at fixed fuel, so the total mass rises with it
        dm = step if param == "zero_fuel_mass" else 0.0
        v_hi = solve_boundary(ac, kind, m + dm, altitude, p=p_hi, x0=b.w).value
        v_lo = solve_boundary(ac, kind, m - dm, altitude, p=p_lo, x0=b.w).value
        fd = (v_hi - v_lo) / (2 * step) / per
        an = b.sensitivities[name]
        assert an == pytest.approx(fd, rel=2e-3, abs=1e-9 * max(1.0, abs(fd))), name


def test_envelope_nlp_vectors_are_named(ac):
    """The NLP's variables, parameters and constraints are the named vectors of equilibrium,
    and a boundary's fields are read from them by name."""
    from hera_sym.analysis import equilibrium as eq

    nlp = eq.envelope_nlp(ac)
    assert nlp.size1_in("x0") == len(eq.ENV_VARS)
    assert nlp.size1_in("p") == len(eq.ENV_PARAMS) == 2 + len(PARAMS) + eq.N_ENV_WEIGHTS
    assert nlp.size1_out("g") == len(eq.ENV_CONSTRAINTS)
    assert eq.ENV_VARS.unit("speed_scaled") == "hm/s" and eq.ENV_SCALE_V == 100.0
    assert eq.ENV_VARS.unit("altitude_scaled") == "km" and eq.ENV_SCALE_H == 1000.0
    w = eq.env_pack({"alpha": 0.1, "delta_e": -0.05, "delta_T": 0.7, "gamma": 0.02,
                     "V": 123.0, "h": 4567.0})
    assert eq.ENV_VARS.unpack(w)["speed_scaled"] == 1.23
    assert eq.env_point(w) == pytest.approx({"alpha": 0.1, "delta_e": -0.05, "delta_T": 0.7,
                                             "gamma": 0.02, "V": 123.0, "h": 4567.0},
                                            rel=1e-15)
    moved = eq.env_pack({"h": 1000.0}, base=w)
    assert eq.env_point(moved)["h"] == 1000.0 and eq.env_point(w)["h"] == 4567.0
    par = eq.ENV_PARAMS.unpack(eq.env_params(10.0, 2.0, ac.p_default,
                                             eq.ENV_WEIGHTS.pack({"weight_roc": -1.0})))
    assert (par["m_ker"], par["m_H2"], par["weight_roc"], par["weight_speed"]) == (
        10.0, 2.0, -1.0, 0.0)
    assert all(par[n] == v for n, v in zip(PARAMS.names, ac.p_default, strict=True))
    with pytest.raises(KeyError, match="unknown"):
        eq.env_pack({"speed": 100.0})
    b = solve_boundary(ac, "roc", 26000.0, 3000.0)
    pt = eq.env_point(b.w)
    assert (b.speed, b.altitude, b.gamma, b.throttle) == (pt["V"], pt["h"], pt["gamma"],
                                                          pt["delta_T"])
    assert b.altitude == pytest.approx(3000.0, abs=1e-9)
    assert b.value == pytest.approx(b.speed * math.sin(b.gamma), rel=1e-9)


def test_electric_power_raises_the_ceiling(ceil):
    service, _ = ceil
    assert service.sensitivities["electric_power_w"] > 0
    assert service.sensitivities["mass_kg"] < 0


# measured accuracy of the committed tables against direct solves off the grid (README)
TABLE_RTOL = {"V_S": 5e-5, "V_min_level": 2e-3, "V_max_thrust": 1e-3, "V_y": 1e-4}
OFF_GRID = [(4500.0, 25100.0), (1700.0, 23300.0), (8600.0, 27000.0), (9500.0, 26200.0),
            (9800.0, 27500.0)]


@pytest.fixture(scope="module")
def ts(ac):
    return load_envelope_tables(ac.dataset.path)


@pytest.mark.parametrize(("h", "m"), OFF_GRID)
def test_envelope_tables_match_direct_solves_off_grid(ac, ts, h, m):
    vs = stall_speed(ac, h, m).speed
    vl = solve_boundary(ac, "min_level", m, h).value
    vt = solve_boundary(ac, "max_level", m, h).value
    vy = solve_boundary(ac, "roc", m, h).speed
    assert float(table_stall_speed(ts, h, m)) == pytest.approx(vs, rel=TABLE_RTOL["V_S"])
    assert float(min_level_speed(ts, h, m)) == pytest.approx(vl, rel=TABLE_RTOL["V_min_level"])
    assert float(max_thrust_speed(ts, h, m)) == pytest.approx(vt, rel=TABLE_RTOL["V_max_thrust"])
    assert float(best_climb_speed(ts, h, m)) == pytest.approx(vy, rel=TABLE_RTOL["V_y"])
    # the protection boundaries: the smooth max/min of the separate limits, biased by at
    # most SPEED_WIDTH ln 2 to the safe side where the two limits meet
    bias = SPEED_WIDTH * math.log(2.0)
    vmin = float(protection_min_speed(ts, h, m))
    assert max(vs, vl) - 0.2 < vmin < max(vs, vl) + bias + 0.2
    vmax = float(protection_max_speed(ts, h, m))
    assert min(vt, operating_speed_limit(ac, h)) - bias - 0.2 < vmax
    assert vmax < min(vt, operating_speed_limit(ac, h)) + 0.2
    # just above V_S (where the curve bends sharply) up to fast cruise
    for v in (1.01 * vs, 1.02 * vs, 1.1 * vs, 1.3 * vs, 1.6 * vs):
        g = trim(ac, speed=v, altitude=h, mass=m, throttle=1.0).gamma
        assert float(gamma_max(ts, h, v, m)) == pytest.approx(g, abs=math.radians(0.05))


def test_minimum_level_speed_above_stall_near_the_ceiling(ac, ts):
    """At 10 000 m and MTOM the 1-g stall needs more than full throttle: the slowest flyable
    level speed is higher, and the protection uses it."""
    vs = stall_speed(ac, 10000.0, ac.mtom)
    assert vs.throttle > 1.05
    vl = solve_boundary(ac, "min_level", ac.mtom, 10000.0)
    assert vl.throttle == pytest.approx(1.0, abs=1e-6)
    assert vl.value > vs.value + 1.0
    assert float(protection_min_speed(ts, 10000.0, ac.mtom)) == pytest.approx(vl.value, abs=0.3)
    # low down both are the same speed, and the protection is V_S + SPEED_WIDTH ln 2
    v0 = stall_speed(ac, 1000.0, ac.mtom).value
    assert float(protection_min_speed(ts, 1000.0, ac.mtom)) == pytest.approx(
        v0 + SPEED_WIDTH * math.log(2.0), abs=0.01)


def test_operating_limit_from_the_atmosphere(ac, ts):
    for h in (0.0, 3000.0, 7000.0, 9000.0):
        assert float(operating_speed(ts, h)) == pytest.approx(operating_speed_limit(ac, h),
                                                              abs=1e-9)
    # V_MO binds low down, so the protection's V_max is V_MO there
    assert float(protection_max_speed(ts, 0.0, 26000.0)) == pytest.approx(128.6, rel=1e-9)


def test_protection_boundaries_symbolic_sx_and_mx(ts):
    import casadi as ca

    for sym in (ca.SX, ca.MX):
        h, v, m = sym.sym("h"), sym.sym("V"), sym.sym("m")
        outs = [protection_min_speed(ts, h, m), protection_max_speed(ts, h, m),
                table_stall_speed(ts, h, m), gamma_max(ts, h, v, m)]
        fun = ca.Function("env", [h, v, m], outs + [ca.jacobian(o, ca.vertcat(h, v, m))
                                                    for o in outs])
        res = fun(6000.0, 120.0, 26000.0)
        floats = [protection_min_speed(ts, 6000.0, 26000.0),
                  protection_max_speed(ts, 6000.0, 26000.0),
                  table_stall_speed(ts, 6000.0, 26000.0), gamma_max(ts, 6000.0, 120.0, 26000.0)]
        for a, b in zip(res[:4], floats, strict=True):
            assert float(a) == pytest.approx(float(b), rel=1e-12)
        assert all(np.all(np.isfinite(np.array(r))) for r in res)
        # stall speed grows with altitude and mass; gamma_max falls with altitude
        dvs = np.array(res[6]).ravel()
        assert dvs[0] > 0 and dvs[2] > 0 and np.array(res[7]).ravel()[0] < 0


def _copy_tables(ac, tmp_path):
    import shutil

    for fname, _, _ in ENVELOPE_FILES.values():
        shutil.copy(ac.dataset.path / fname, tmp_path / fname)
    shutil.copy(ac.dataset.path / "aircraft.toml", tmp_path / "aircraft.toml")


def _corrupt(path, line, value):
    lines = path.read_text().splitlines()
    cells = lines[line - 1].split(",")
    cells[-1] = value
    lines[line - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(("fname", "line", "value", "words"), [
    ("envelope_max_thrust_speed.csv", 7, "1e30", ["line 7", "plausible range"]),
    ("envelope_best_climb_speed.csv", 3, "-5", ["line 3", "plausible range"]),
    ("envelope_best_climb_speed.csv", 4, "20", ["line 4", "below the stall speed"]),
    ("envelope_stall_speed.csv", 2, "6500", ["line 2", "plausible range"]),
    ("envelope_gamma_max.csv", 10, "5.7", ["line 10", "plausible range"]),
])
def test_envelope_reader_refuses_implausible_values(ac, tmp_path, fname, line, value, words):
    _copy_tables(ac, tmp_path)
    _corrupt(tmp_path / fname, line, value)
    with pytest.raises(DataError) as err:
        load_envelope_tables(tmp_path)
    msg = str(err.value)
    assert "\n" not in msg and fname in msg
    for w in words:
        assert w in msg, msg


def test_envelope_reader_refuses_an_axis_in_the_wrong_unit(ac, tmp_path):
    _copy_tables(ac, tmp_path)
    path = tmp_path / "envelope_stall_speed.csv"
    lines = path.read_text().splitlines()
    # masses in tonnes under a [kg] header
    out = [lines[0]] + [",".join([c.split(",")[0], f"{float(c.split(',')[1]) / 1e3:g}",
                                  c.split(",")[2]]) for c in lines[1:]]
    path.write_text("\n".join(out) + "\n")
    with pytest.raises(DataError, match="axis 'mass \\[kg\\]'"):
        load_envelope_tables(tmp_path)


def test_envelope_reader_needs_the_operating_limits(ac, tmp_path):
    _copy_tables(ac, tmp_path)
    (tmp_path / "aircraft.toml").unlink()
    with pytest.raises(DataError, match="limits="):
        load_envelope_tables(tmp_path)
    ts = load_envelope_tables(tmp_path, limits=(128.6, 0.55))
    assert ts.vmo_cas == 128.6 and ts.mmo == 0.55


def test_envelope_grid_and_json(ac, capsys):
    env = envelope(ac, 26000.0, n_altitudes=8)
    assert np.all(np.diff(env.stall_speed) > 0)
    assert np.all(np.diff(env.max_roc) < 0)
    assert np.all(env.stall_speed <= env.best_climb_speed)
    assert np.all(env.best_climb_speed <= env.max_speed)
    assert main(["envelope", "--mass", "26000", "--n-altitudes", "6", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("mass_kg", "altitude_m", "stall_speed_mps", "max_speed_mps", "max_roc_mps",
                "best_climb_speed_mps", "gamma_max_deg", "service_ceiling_m",
                "absolute_ceiling_m", "sensitivities"):
        assert key in out
    assert len(out["stall_speed_mps"]) == 6
    assert out["service_ceiling_m"] < out["absolute_ceiling_m"]
    for name in ("per_mass_kg", "per_wing_area_m2", "per_lift_scale", "per_thermal_power_w",
                 "per_electric_power_w"):
        assert math.isfinite(out["sensitivities"]["service_ceiling_m"][name])


@pytest.mark.parametrize("mass,word", [("30000", "maximum take-off"), ("20000", "zero-fuel")])
def test_envelope_refuses_mass_outside_limits(mass, word, capsys):
    assert main(["envelope", "--mass", mass]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0] and "--mass" in err[0]


def test_envelope_figure_draws_trajectories(ac, tmp_path):
    from hera_sym.plots.envelope import envelope_figure

    env = envelope(ac, 26000.0, n_altitudes=6)
    v = np.linspace(90.0, 110.0, 20)
    h = np.linspace(1000.0, 6000.0, 20)
    path = tmp_path / "env.png"
    fig = envelope_figure(ac, env, path, trajectories=[("climb S-E", v, h)])
    assert path.stat().st_size > 10_000 and path.with_suffix(".svg").is_file()
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert "climb S-E" in lines
    np.testing.assert_allclose(lines["climb S-E"].get_xdata(), v)
    # the stall and maximum-speed boundaries are drawn from the solved envelope
    np.testing.assert_allclose(lines["stall speed $V_S$ (1 g)"].get_xdata(), env.stall_speed)
