"""The tables' cubic B-splines as C kernels of the compiled closed loop (symbolic side).

CasADi evaluates a B-spline interpolant with its generic de Boor routine (any degree, any
dimension, a knot search, a division per recursion step and a strided tensor contraction),
and its Jacobian as one more B-spline per dimension. A *kernel* is the same cubic spline
written out in C for its own knots: the knot span by bisection, the four basis functions of
each axis and their derivatives by the Cox--de Boor recursion (Piegl and Tiller, *The NURBS
Book*, A2.2-A2.3), then the sum over the 4^D coefficients of the span. It is a
``casadi.Function.jit`` with ``jit: False``: never compiled on its own, its C body is inlined
where a compiled library calls it (:mod:`hera_sym.core.jit`). With the kernels, one compiled
right-hand side of the closed loop takes 2.7 us instead of 4.0 us, its Jacobian 6.7 us
instead of 11.4 us (``benchmarks/bench_sim.py``, same session).

The coefficients are those of the tables' B-splines (:func:`coefficients`, not-a-knot on
every axis, which :func:`hera_sym.model.tables.bspline_interpolant` fits once for the VM's
``casadi.bspline`` too): the knots are the breakpoints with the second and the second-last
left out and the ends repeated four times, as in CasADi's ``bspline`` interpolant, and the
coefficients solve the interpolation conditions axis by axis
(``scipy.interpolate.make_interp_spline``), so a kernel and the VM's B-spline evaluate the
same spline: values within 6.6e-16 of the table's largest value, Jacobians within 8.1e-15 of
the largest derivative on the shipped tables (the test allows 4e-15 and 1e-13). Outside its
knots a kernel holds the value at the nearest edge (its derivative along that axis 0,
tested) where the B-spline reads 0; the tables' queries are clipped inside first
(:mod:`hera_sym.model.tables`), so neither is ever read there.

Every interpolant a :class:`~hera_sym.model.tables.TableSet` makes is registered here with
its data (:func:`register`); :func:`kernels_of` swaps them for their kernels in an SX
function, and :func:`is_kernel` tells the smoothness proof which embedded functions are
kernels (a cubic B-spline is twice continuously differentiable however it is evaluated).
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import casadi as ca
import numpy as np

from hera_sym.core import call_jacobian
from hera_sym.core.call_jacobian import KNOWN_JACOBIANS, NotSeparable, with_callees

DEGREE = 3  # cubic: the tables' B-splines (and CasADi's default for its interpolants)
# The compiled libraries are keyed by the C of the interpolants' functions, not by the
# kernels' (fitting them takes longer than a cached build may); this hash of the code that
# writes the kernels and the Jacobians keys them too (hera_sym.core.jit), so a change here
# compiles them again
SOURCE_KEY = hashlib.sha256(Path(__file__).read_bytes()
                            + Path(call_jacobian.__file__).read_bytes()
                            + sys.byteorder.encode()).hexdigest()[:16]  # the data's bytes
_TABLES = {}  # hash of a registered interpolant -> (interpolant, axes, values [grid..., m])
_KERNELS = {}  # hash of a registered interpolant -> (value kernel, Jacobian kernel)
_IS_KERNEL = {}  # hash of a kernel -> the kernel (kept alive, so the hash stays its own)


def register(fun, axes, values):
    """Record the data of the interpolant ``fun``: its breakpoints ``axes`` and ``values``,
    an array of the grid's shape and a last axis of the outputs."""
    _TABLES[hash(fun)] = (fun, [np.asarray(a, float) for a in axes], np.asarray(values, float))


def is_registered(fun):
    """Whether ``fun`` is an interpolant :func:`register` knows."""
    return hash(fun) in _TABLES


def registered_tables():
    """``(interpolant, axes, values)`` of every table :func:`register` knows."""
    return list(_TABLES.values())


def is_kernel(fun):
    """Whether ``fun`` is a kernel made here (value or Jacobian)."""
    return hash(fun) in _IS_KERNEL


