"""The documentation's measured blocks are the measured ones, digit for digit: the behaviour table
(:mod:`hera_sym.sim.behaviour`), Table 3 of the shipped 2900-run campaign
(:mod:`hera_sym.campaigns.report`) and the shipped tuning with its validation on that
campaign and its decoupling figures (:mod:`hera_sym.optimize.report`: a whole ``hera-sym
tune`` and two campaigns, about 80 s); ``make blocks`` rewrites them."""

from __future__ import annotations

from readme import page_with

from hera_sym.core.blocks import replace_block
from hera_sym.sim.behaviour import MARKERS, behaviour_table
from hera_sym.sim.simulator import simulator


def test_the_behaviour_table_in_the_readme_is_the_measured_one(ac):
    text = page_with(MARKERS[0]).read_text(encoding="utf-8")
    assert text.count(MARKERS[0]) == 1 and text.count(MARKERS[1]) == 1
    table = behaviour_table(simulator(ac))
    assert replace_block(text, table, MARKERS) == text, "the figures moved: run make blocks"


def test_a_moved_figure_would_fail(ac):
    text = page_with(MARKERS[0]).read_text(encoding="utf-8")
    table = behaviour_table(simulator(ac))
    moved = table.replace("445 km", "446 km")
    assert moved != table and replace_block(text, moved, MARKERS) != text


def test_table_3_in_the_readme_is_the_shipped_campaigns():
    from hera_sym.campaigns import report

    text = page_with(report.MARKERS[0]).read_text(encoding="utf-8")
    block = report.shipped_table3(workers=2)  # the records are the same on any executor
    assert replace_block(text, block, report.MARKERS) == text, \
        "Table 3 moved: run make blocks"


def test_the_tuning_blocks_in_the_readme_are_the_shipped_tunings():
    from readme import assert_quoted

    from hera_sym.optimize import report

    text = page_with(report.RESULT[0]).read_text(encoding="utf-8")
    result, validation, sentence = report.shipped_report(workers=2)
    moved = replace_block(replace_block(text, result, report.RESULT), validation,
                          report.VALIDATION)
    assert moved == text, "the tuning or its validation moved: run make blocks"
    assert_quoted(sentence)


def test_the_demo_lines_the_readme_shows_are_the_measured_ones(ac):
    """The README's excerpt of ``make demo``: trim rows, the envelope line, the mission line."""
    from readme import assert_quoted

    from hera_sym.analysis.envelope import envelope
    from hera_sym.cli.demo import envelope_line, mission_line, trim_row
    from hera_sym.sim.scenarios import load_scenario

    mass = ac.default_mass()
    for v, h in ((80.0, 0.0), (140.0, 6000.0), (120.0, 8000.0)):
        assert_quoted(trim_row(ac, v, h, mass))
    assert_quoted(envelope_line(envelope(ac, mass)))
    assert_quoted(mission_line(simulator(ac).run(load_scenario("mission")).summary()))
