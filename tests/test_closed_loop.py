"""The closed loop: smoothness, bumpless trims, signs, stability, named parameters."""

import json
import math
import os
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from graph_check import nonsmooth_operations
from readme import assert_quoted

from hera_sym.analysis.trim import trim
from hera_sym.control.closed_loop import (
    CL_STATES,
    INIT_PARAMS,
    INTEGRATORS,
    SETPOINTS,
    closed_loop,
)
from hera_sym.control.gain_schedule import load_gain_set
from hera_sym.control.parameters import CONTROLLER, load_controller, write_controller
from hera_sym.core.errors import DataError
from hera_sym.model.actuated import ACTUATED_STATES, ACTUATORS
from hera_sym.model.atmosphere import G0
from hera_sym.model.plant import PARAMS, STATES
from hera_sym.sim.scenarios import Phase, Scenario
from hera_sym.sim.simulator import simulator


@pytest.fixture(scope="module")
def cl(ac):
    return closed_loop(ac)


@pytest.fixture(scope="module")
def sim(ac):
    s = simulator(ac)
    return s, s.controller()  # (simulator, controller defaults)


def test_closed_loop_graph_is_smooth(cl):
    """No switch, comparison, min/max, abs or linear table anywhere in the closed loop and in
    the functions it calls (B-spline tables only)."""
    assert nonsmooth_operations(cl.f) == []
    assert nonsmooth_operations(cl.outputs) == []
    assert nonsmooth_operations(cl.jacobian()) == []


def test_the_graph_check_would_see_a_switch(cl):
    """The walk is not vacuous: the same closed loop with one fmax in it is flagged."""
    x, r, c, p = cl.x_sym, cl.r_sym, cl.c_sym, cl.p_sym
    bad = ca.Function("bad", [x, r, c, p], [ca.fmax(cl.xdot_sym, 0.0)])
    assert any("OP_FMAX" in s for s in nonsmooth_operations(bad))


def test_vectors_are_named(cl):
    assert CL_STATES.names[-4:] == ("xi_T", "xi_L", "xi_e", "xi_dT")
    assert cl.f.size1_in(0) == len(CL_STATES) and cl.f.size1_in(2) == len(CONTROLLER)
    assert SETPOINTS.names == ("h_c", "V_c", "track_vy", "Phi_c", "split_command")
    assert set(cl.output_names) >= {"gamma_c", "accel_c", "T_c", "theta_c", "E_dot", "L_dot",
                                    "sigma_vmin", "sigma_vmax", "soecp", "poecp", "P_TE",
                                    "P_EM", "Phi", "fuel_kerosene", "fuel_h2",
                                    "speed_ratio_stall"}


def test_the_start_s_layouts_are_concatenations():
    """ClosedLoop.initial_state builds its vectors by concatenation: the state of the plant
    and the actuators, then the integrators; the start's parameters, the actuated state then
    the setpoints, controller and plant parameters."""
    assert ACTUATED_STATES.names == STATES.names + ACTUATORS.names
    assert CL_STATES.names == ACTUATED_STATES.names + INTEGRATORS.names
    assert INIT_PARAMS.names == (ACTUATED_STATES.names + SETPOINTS.names + CONTROLLER.names
                                 + PARAMS.names)


def test_the_start_by_name_and_by_buffers_agree(ac, cl):
    """The start through numpy buffers and concatenations equals the start packed by name
    and called through DMs, to the bit."""
    c = cl.controller_defaults()
    op = trim(ac, speed=98.0, altitude=1500.0, mass=25500.0)
    r = SETPOINTS.pack({"h_c": op.altitude, "V_c": op.speed})
    act = {**STATES.unpack(op.x), **ACTUATORS.unpack(op.u)}
    y0 = dict(zip(("thrust", "mass", "E_dot", "L_dot", "theta", "delta_e", "delta_T"),
                  np.array(cl.start_guess()(CL_STATES.pack(act, base=np.zeros(
                      len(CL_STATES))), r, c, op.p)).ravel().tolist(), strict=True))
    k_tp = CONTROLLER.view(c).K_TP
    guess = INTEGRATORS.pack({"xi_T": y0["thrust"] / (y0["mass"] * G0) + k_tp * y0["E_dot"],
                              "xi_L": y0["theta"] - k_tp * y0["L_dot"],
                              "xi_e": y0["delta_e"], "xi_dT": y0["delta_T"]})
    par = INIT_PARAMS.pack({**act, **SETPOINTS.unpack(r), **CONTROLLER.unpack(c),
                            **PARAMS.unpack(op.p)})
    xi = np.array(cl.start_rootfinder()(x0=guess, p=par)["x"]).ravel()
    by_name = CL_STATES.pack({**act, **INTEGRATORS.unpack(xi)})
    assert np.array_equal(cl.initial_state(op, c), by_name)