def not_a_knot(axis):
    """The knot vector of CasADi's cubic not-a-knot interpolation on ``axis``."""
    a = np.asarray(axis, float)
    return np.concatenate([np.repeat(a[0], DEGREE + 1), a[2:-2], np.repeat(a[-1], DEGREE + 1)])


def coefficients(axes, values):
    """B-spline coefficients [grid..., m] interpolating ``values`` [grid..., m] on the
    not-a-knot knots of ``axes``, fitted axis by axis."""
    from scipy.interpolate import make_interp_spline  # heavy: only when a kernel is made

    c = np.asarray(values, float)
    for d, axis in enumerate(axes):
        moved = np.moveaxis(c, d, 0)
        spline = make_interp_spline(np.asarray(axis, float), moved, k=DEGREE)
        c = np.moveaxis(spline.c, 0, d)
    return c


def kernel(fun):
    """``(value, jacobian)`` kernels of the registered interpolant ``fun`` (made once):
    ``value: x[D] -> f[m]`` and ``jacobian: (x[D], out_f[m, 0 nonzeros]) -> jac_f_x[m, D]``,
    the signature of ``fun.jacobian()``."""
    key = hash(fun)
    if key not in _KERNELS:
        src, axes, values = _TABLES[key]
        knots = [not_a_knot(a) for a in axes]
        coef = coefficients(axes, values)
        m = coef.shape[-1]
        name = f"hera_bspline_{src.name()}"
        data = _data(knots, coef)
        dims, outs = len(axes), ca.Sparsity.dense(m, 1)
        value = ca.Function.jit(name, "{\n" + data + _body(knots, m, jacobian=False) + "}\n",
                                ["x"], ["f"],
                                [ca.Sparsity.dense(dims, 1)], [outs], {"jit": False})
        jac = ca.Function.jit(f"jac_{name}", "{\n" + data + _body(knots, m, jacobian=True)
                              + "}\n",
                              ["x", "out_f"], ["jac_f_x"],
                              [ca.Sparsity.dense(dims, 1), ca.Sparsity(m, 1)],
                              [ca.Sparsity.dense(m, dims)], {"jit": False})
        _KERNELS[key] = (value, jac)
        KNOWN_JACOBIANS[hash(value)] = jac
        for k in (value, jac):
            _IS_KERNEL[hash(k)] = k
    return _KERNELS[key]


def _array(name, values):
    body = ",".join(repr(float(v)) for v in np.ravel(values))
    return f"  static const casadi_real {name}[{np.size(values)}] = {{{body}}};\n"


def _bytes_array(name, values):
    """``name``, a pointer to the doubles ``values`` held as their bytes (this machine's
    order) in a string literal of a union: gcc reads a byte string several times faster
    than as many decimal numbers (the ODE's unit parses in 0.06 s instead of 0.16 s, of
    about 1 s to compile it), and the values are the same doubles to the bit."""
    raw = np.ascontiguousarray(np.ravel(values), dtype=np.float64).tobytes()
    text = "".join(_OCTAL[b] for b in raw)  # three digits each: no escape runs on
    # b holds the literal's closing NUL too (C++ compilers want the room; C does not)
    return (f"  static const union {{ char b[{len(raw) + 1}]; double v[{np.size(values)}]; }} "
            f'{name}_data = {{"{text}"}};\n'
            f"  const casadi_real* {name} = {name}_data.v;\n")


_OCTAL = tuple(f"\\{b:03o}" for b in range(256))


def flat_coefficients(coef):
    """Coefficients ``coef`` [grid..., m] as one vector in CasADi's B-spline layout: a grid
    point's m outputs together, the grid in Fortran order (the first axis fastest)."""
    return np.stack([coef[..., k].ravel(order="F") for k in range(coef.shape[-1])],
                    axis=1).ravel()


def _data(knots, coef):
    """The knots ``hk_t<d>`` (static arrays) and coefficients ``hk_c`` (their bytes,
    :func:`_bytes_array`, in :func:`flat_coefficients`' layout)."""
    return ("".join(_array(f"hk_t{d}", t) for d, t in enumerate(knots))
            + _bytes_array("hk_c", flat_coefficients(coef)))


