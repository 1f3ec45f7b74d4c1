"""Write ``docs/_static/mission_envelope.png``, the README's one figure: the paper's reference
mission (Table 2) flown by the TECS, drawn on the level-flight envelope (Fig. 16) at the
mission's start mass. Byte-reproducible on one machine (no date or version in the file); a
test regenerates it and compares the bytes, or, on a CPU whose arithmetic differs in the last
bits, the pixels (a level or two in a few of them).

    .venv/bin/python docs/readme_figure.py
"""

from __future__ import annotations

import sys
from pathlib import Path

from hera_sym.analysis.envelope import envelope
from hera_sym.model.plant import Aircraft
from hera_sym.plots.envelope import envelope_figure
from hera_sym.sim.scenarios import load_scenario
from hera_sym.sim.simulator import simulator

OUT = Path(__file__).resolve().parent / "_static" / "mission_envelope.png"


def draw(path=OUT):
    """Fly the mission and write the figure to ``path``; returns the path."""
    ac = Aircraft.load()
    run = simulator(ac).run(load_scenario("mission"))
    env = envelope(ac, ac.default_mass())
    fig = envelope_figure(ac, env, trajectories=[("Table 2 mission, TECS", run.y["V"],
                                                  run.y["h"])])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80, metadata={"Software": None})
    return path


if __name__ == "__main__":
    print(draw(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT))