def test_a_start_with_a_short_controller_vector_is_refused_in_one_line(ac, cl):
    op = trim(ac, speed=105.0, altitude=3000.0, mass=26000.0)
    with pytest.raises(ValueError, match=r"parameters p have \d+ entries, expected \d+"):
        cl.initial_state(op, cl.controller_defaults()[:-1])


# points over altitude and mass where the paper's protection sigmoids (Eq. 24-25, tanh tails
# that never vanish) add less than 2e-5 g to (Vdot/g)_c; nearer V_min or V_max they command a
# small steady acceleration by design, and the aircraft follows it
HOLD_POINTS = [(92.0, 500.0, 26000.0), (98.0, 1500.0, 27000.0), (105.0, 3000.0, 26000.0),
               (110.0, 4000.0, 26000.0), (118.0, 6000.0, 24500.0)]


@pytest.mark.parametrize("speed, altitude, mass", HOLD_POINTS)
def test_start_from_a_trim_is_bumpless(ac, sim, speed, altitude, mass):
    """Unchanged setpoints: altitude within 0.05 m and speed within 0.005 m/s for 60 s while
    the aircraft burns fuel."""
    s, c = sim
    op = trim(ac, speed=speed, altitude=altitude, mass=mass)
    e = s.cl.evaluate(s.cl.initial_state(op, c), SETPOINTS.pack({"h_c": altitude,
                                                                  "V_c": speed}), c, op.p)
    assert abs(0.1 * (e["sigma_vmin"] - e["sigma_vmax"])) < 2e-5  # the premise
    sc = Scenario(name="hold", description="", path=None, duration_s=60.0, output_step_s=0.5,
                  speed_mps=speed, altitude_m=altitude, mass_kg=mass,
                  phases=(Phase(altitude_m=altitude, speed_mps=speed),))
    res = s.run(sc, c)
    assert not res.error
    assert np.max(np.abs(res.y["h"] - altitude)) < 0.05
    assert np.max(np.abs(res.y["V"] - speed)) < 0.005
    burnt = res.y["mass"][0] - res.y["mass"][-1]
    assert burnt > 1.0  # kg: the mass really changes while it holds


def test_the_bumpless_figures_the_readme_quotes(ac, sim):
    """The largest altitude and speed excursions over the five hold points, at the digits
    the README quotes."""
    s, c = sim
    dh = dv = 0.0
    for speed, altitude, mass in HOLD_POINTS:
        sc = Scenario(name="hold", description="", path=None, duration_s=60.0,
                      output_step_s=0.5, speed_mps=speed, altitude_m=altitude, mass_kg=mass,
                      phases=(Phase(altitude_m=altitude, speed_mps=speed),))
        res = s.run(sc, c)
        dh = max(dh, float(np.max(np.abs(res.y["h"] - altitude))))
        dv = max(dv, float(np.max(np.abs(res.y["V"] - speed))))
    assert_quoted(f"the aircraft holds altitude within {dh:.2g} m and speed within {dv:.2g} m/s "
                  "for 60 s while it burns fuel")


def test_initial_state_zeroes_every_controller_and_actuator_rate(ac, cl):
    c = cl.controller_defaults()
    op = trim(ac, speed=105.0, altitude=3000.0, mass=26000.0)
    x0 = cl.initial_state(op, c)
    r = SETPOINTS.pack({"h_c": 3000.0, "V_c": 105.0})
    xdot = np.array(cl.f(x0, r, c, op.p)[0]).ravel()
    for name in ("u", "w", "q", "theta", "delta_e", "delta_T", "xi_e", "xi_dT"):
        assert abs(CL_STATES.view(xdot)[name]) < 1e-9, name
    # the TECS integrators see only the protection's tanh tail (Eq. 23-25), a steady
    # (Vdot/g)_c of 1e-5 here
    e = cl.evaluate(x0, r, c, op.p)
    k_ti = CONTROLLER.view(c).K_TI
    assert CL_STATES.view(xdot).xi_T == pytest.approx(k_ti * e["accel_c"], abs=1e-12)
    assert CL_STATES.view(xdot).xi_L == pytest.approx(-k_ti * e["accel_c"], abs=1e-12)
    assert abs(e["accel_c"]) < 2e-5