def _basis(d, n_knots, jacobian):
    """C code: the knot span ``hk_i<d>`` of ``x[d]`` and its basis ``hk_N<d>[4]`` (and the
    derivatives ``hk_dN<d>[4]``), Piegl and Tiller A2.2/A2.3 for degree 3. Every name of a
    kernel starts with ``hk_``: the body is inlined among CasADi's generated locals."""
    lo, hi = DEGREE, n_knots - DEGREE - 2  # the spans with t[i] < t[i+1]
    t = f"hk_t{d}"
    code = f"""  {{
    casadi_real hk_x = x[{d}], hk_left[4], hk_right[4], hk_ndu[4][4], hk_saved, hk_temp;
    int hk_j, hk_r, hk_lo = {lo}, hk_hi = {hi}, hk_mid, hk_held = 0;
    if (hk_x < {t}[{lo}]) {{ hk_x = {t}[{lo}]; hk_held = 1; }}
    if (hk_x > {t}[{hi + 1}]) {{ hk_x = {t}[{hi + 1}]; hk_held = 1; }}
    while (hk_lo < hk_hi) {{
      hk_mid = (hk_lo + hk_hi + 1) / 2;
      if ({t}[hk_mid] <= hk_x) hk_lo = hk_mid; else hk_hi = hk_mid - 1;
    }}
    hk_i{d} = hk_lo;
    hk_ndu[0][0] = 1;
    for (hk_j = 1; hk_j <= 3; ++hk_j) {{
      hk_left[hk_j] = hk_x - {t}[hk_lo + 1 - hk_j];
      hk_right[hk_j] = {t}[hk_lo + hk_j] - hk_x;
      hk_saved = 0;
      for (hk_r = 0; hk_r < hk_j; ++hk_r) {{
        hk_ndu[hk_j][hk_r] = hk_right[hk_r + 1] + hk_left[hk_j - hk_r];
        hk_temp = hk_ndu[hk_r][hk_j - 1] / hk_ndu[hk_j][hk_r];
        hk_ndu[hk_r][hk_j] = hk_saved + hk_right[hk_r + 1] * hk_temp;
        hk_saved = hk_left[hk_j - hk_r] * hk_temp;
      }}
      hk_ndu[hk_j][hk_j] = hk_saved;
    }}
    for (hk_r = 0; hk_r < 4; ++hk_r) hk_N{d}[hk_r] = hk_ndu[hk_r][3];
"""
    if jacobian:  # N'_k = 3 (D_(k-1) - D_k), D_r = N_(r,2) / its knot span, D_-1 = D_3 = 0
        code += f"""    {{
      casadi_real hk_D0 = hk_ndu[0][2] / hk_ndu[3][0], hk_D1 = hk_ndu[1][2] / hk_ndu[3][1],
                  hk_D2 = hk_ndu[2][2] / hk_ndu[3][2];
      hk_dN{d}[0] = -3 * hk_D0;
      hk_dN{d}[1] = 3 * (hk_D0 - hk_D1);
      hk_dN{d}[2] = 3 * (hk_D1 - hk_D2);
      hk_dN{d}[3] = 3 * hk_D2;
      if (hk_held) for (hk_r = 0; hk_r < 4; ++hk_r) hk_dN{d}[hk_r] = 0;
    }}
"""
    else:
        code += "    (void)hk_held;\n"
    return code + "  }\n"


