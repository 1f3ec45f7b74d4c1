"""The README's behaviour table is the measured one, digit for digit
(:mod:`hera_sym.sim.behaviour` computes it; ``make readme`` rewrites it)."""

from __future__ import annotations

from readme import README

from hera_sym.sim.behaviour import MARKERS, behaviour_table, replace_block
from hera_sym.sim.simulator import simulator


def test_the_behaviour_table_in_the_readme_is_the_measured_one(ac):
    text = README.read_text(encoding="utf-8")
    assert text.count(MARKERS[0]) == 1 and text.count(MARKERS[1]) == 1
    table = behaviour_table(simulator(ac))
    assert replace_block(text, table) == text, "the figures moved: run make readme"


def test_a_moved_figure_would_fail(ac):
    text = README.read_text(encoding="utf-8")
    table = behaviour_table(simulator(ac))
    moved = table.replace("445 km", "446 km")
    assert moved != table and replace_block(text, moved) != text