def test_the_supervisory_split_is_the_decks_when_off_and_the_commands_when_on(ac, cl):
    """split_command = 0 gives the deck's power plant to the last bit whatever Phi_c says;
    = 1 flies Phi_c (same shaft power and thrust, the fuel flows shifted); a command beyond
    the motors' rating is held smoothly at it; halfway blends the two."""
    c = cl.controller_defaults()
    op = trim(ac, speed=120.0, altitude=4000.0, mass=26000.0)
    x0 = cl.initial_state(op, c)
    base = {"h_c": 4000.0, "V_c": 120.0}
    deck = cl.evaluate(x0, SETPOINTS.pack(base), c, op.p)
    off = cl.evaluate(x0, SETPOINTS.pack({**base, "Phi_c": 0.9}), c, op.p)
    assert off == deck  # bit for bit
    on = cl.evaluate(x0, SETPOINTS.pack({**base, "Phi_c": 0.3, "split_command": 1.0}), c, op.p)
    assert on["Phi"] == pytest.approx(0.3, abs=1e-6)
    assert on["thrust"] == deck["thrust"] and on["P_sh"] == deck["P_sh"]
    assert deck["Phi"] > 0.5  # the deck flies more electric here: the command burns more
    assert on["mdot_ker"] > deck["mdot_ker"] and on["mdot_h2"] < deck["mdot_h2"]
    half = cl.evaluate(x0, SETPOINTS.pack({**base, "Phi_c": 0.3, "split_command": 0.5}), c,
                       op.p)
    assert half["P_EM"] == pytest.approx(0.5 * (on["P_EM"] + deck["P_EM"]), rel=1e-12)
    full = cl.evaluate(x0, SETPOINTS.pack({**base, "Phi_c": 1.0, "split_command": 1.0}), c,
                       op.p)
    assert full["P_EM_max"] - 1e3 < full["P_EM"] <= full["P_EM_max"] * (1 + 1e-12)


def test_positive_altitude_step_pitches_up_and_adds_thrust(ac, cl):
    c = cl.controller_defaults()
    op = trim(ac, speed=105.0, altitude=3000.0, mass=26000.0)
    x0 = cl.initial_state(op, c)
    hold = cl.evaluate(x0, SETPOINTS.pack({"h_c": 3000.0, "V_c": 105.0}), c, op.p)
    step = SETPOINTS.pack({"h_c": 3010.0, "V_c": 105.0})
    xdot = np.array(cl.f(x0, step, c, op.p)[0]).ravel()
    after = cl.evaluate(x0, step, c, op.p)
    assert after["gamma_c"] > 0.0
    # the integrators move the commands: more thrust, nose up
    assert CL_STATES.view(xdot).xi_T > 0.0 and CL_STATES.view(xdot).xi_L > 0.0
    dt = 0.5
    x1 = x0 + dt * xdot
    later = cl.evaluate(x1, step, c, op.p)
    assert later["T_c"] > hold["T_c"] and later["theta_c"] > hold["theta_c"]


