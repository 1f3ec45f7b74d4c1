"""One table of output metadata: each block declares its outputs (name, unit, description)
as a named vector in its own module; the plant, the actuated plant and the closed loop
produce exactly the declared outputs, and the CSV headers and the FMU's variables are made
from that table."""

from __future__ import annotations

import pytest

from hera_sym.control.closed_loop import CL_OUTPUTS, closed_loop
from hera_sym.model.actuated import ACTUATED_OUTPUTS, actuated_plant
from hera_sym.model.plant import OUTPUTS


def test_each_model_produces_exactly_its_declared_outputs(ac):
    assert set(ac.output_names) == set(OUTPUTS.names)
    assert set(actuated_plant(ac).output_names) == set(ACTUATED_OUTPUTS.names)
    assert set(closed_loop(ac).output_names) == set(CL_OUTPUTS.names)


@pytest.mark.parametrize("table", [OUTPUTS, ACTUATED_OUTPUTS, CL_OUTPUTS],
                         ids=lambda t: t.name)
def test_every_output_has_a_unit_and_a_description(table):
    for s in table:
        assert s.unit and s.description and not s.description.startswith("output "), s


def test_csv_header_units_come_from_the_table(ac, tmp_path):
    from hera_sym.sim.scenarios import load_scenario
    from hera_sym.sim.simulator import simulator

    sim = simulator(ac)
    res = sim.run(load_scenario("decoupling-speed"))
    res.write_csv(tmp_path / "t.csv")
    header = (tmp_path / "t.csv").read_text().splitlines()[0].split(",")
    units = dict(h[:-1].split(" [", 1) for h in header)
    for name in res.y:
        assert units[name] == CL_OUTPUTS.unit(name), name


@pytest.mark.parametrize("what", ["closed-loop", "plant"])
def test_fmu_variables_come_from_the_table(ac, what):
    from hera_sym.export.fmu import closed_loop_model, plant_model

    model = (closed_loop_model(ac, None, None, None, None) if what == "closed-loop"
             else plant_model(ac, None, None, None))
    table = CL_OUTPUTS if what == "closed-loop" else ACTUATED_OUTPUTS
    assert len(model.outputs) == len(table)  # every declared output is an FMU variable
    for s in model.outputs:
        ref = table.signal(s.name)
        assert (s.unit, s.description, s.default) == (ref.unit, ref.description, 0.0)


def test_csv_times_and_setpoints_keep_their_digits(ac, tmp_path):
    """The time column and the setpoints carry ten significant digits: a run past 10000 s on
    a sub-second grid reads back its own times (six digits wrote 10000.75 s as 10000.8)."""
    import csv
    from dataclasses import replace

    import numpy as np

    from hera_sym.sim.scenarios import load_scenario
    from hera_sym.sim.simulator import simulator

    res = simulator(ac).run(load_scenario("decoupling-speed"))
    late = replace(res, t=res.t * 2.5 + 10000.0,
                   setpoints=res.setpoints + np.array([0.0689, 0.0012, 0, 0, 0]))
    late.write_csv(tmp_path / "t.csv")
    with (tmp_path / "t.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["t [s]"]) for r in rows] == late.t.tolist()
    np.testing.assert_allclose([float(r["h_c [m]"]) for r in rows], late.setpoint("h_c"),
                               rtol=1e-10)
    assert float(rows[3]["t [s]"]) == 10000.75
    # every setpoint in force, as the guide says (the split and track_vy were left out)
    from hera_sym.control.closed_loop import SETPOINTS

    for sig in SETPOINTS:
        np.testing.assert_allclose([float(r[f"{sig.name} [{sig.unit}]"]) for r in rows],
                                   late.setpoint(sig.name), rtol=1e-10)
    assert [int(r["phase [-]"]) for r in rows] == late.phase.tolist()
