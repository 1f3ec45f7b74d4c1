"""hera_sym.core.caching.built_once: one object per distinct arguments, however passed, in a
bounded store owned by the builder (the Aircraft holds none of the layers above it)."""

from __future__ import annotations

from hera_sym.core.caching import built_once


def test_built_once_per_distinct_arguments():
    calls = []

    @built_once(maxsize=3)
    def build(obj, variant="a", options=None):
        calls.append((variant, options))
        return object()

    key = object()
    first = build(key)
    assert build(key, "a") is first and build(key, variant="a", options=None) is first
    assert build(key, options={"x": 1, "y": 2}) is build(key, options={"y": 2, "x": 1})
    assert build(key, "b") is not first and build(object()) is not first
    assert len(calls) == 4  # (a, None) for key, the options, b, and another object
    for v in "cdef":  # more than maxsize others: the least recently used go first
        build(key, v)
    assert build.cache_size() == 3
    assert build(key) is not first and len(calls) == 9


def test_the_aircraft_carries_no_higher_layer(ac):
    from hera_sym.control.closed_loop import closed_loop
    from hera_sym.model.actuated import actuated_plant
    from hera_sym.sim.simulator import simulator

    sim = simulator(ac)
    assert simulator(ac) is sim and sim.cl is closed_loop(ac) is closed_loop(ac, None, None)
    assert actuated_plant(ac) is actuated_plant(ac)
    assert not hasattr(ac, "_cache")


def test_a_path_is_its_string_and_an_array_is_not_cached(tmp_path):
    import numpy as np

    calls = []

    @built_once
    def build(folder=None, values=None):
        calls.append(folder)
        return object()

    assert build(str(tmp_path)) is build(tmp_path) and len(calls) == 1
    a = build(values=np.arange(3))  # unhashable: built each time, never an error
    assert build(values=np.arange(3)) is not a and len(calls) == 3