def test_scheduled_closed_loop_is_stable_where_it_starts_and_where_it_rests(ac, sim):
    """Exact closed-loop Jacobian at each designed point of the gain grid, at the trim start
    and at the loop's own equilibrium with the setpoints held (a long hold, then Newton):
    every eigenvalue in the left half plane (x_E and the fuel masses excluded) at both. Most
    starts are not equilibria (a protection tail, the 100 m altitude floor): the README
    quotes the largest real parts, the count and where the equilibrium moves most."""
    from hera_sym.sim.equilibria import MOVED_SPEED_MPS, grid_poles

    s, c = sim
    pts = grid_poles(s, load_gain_set(), c)
    start = max(float(np.max(p.start_poles.real)) for p in pts)
    rest = max(float(np.max(p.rest_poles.real)) for p in pts)
    assert len(pts) > 30 and start < -1e-3 and rest < -1e-3
    for p in pts:  # a rest state is an equilibrium: every rate but the drifting ones is 0
        assert np.all(np.isfinite(p.rest_poles))
    moved = [p for p in pts if p.moved]
    far = max(pts, key=lambda p: abs(p.rest_speed_mps - p.speed_mps))
    def minus(v):  # the README's minus sign
        return f"{v:.3f}".replace("-", "\u2212")

    assert_quoted(f"largest real part {minus(start)} 1/s at the trim starts and "
                  f"{minus(rest)} 1/s at the loop's own equilibria; {len(moved)} of the "
                  f"{len(pts)} starts are not "
                  f"equilibria (the loop moves more than {MOVED_SPEED_MPS:g} m/s or")
    assert_quoted(f"{far.speed_mps:.0f} m/s at {far.altitude_m:.0f} m rests at "
                  f"{far.rest_speed_mps:.1f} m/s and {far.rest_altitude_m:.0f} m")


def test_parameters_change_without_rebuilding(ac, sim):
    s, c = sim
    integrator = s.integrator
    sc = Scenario(name="step", description="", path=None, duration_s=40.0, output_step_s=0.5,
                  speed_mps=105.0, altitude_m=3000.0, mass_kg=26000.0,
                  phases=(Phase(altitude_m=3010.0, speed_mps=105.0),))
    slow = c.copy()
    CONTROLLER.view(slow).K = 0.02
    a, b = s.run(sc, c), s.run(sc, slow)
    assert s.integrator is integrator
    assert simulator(ac) is s
    # a lower commands gain climbs more slowly
    assert b.y["h"][-1] < a.y["h"][-1] - 1.0


def test_controller_file_overrides_and_validates(tmp_path, ac):
    base = load_controller(ac.dataset.path)
    user = tmp_path / "mine.toml"
    user.write_text('K_TP = { value = 1.5, unit = "-" }\ntheta_c_max = { value = 12, unit = '
                    '"deg" }\n')
    got = load_controller(ac.dataset.path, user)
    assert CONTROLLER.view(got).K_TP == 1.5
    assert CONTROLLER.view(got).theta_c_max == pytest.approx(math.radians(12.0))
    assert CONTROLLER.view(got).K == CONTROLLER.view(base).K
    # a written file reads back exactly
    out = write_controller(tmp_path / "all.toml", got)
    assert np.array_equal(load_controller(ac.dataset.path, out), got)


def test_a_controller_file_is_read_again_once_edited(tmp_path, ac):
    """Files read before are kept by path, size and modification time: an edit in place, of
    the same size, is read afresh; a result handed out and changed leaves the next one be."""
    user = tmp_path / "mine.toml"
    user.write_text('K_TP = { value = 1.5, unit = "-" }\n')
    first = load_controller(ac.dataset.path, user)
    first[:] = 0.0  # the caller's array: the kept values stay as read
    again = load_controller(ac.dataset.path, user)
    assert CONTROLLER.view(again).K_TP == 1.5
    assert CONTROLLER.view(again).K == CONTROLLER.view(load_controller(ac.dataset.path)).K
    user.write_text('K_TP = { value = 1.6, unit = "-" }\n')
    st = user.stat()
    os.utime(user, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))  # a later write
    assert CONTROLLER.view(load_controller(ac.dataset.path, user)).K_TP == 1.6


@pytest.mark.parametrize("text, match", [
    ('K_XX = { value = 1.0, unit = "-" }', "unknown key 'K_XX'"),
    ('K_TP = { value = 1.0, unit = "1/s" }', "K_TP unit: '1/s', expected one of '-'"),
    ('theta_c_max = { value = 15.0, unit = "rad" }', "outside the plausible range"),
    ('K = { value = nan, unit = "1/s" }', "not a finite number"),
    ('K = 0.1', "expected { value"),
    ('K = { value = 0.1 ', "not valid TOML"),
])
def test_bad_controller_files_get_one_line_errors(tmp_path, ac, text, match):
    user = tmp_path / "bad.toml"
    user.write_text(text + "\n")
    with pytest.raises(DataError, match=match) as err:
        load_controller(ac.dataset.path, user)
    assert str(user) in str(err.value) and "\n" not in str(err.value)