def _body(knots, m, jacobian):
    """C body of a kernel: ``f[m]`` (value) or ``jac_f_x[m x D]`` (column-major)."""
    dims = len(knots)
    n = [len(t) - DEGREE - 1 for t in knots]  # coefficients per axis
    code = "".join(f"  int hk_i{d};\n  casadi_real hk_N{d}[4]"
                   + (f", hk_dN{d}[4];\n" if jacobian else ";\n") for d in range(dims))
    code += "  int " + ", ".join(f"hk_a{d}" for d in range(dims)) + ", hk_o, hk_base;\n"
    code += "".join(_basis(d, len(t), jacobian) for d, t in enumerate(knots))
    out = "jac_f_x" if jacobian else "f"
    code += f"  for (hk_o = 0; hk_o < {m * (dims if jacobian else 1)}; ++hk_o) {out}[hk_o] = 0;\n"
    stride, index = 1, []
    for d in range(dims):
        code += "  " * (d + 1) + f"for (hk_a{d} = 0; hk_a{d} < 4; ++hk_a{d})\n"
        index.append(f"(hk_i{d} - 3 + hk_a{d}) * {stride}")
        stride *= n[d]
    ind = "  " * (dims + 1)
    code += ind + "{\n"
    code += ind + f"  hk_base = ({' + '.join(index)}) * {m};\n"
    if not jacobian:
        w = " * ".join(f"hk_N{d}[hk_a{d}]" for d in range(dims))
        code += ind + f"  casadi_real hk_w = {w};\n"
        code += ind + (f"  for (hk_o = 0; hk_o < {m}; ++hk_o) "
                       "f[hk_o] += hk_w * hk_c[hk_base + hk_o];\n")
    else:
        for k in range(dims):
            w = " * ".join((f"hk_dN{d}[hk_a{d}]" if d == k else f"hk_N{d}[hk_a{d}]")
                           for d in range(dims))
            code += ind + f"  casadi_real hk_w{k} = {w};\n"
        code += ind + f"  for (hk_o = 0; hk_o < {m}; ++hk_o) {{\n"
        code += ind + "    casadi_real hk_co = hk_c[hk_base + hk_o];\n"
        for k in range(dims):
            code += ind + f"    jac_f_x[hk_o + {m * k}] += hk_w{k} * hk_co;\n"
        code += ind + "  }\n"
    return code + ind + "}\n"


_STAND_INS = {}  # hash of a registered interpolant -> its stand-in in a stable key


def stable_key_text(f):
    """A text that keys the compiled code of ``f`` (an SX function) whatever CasADi has
    cached in this process: ``f`` serialized with every registered interpolant it calls
    replaced by a stand-in named by the digest of its name, breakpoints and values.
    ``Function.serialize()`` of ``f`` itself holds the derivatives CasADi has cached on the
    interpolants (a trim on the VM differentiates them), so that key changes with what the
    process has done before. The compiled code reads no more of a table than that data
    (its kernels are made from it and from this module, whose source keys the libraries
    too). A graph :func:`~hera_sym.core.call_jacobian.with_callees` cannot take apart keys
    by its own serialization."""
    try:
        return with_callees(f, lambda callee: _stand_in(callee) if is_registered(callee)
                            else callee).serialize()
    except NotSeparable:
        return f.serialize()


def _stand_in(fun):
    key = hash(fun)
    if key not in _STAND_INS:
        _, axes, values = _TABLES[key]
        h = hashlib.sha256(fun.name().encode())
        for a in (*axes, values):
            a = np.ascontiguousarray(a, dtype=np.float64)
            h.update(repr(a.shape).encode() + a.tobytes())
        # a function with a body of its own, as the kernels are, so that a graph calls it
        # (an SX function would be inlined: its zeros would fold the graph away); never
        # compiled or evaluated
        name = f"table_{h.hexdigest()[:32]}"
        _STAND_INS[key] = ca.Function.jit(name, f"{{ /* {name} */ }}\n", ["x"], ["f"],
                                          [fun.sparsity_in(0)], [fun.sparsity_out(0)],
                                          {"jit": False})
    return _STAND_INS[key]


def kernels_of(f):
    """``f`` (an SX function) with every registered interpolant it calls replaced by its
    value kernel (the same outputs to rounding); its Jacobian by
    :func:`hera_sym.core.call_jacobian.jacobian_function` calls the Jacobian kernels. A graph
    with a call :func:`~hera_sym.core.call_jacobian.with_callees` cannot take apart (several
    inputs or outputs) is returned as it is: CasADi's interpolants, the same numbers."""
    try:
        return with_callees(f, lambda callee: kernel(callee)[0] if is_registered(callee)
                            else callee)
    except NotSeparable:
        return f
