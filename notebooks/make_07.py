"""Write ``notebooks/07_fmu_export.ipynb`` (stored without outputs).

    python notebooks/make_07.py

The notebook imports the installed ``hera_sym`` package, exports the closed loop as an FMI 2.0
Model Exchange FMU (``hera-sym fmu``), loads it in FMPy and runs it beside ``hera-sym sim``. With
``HERA_SMALL=1`` in the environment (the tests) it runs ``decoupling-altitude`` only (a few
seconds, most of it the C compiler); otherwise ``climb-stall-protection`` as well.
"""

from pathlib import Path

from nbbuild import write

OUT = Path(__file__).resolve().parent / "07_fmu_export.ipynb"

CELLS = [
    ("md", r"""
# 07 — The closed loop as an FMU (FMI 2.0 Model Exchange), run in FMPy

The paper writes every switch of its controller as a smooth function so that the flight
mechanics and the flight control can be exported as Functional Mock-up Units for other
platforms (Sect. 1, 4.2, 6). `hera-sym fmu` exports the same `casadi.Function` that `hera-sym sim`
integrates: CasADi generates its C code (tables, gains and envelope embedded), hera's FMI 2.0
wrapper adds the entry points, the system C compiler builds the binary. The FMU has no event
indicators, needs no Python and no files at run time; its inputs are the setpoints `h_c`,
`V_c`, `track_vy` (and the supervisory power split `Phi_c`, `split_command`), the controller
parameters are tunable parameters.

From the shell: `hera-sym fmu --out hera_closed_loop.fmu` (or `--what plant`). Here the same
through the library, into a temporary folder. Set `HERA_SMALL=1` for one scenario only.
"""),
    ("code", r"""
%matplotlib inline
import os
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from hera_sym.export.fmu import export_fmu, replay_inputs
from hera_sym.model.plant import Aircraft
from hera_sym.sim.scenarios import load_scenario
from hera_sym.sim.simulator import simulator

SMALL = os.environ.get("HERA_SMALL", "").strip() not in ("", "0")
SCENARIOS = ["decoupling-altitude"] + ([] if SMALL else ["climb-stall-protection"])
plt.rcParams["figure.dpi"] = 60 if SMALL else 90

ac = Aircraft.load()
folder = Path(tempfile.mkdtemp(prefix="hera-fmu-"))
exported = export_fmu(ac, "closed-loop", folder / "hera_closed_loop.fmu")
s = exported.summary()
print(f"{s['file']}: {s['size_bytes'] / 1e6:.1f} MB, exported in {s['export_time_s']:.1f} s "
      f"(C compiler {s['compile_time_s']:.1f} s)")
print("validate_fmu problems:", validate_fmu(str(exported.path)))
md = read_model_description(str(exported.path))
print(f"{len(md.modelVariables)} variables, {md.numberOfEventIndicators} event indicators")
print("inputs:", [v.name for v in md.modelVariables if v.causality == "input"])
print("outputs:", [o.variable.name for o in md.outputs])
"""),
    ("md", r"""
## The FMU beside `hera-sym sim`

`replay_inputs(res)` gives the initial state of a `hera-sym sim` result (the bumpless start at the
scenario's trim) as FMU start values and its setpoint schedule as FMU inputs (piecewise
constant); FMPy integrates the FMU with CVode.
"""),
    ("code", r"""
sim = simulator(ac)
c = sim.controller()
for name in SCENARIOS:
    res = sim.run(load_scenario(name), c)
    start, inputs = replay_inputs(res)
    out = simulate_fmu(str(exported.path), stop_time=float(res.t[-1]), solver="CVode",
                       relative_tolerance=1e-8, output_interval=float(res.t[1] - res.t[0]),
                       start_values=start, input=inputs, output=["h", "V", "Phi", "theta"])
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    axes[0].plot(res.t, res.y["h"], lw=3, alpha=0.5, label="hera-sym sim")
    axes[0].plot(out["time"], out["h"], "k--", lw=1, label="FMU in FMPy")
    axes[0].set(xlabel="t [s]", ylabel="h [m]", title=name)
    axes[1].plot(res.t, res.y["V"], lw=3, alpha=0.5, label="hera-sym sim")
    axes[1].plot(out["time"], out["V"], "k--", lw=1, label="FMU in FMPy")
    axes[1].set(xlabel="t [s]", ylabel="V [m/s]")
    dh = np.interp(res.t, out["time"], out["h"]) - res.y["h"]
    dv = np.interp(res.t, out["time"], out["V"]) - res.y["V"]
    axes[2].plot(res.t, dh, label="h: FMU - hera [m]")
    axes[2].plot(res.t, dv * 10, label="V: FMU - hera [0.1 m/s]")
    axes[2].set(xlabel="t [s]", title="difference")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    plt.show()
    print(f"{name}: max |dh| = {np.max(np.abs(dh)):.3g} m, max |dV| = {np.max(np.abs(dv)):.3g}"
          f" m/s over {res.t[-1]:.0f} s")
"""),
    ("md", r"""
Elsewhere: the FMU file is all a co-simulation platform needs. In FMPy,
`simulate_fmu("hera_closed_loop.fmu", start_values={"K": 0.06}, input=...)` changes a tunable
controller parameter; `fmpy.dump("hera_closed_loop.fmu")` lists every variable. The temporary
folder is removed here.
"""),
    ("code", r"""
import shutil

shutil.rmtree(folder)
"""),
]


def main():
    write(CELLS, OUT)


if __name__ == "__main__":
    main()