def test_each_block_reads_exactly_the_inputs_it_declares(ac, monkeypatch):
    """The commands generator, the TECS core and the inner loops each declare, in their own
    module, the plant measurements and the controller parameters they read (the actuators:
    their positions and the commands); the closed loop hands each block exactly those (by
    name), and each block reads every one of them."""
    import hera_sym.control.closed_loop as cl_mod
    from hera_sym.control import commands, inner_loops, tecs
    from hera_sym.model import actuated

    class Recording(dict):
        def __init__(self, d):
            super().__init__(d)
            self.read = set()

        def __getitem__(self, k):
            self.read.add(k)
            return super().__getitem__(k)

    blocks = {"normalized_commands": (2, commands.COMMAND_MEASUREMENTS,
                                      commands.COMMAND_PARAMETERS),
              "tecs_core": (2, tecs.TECS_MEASUREMENTS, tecs.TECS_PARAMETERS),
              "inner_loops": (3, inner_loops.INNER_LOOP_MEASUREMENTS,
                              inner_loops.INNER_LOOP_PARAMETERS),
              # (const, positions, commands): the positions at 1, the commands at 2
              "actuator_rates": (1, actuated.ACTUATOR_MEASUREMENTS, None)}
    seen = {}
    for name, (i_meas, _, _) in blocks.items():
        real = getattr(cl_mod, name)

        def wrapped(*args, _real=real, _name=name, _i=i_meas):
            args = list(args)
            j = 2 if _name == "actuator_rates" else 0  # the commands, or the parameters
            args[j], args[_i] = Recording(args[j]), Recording(args[_i])
            out = _real(*args)
            seen[_name] = (set(args[_i]), args[_i].read, set(args[j]), args[j].read)
            return out
        monkeypatch.setattr(cl_mod, name, wrapped)
    cl_mod.ClosedLoop(ac)
    for name, (_, meas, params) in blocks.items():
        given_m, read_m, given_c, read_c = seen[name]
        assert given_m == read_m == set(meas.names), name
        second = actuated.COMMANDS if params is None else params
        assert given_c == read_c == set(second.names), name


def test_a_dataset_whose_aircraft_changed_since_its_gains_is_not_flown(tmp_path):
    """The dataset's own gain set records the fingerprint of the aircraft data it was designed
    for: after an edit of aircraft.toml the closed loop is refused in one line saying how to
    regenerate the set (it flew the old gains without a word)."""
    import shutil

    from hera_sym.control.closed_loop import ClosedLoop
    from hera_sym.model.data import DEFAULT_DATASET
    from hera_sym.model.plant import Aircraft

    ds = tmp_path / "ds"
    shutil.copytree(DEFAULT_DATASET, ds)
    ClosedLoop(Aircraft.load(ds))  # a copy as shipped flies
    toml = ds / "aircraft.toml"
    toml.write_text(toml.read_text().replace("max_operating_cas = { value = 128.6",
                                             "max_operating_cas = { value = 128.5", 1))
    with pytest.raises(DataError) as err:
        ClosedLoop(Aircraft.load(ds))
    msg = str(err.value)
    assert msg.startswith(f"{ds / 'gains'}: the gains were designed for other aircraft data")
    assert f"'hera-sym gains --dataset {ds} --out {ds / 'gains'}'" in msg and "\n" not in msg


@pytest.mark.parametrize(("edit", "words"), [
    ("delete", ["envelope.json: file not found"]),
    ("fingerprint", ["the envelope tables were computed for other aircraft data"]),
    ("wing_area", ["the envelope tables were computed for wing_area = 70.0, not the "
                   "dataset's 65.6"]),
    ("format", ["key 'format' is 'hera-envelope-tables/0'"]),
    ("not json", ["envelope.json: not valid JSON"]),
])
def test_envelope_tables_not_made_for_the_dataset_are_not_flown(tmp_path, edit, words):
    """The dataset's own envelope tables (the protection's V_S, V_min, V_max and gamma_max
    schedules) record what they were computed for (envelope.json: the dataset fingerprint and
    the design parameters). Tables without that record, or made for other aircraft data or
    another design, are refused in one line naming the command that regenerates them (they
    were flown silently: only the gain set was checked)."""
    import shutil

    from hera_sym.control.closed_loop import ClosedLoop
    from hera_sym.model.data import DEFAULT_DATASET
    from hera_sym.model.plant import Aircraft

    ds = tmp_path / "ds"
    shutil.copytree(DEFAULT_DATASET, ds)
    record = ds / "envelope.json"
    doc = json.loads(record.read_text())
    if edit == "delete":
        record.unlink()
    elif edit == "fingerprint":
        doc["dataset_sha256"] = "0" * 64
    elif edit == "wing_area":
        doc["design_parameters"]["wing_area"] = 70.0
    elif edit == "format":
        doc["format"] = "hera-envelope-tables/0"
    if edit in ("fingerprint", "wing_area", "format"):
        record.write_text(json.dumps(doc))
    if edit == "not json":
        record.write_text("{")
    with pytest.raises(DataError) as err:
        ClosedLoop(Aircraft.load(ds))
    msg = str(err.value)
    assert all(w in msg for w in words), msg
    assert f"'hera-sym envelope --dataset {ds} --write-tables {ds}'" in msg and "\n" not in msg


