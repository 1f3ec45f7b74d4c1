"""The README's measured blocks are the measured ones, digit for digit: the behaviour table
(:mod:`hera_sym.sim.behaviour`) and Table 3 of the shipped 2900-run campaign
(:mod:`hera_sym.campaigns.report`); ``make readme`` rewrites both."""

from __future__ import annotations

from readme import README

from hera_sym.core.blocks import replace_block
from hera_sym.sim.behaviour import MARKERS, behaviour_table
from hera_sym.sim.simulator import simulator


def test_the_behaviour_table_in_the_readme_is_the_measured_one(ac):
    text = README.read_text(encoding="utf-8")
    assert text.count(MARKERS[0]) == 1 and text.count(MARKERS[1]) == 1
    table = behaviour_table(simulator(ac))
    assert replace_block(text, table, MARKERS) == text, "the figures moved: run make readme"


def test_a_moved_figure_would_fail(ac):
    text = README.read_text(encoding="utf-8")
    table = behaviour_table(simulator(ac))
    moved = table.replace("445 km", "446 km")
    assert moved != table and replace_block(text, moved, MARKERS) != text


def test_table_3_in_the_readme_is_the_shipped_campaigns():
    from hera_sym.campaigns import report

    text = README.read_text(encoding="utf-8")
    block = report.shipped_table3(workers=2)  # the records are the same on any executor
    assert replace_block(text, block, report.MARKERS) == text, \
        "Table 3 moved: run make readme"
