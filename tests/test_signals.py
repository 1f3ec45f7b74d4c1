"""hera_sym.core.signals: named vectors packed to and from numpy, SX and MX."""

import math

import casadi as ca
import numpy as np
import pytest

from hera_sym.core.signals import NamedVector, Signal
from hera_sym.model.plant import PARAMS, STATES

VEC = NamedVector("demo", [Signal("a", "m", 1.0), Signal("b", "rad", 2.0, lower=-1.0,
                                                             upper=3.0),
                           Signal("c", "-")])


def test_names_units_defaults():
    assert VEC.names == ("a", "b", "c") and VEC.units == ("m", "rad", "-")
    assert np.array_equal(VEC.defaults[:2], [1.0, 2.0]) and math.isnan(VEC.defaults[2])
    assert VEC.index("b") == 1 and "c" in VEC and "z" not in VEC and len(VEC) == 3
    assert VEC.labels() == ["a [m]", "b [rad]", "c [-]"]


def test_pack_numpy_with_defaults_and_base():
    v = VEC.pack({"c": 5.0})
    assert np.array_equal(v, [1.0, 2.0, 5.0])
    assert np.array_equal(VEC.pack({"a": -1.0}, base=v), [-1.0, 2.0, 5.0])
    with pytest.raises(ValueError, match="no value for 'c'"):
        VEC.pack({})
    with pytest.raises(KeyError, match="unknown signal 'zz'"):
        VEC.pack({"zz": 1.0, "c": 0.0})


@pytest.mark.parametrize("kind", [ca.SX, ca.MX])
def test_unpack_and_vertcat_symbolic(kind):
    x = VEC.sym(kind)
    parts = VEC.unpack(x)
    expr = parts["a"] * 2.0 + parts["c"]
    f = ca.Function("f", [x], [expr, VEC.vertcat({"a": parts["c"], "b": parts["b"],
                                                  "c": parts["a"]})])
    y, z = f([1.0, 2.0, 3.0])
    assert float(y) == 5.0 and np.array_equal(np.array(z).ravel(), [3.0, 2.0, 1.0])


def test_unpack_numpy_batch():
    batch = np.arange(6.0).reshape(3, 2)  # one column per sample
    d = VEC.unpack(batch)
    assert np.array_equal(d["b"], [2.0, 3.0])
    with pytest.raises(ValueError, match="expected 3"):
        VEC.unpack(np.zeros(4))


def test_check_ranges():
    VEC.check([0.0, 2.9, 1.0])
    with pytest.raises(ValueError, match="b = 4 rad is outside"):
        VEC.check([0.0, 4.0, 1.0])
    with pytest.raises(ValueError, match="a is nan"):
        VEC.check([math.nan, 0.0, 1.0])


def test_derived_vectors():
    v2 = VEC.with_defaults({"c": 7.0})
    assert v2.defaults[2] == 7.0 and math.isnan(VEC.defaults[2])
    assert VEC.subset(["c", "a"]).names == ("c", "a")
    joined = VEC + NamedVector("more", [Signal("d", "s", 0.0)])
    assert joined.names == ("a", "b", "c", "d")
    with pytest.raises(ValueError, match="repeated"):
        VEC + VEC  # noqa: B018


def test_plant_vectors_carry_the_dataset_defaults(ac):
    assert ac.params.names == PARAMS.names
    assert ac.p_default[ac.params.index("wing_area")] == ac.const["geometry"]["wing_area"]
    assert ac.p_default[ac.params.index("lift_scale")] == 1.0
    assert STATES.unit("theta") == "rad" and STATES.index("m_H2") == 7


def test_fuel_remaining_outputs(ac, cruise_op):
    """What is left in each tank is an output (the simulation stops when one runs dry)."""
    out = ac.evaluate(cruise_op.x, cruise_op.u, cruise_op.p)
    assert out["fuel_kerosene"] == STATES.view(cruise_op.x).m_ker
    assert out["fuel_h2"] == STATES.view(cruise_op.x).m_H2


def test_record_view_reads_and_writes_by_name():
    x = VEC.pack({"a": 1.0, "b": 2.0, "c": 3.0})
    r = VEC.view(x)
    assert (r.a, r["b"], r.c) == (1.0, 2.0, 3.0) and list(r) == list(VEC.names)
    r.b = 5.0
    r["c"] *= 2.0
    assert list(x) == [1.0, 5.0, 6.0]  # the record writes through to the array
    batch = np.zeros((3, 4))
    VEC.view(batch).a = np.arange(4.0)  # a 2-D array: one row per signal
    assert list(batch[0]) == [0.0, 1.0, 2.0, 3.0] and not batch[1:].any()
    with pytest.raises(AttributeError, match="no signal 'zz'"):
        r.zz  # noqa: B018
    with pytest.raises(ValueError, match="expected 3"):
        VEC.view(np.zeros(2))


@pytest.mark.parametrize("kind", [ca.SX, ca.MX])
def test_record_view_of_casadi_is_read_only(kind):
    s = VEC.sym(kind)
    r = VEC.view(s)
    f = ca.Function("f", [s], [r.b * 2 + r["c"]])
    assert float(f([1.0, 2.0, 3.0])) == 7.0
    with pytest.raises(TypeError, match="read-only"):
        r.a = 1.0


def test_record_of_a_list_is_read_only_and_a_record_copies():
    import copy
    import pickle

    r = VEC.view([1.0, 2.0, 3.0])
    assert r.b == 2.0
    with pytest.raises(TypeError, match="read-only"):
        r.b = 5.0  # a list is copied by numpy: a write would be lost
    x = VEC.pack({"a": 1.0, "b": 2.0, "c": 3.0})
    assert copy.copy(VEC.view(x)).c == 3.0 and pickle.loads(pickle.dumps(VEC.view(x))).a == 1.0