def _design_folders(tmp_path):
    """Copies of the dataset's envelope tables (with their record) and gain set, as a
    design's folders (a study's) hold them."""
    import shutil

    from hera_sym.analysis.envelope_tables import ENVELOPE_FILES, ENVELOPE_RECORD
    from hera_sym.model.data import DEFAULT_DATASET

    env, gains = tmp_path / "envelope", tmp_path / "gains"
    env.mkdir()
    for name in [f for f, _, _ in ENVELOPE_FILES.values()] + [ENVELOPE_RECORD]:
        shutil.copy(Path(DEFAULT_DATASET) / name, env / name)
    shutil.copytree(Path(DEFAULT_DATASET) / "gains", gains)
    return env, gains


@pytest.mark.parametrize(("edit", "words"), [
    ("envelope fingerprint", ["envelope: the envelope tables were computed for other aircraft "
                              "data", "(a study's: run the study again)"]),
    ("envelope record", ["envelope.json: file not found", "run the study again"]),
    ("gains fingerprint", ["gains: the gains were designed for other aircraft data",
                           "(a study's: run the study again)"]),
])
def test_a_designs_folders_made_for_other_aircraft_data_are_not_flown(tmp_path, edit, words):
    """Table folders given to the closed loop (a design's: a study's, or a user's through
    the Python interface) are checked against the aircraft data by their records as the
    dataset's own are: tables made for other aircraft data were flown without a word. Their
    design parameters are the design's own, which the closed loop does not know: tables made
    for other design parameters are flown (the study keys its folders by them)."""
    from hera_sym.control.closed_loop import ClosedLoop
    from hera_sym.model.plant import Aircraft

    ac = Aircraft.load()
    env, gains = _design_folders(tmp_path)
    record = env / "envelope.json"
    doc = json.loads(record.read_text())
    doc["design_parameters"]["wing_area"] = 70.0  # another design's tables: flown
    record.write_text(json.dumps(doc))
    cl = ClosedLoop(ac, env, gains)
    assert cl.envelope_folder == env and cl.gains_folder == gains
    if edit == "envelope fingerprint":
        doc["dataset_sha256"] = "0" * 64
        record.write_text(json.dumps(doc))
    elif edit == "envelope record":
        record.unlink()
    else:
        gdoc = json.loads((gains / "records.json").read_text())
        gdoc["dataset_sha256"] = "0" * 64
        (gains / "records.json").write_text(json.dumps(gdoc))
    with pytest.raises(DataError) as err:
        ClosedLoop(ac, env, gains)
    msg = str(err.value)
    assert all(w in msg for w in words) and "\n" not in msg, msg
    assert "hera-sym envelope" not in msg and "hera-sym gains" not in msg  # the dataset's


def test_the_bundled_envelope_record_is_what_the_tables_are_written_with():
    """The committed envelope.json is the record write_envelope_tables writes for the bundled
    dataset: it fails when the aircraft data changed after the envelope tables were made
    (regenerate them with 'make tables')."""
    from hera_sym.analysis.envelope_tables import ENVELOPE_RECORD, envelope_record
    from hera_sym.model.plant import Aircraft

    ac = Aircraft.load()
    committed = (ac.dataset.path / ENVELOPE_RECORD).read_text(encoding="utf-8")
    assert committed == json.dumps(envelope_record(ac), indent=1) + "\n"
