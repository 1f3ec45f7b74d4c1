"""Jacobians of SX graphs that call functions (the B-spline tables), one call per callee.

CasADi differentiates a call inside an SX graph direction by direction: each forward sweep
calls the callee's directional derivative once per input direction, so a 3-D table costs
three derivative calls in every sweep (the closed loop's Jacobian made 101 calls for its 21
tables). Here the graph is taken apart at its calls instead: every call's outputs become
symbols ``tau``, the call-free rest is differentiated by plain SX AD, and the chain rule joins
the pieces with one call of each callee's own Jacobian (its whole gradient at once)::

    d tau_k / dx = T_k'(a_k) (da_k/dx + sum_{j<k} da_k/dtau_j d tau_j / dx)
    d out / dx   = d out/dx + sum_k d out/d tau_k  d tau_k / dx

with ``a_k`` the arguments of call k (functions of ``x`` and of the earlier calls). The
result is the same Jacobian (to rounding), from about half the work.
"""

from __future__ import annotations

import casadi as ca

# hash of a callee -> its Jacobian in the signature of ``callee.jacobian()``, for callees
# whose own ``jacobian()`` would not do (the B-spline kernels: hera_sym.core.bspline_kernels)
KNOWN_JACOBIANS = {}


class NotSeparable(ValueError):
    """The graph holds a call this module cannot take apart (several inputs or outputs)."""


def _taken_apart(f):
    """(inputs, outputs, calls) of the SX function ``f`` rebuilt with every call's outputs
    replaced by fresh symbols; ``calls`` is a list of (callee, arguments, tau) in the graph's
    (topological) order."""
    ins = f.sx_in()
    nodes = f.instructions_sx()
    work, calls = {}, []
    outs = [[None] * f.nnz_out(i) for i in range(f.n_out())]
    for k in range(f.n_instructions()):
        op, i, o = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            work[o[0]] = ins[i[0]].nz[i[1]]
        elif op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = work[i[0]]
        elif op == ca.OP_CONST:
            work[o[0]] = ca.SX(f.instruction_constant(k))
        elif op == ca.OP_CALL:
            callee = nodes[k].which_function()
            if callee.n_in() != 1 or callee.n_out() != 1:
                raise NotSeparable(f"{f.name()} calls {callee.name()} with several inputs or "
                                   "outputs")
            args = ca.vertcat(*(work[j] for j in i))  # before the outputs reuse a slot
            tau = ca.SX.sym(f"tau_{len(calls)}", len(o))
            for j, w in enumerate(o):
                if w >= 0:
                    work[w] = tau[j]
            calls.append((callee, args, tau))
        elif op == ca.OP_PARAMETER:
            raise NotSeparable(f"{f.name()} has free symbols")
        elif len(i) == 1:
            work[o[0]] = ca.SX.unary(op, work[i[0]])
        else:
            work[o[0]] = ca.SX.binary(op, work[i[0]], work[i[1]])
    result = []
    for n, nzs in enumerate(outs):
        out = ca.SX.zeros(f.sparsity_out(n))
        for j, v in enumerate(nzs):
            if v is not None:
                out.nz[j] = v
        result.append(out)
    return ins, result, calls


def _jacobian_of(callee, cache):
    """The callee's Jacobian as a function an SX graph calls (never inlined); ``cache`` maps
    a callee's hash to (callee, Jacobian), the callee kept so that its hash stays its own (two
    callees of one name are two tables)."""
    if hash(callee) in KNOWN_JACOBIANS:
        return KNOWN_JACOBIANS[hash(callee)]
    if hash(callee) not in cache:
        jac = callee.jacobian()
        cache[hash(callee)] = (callee, ca.Function(jac.name(), jac.mx_in(),
                                                   jac.call(jac.mx_in()), jac.name_in(),
                                                   jac.name_out(), {"never_inline": True}))
    return cache[hash(callee)][1]


def with_callees(f, replace):
    """``f`` (an SX function) with each call of a callee ``g`` made a call of ``replace(g)``
    (a function of the same signature), the rest of the graph as it was."""
    ins, outs, calls = _taken_apart(f)
    return ca.Function(f.name(), ins, _resolved(outs, calls, replace), f.name_in(),
                       f.name_out())


def _resolved(exprs, calls, replace=None):
    """``exprs`` with each call's symbols ``tau`` back to the call of its callee (or of
    ``replace(callee)``), in the graph's order: an argument may hold earlier calls."""
    syms, vals = [], []
    for callee, args, tau in calls:
        a = ca.substitute([args], syms, vals)[0] if syms else args
        syms.append(tau)
        vals.append((callee if replace is None else replace(callee))(a))
    return ca.substitute(list(exprs), syms, vals) if syms else list(exprs)


def call_jacobians(f, outputs, wrt):
    """``{output name: d output / d wrt}`` of the SX function ``f`` (expressions in
    ``f.sx_in()``'s symbols), each call's derivative from one call of its callee's Jacobian.

    Parameters
    ----------
    f : casadi.Function (SX)
    outputs : names of ``f``'s outputs to differentiate
    wrt : name of the input to differentiate with respect to
    """
    ins, outs, calls = _taken_apart(f)
    x = ins[f.index_in(wrt)]
    cache, taus, totals = {}, [], []  # totals[k] = d tau_k / dx (with the earlier calls)
    for callee, args, tau in calls:
        g = ca.jacobian(args, x)
        if taus:
            g = g + ca.mtimes(ca.jacobian(args, ca.vertcat(*taus)), ca.vertcat(*totals))
        totals.append(ca.mtimes(_jacobian_of(callee, cache)(args, tau), g))
        taus.append(tau)
    tau_all, total_all = ca.vertcat(*taus), ca.vertcat(*totals)
    jacs = {}
    for name in outputs:
        out = outs[f.index_out(name)]
        j = ca.jacobian(out, x)
        if taus:
            j = j + ca.mtimes(ca.jacobian(out, tau_all), total_all)
        jacs[name] = j
    return dict(zip(jacs, _resolved(jacs.values(), calls), strict=True))


def jacobian_function(f, wrt, name=None):
    """``f``'s Jacobian in CasADi's signature (``f.jacobian()``: the inputs, the nominal
    outputs, then every block ``jac_<out>_<in>``), with every input but ``wrt`` declared
    non-differentiable (their blocks structurally zero) and the blocks of ``wrt`` from
    :func:`call_jacobians`. ``casadi.external`` takes it for ``f``'s Jacobian when it is
    named ``jac_<f's name>`` in the same library. A graph with a call of several inputs or
    outputs gets CasADi's own Jacobian (the same numbers, more calls)."""
    diff = [n == wrt for n in f.name_in()]
    ins = f.sx_in()
    frozen = ca.Function(f.name(), ins, f.call(ins), f.name_in(), f.name_out(),
                         {"is_diff_in": diff})
    ref = frozen.jacobian()
    ref_in = ref.sx_in()
    outs = ref.call(ref_in)
    blocks = {f"jac_{o}_{wrt}": o for o in f.name_out() if f.nnz_out(o)}
    try:
        mine = call_jacobians(f, list(blocks.values()), wrt)
    except NotSeparable:  # a call this module cannot take apart: CasADi's own Jacobian
        return ca.Function(name or ref.name(), ref_in, outs, ref.name_in(), ref.name_out())
    at = ca.Function("jacobians", ins, [mine[o] for o in blocks.values()])
    values = at.call(ref_in[:f.n_in()])
    for (block, _), value in zip(blocks.items(), values, strict=True):
        outs[ref.index_out(block)] = value
    return ca.Function(name or ref.name(), ref_in, outs, ref.name_in(), ref.name_out())


def reverse_function(f, name=None):
    """``f``'s reverse derivative in CasADi's signature (``f.reverse(1)``: the inputs, the
    nominal outputs, the adjoint seeds ``adj_<out>``; outputs ``adj_<in>``, the seeds'
    vector-Jacobian products), each call's contribution from one call of its callee's
    Jacobian. ``casadi.external`` takes it for ``f``'s reverse derivative when it is named
    ``adj1_<f's name>`` in the same library (CVODES' adjoint: its backward right-hand side
    and the parameter sensitivities).

    One reverse sweep of the call-free graph differentiates ``L + sum_k abar_k . a_k`` (``L``
    the seeds times the outputs, ``a_k`` call k's arguments, ``abar_k`` symbols): its
    gradient in ``tau_k`` holds the later calls' contributions, and
    ``abar_k = T_k'(a_k)^T dL/dtau_k`` is resolved from the last call to the first. A graph
    with a call of several inputs or outputs gets CasADi's own reverse derivative."""
    ref = f.reverse(1)
    ref_in = ref.sx_in()
    try:
        ins, outs, calls = _taken_apart(f)
    except NotSeparable:
        return ca.Function(name or ref.name(), ref_in, ref.call(ref_in), ref.name_in(),
                           ref.name_out())
    seeds = [ca.SX.sym(f"adj_{f.name_out(i)}", f.sparsity_out(i)) for i in range(f.n_out())]
    lagrangian = ca.SX(0)
    for s, o in zip(seeds, outs, strict=True):
        if o.nnz():
            lagrangian += ca.dot(s, o)
    abars = [ca.SX.sym(f"abar_{k}", args.numel()) for k, (_, args, _) in enumerate(calls)]
    for abar, (_, args, _) in zip(abars, calls, strict=True):
        lagrangian += ca.dot(abar, args)
    taus = [tau for _, _, tau in calls]
    grads = [ca.gradient(lagrangian, v) for v in [*ins, *taus]]
    g_in, g_tau = grads[:len(ins)], grads[len(ins):]
    cache, syms, vals = {}, [], []
    for k in reversed(range(len(calls))):  # abar_k needs the later calls' abar only
        callee, args, tau = calls[k]
        g = ca.substitute([g_tau[k]], syms, vals)[0] if syms else g_tau[k]
        syms.append(abars[k])
        vals.append(ca.mtimes(_jacobian_of(callee, cache)(args, tau).T, g))
    if syms:
        g_in = ca.substitute(g_in, syms, vals)
    g_in = _resolved(g_in, calls)
    # in the reference's symbols: its inputs, then the seeds (the nominal outputs unused)
    n_in, n_out = f.n_in(), f.n_out()
    at = ca.Function("reverse", [*ins, *seeds], g_in)
    values = at.call([*ref_in[:n_in], *ref_in[n_in + n_out:]])
    outs = [ca.project(v, ref.sparsity_out(i)) for i, v in enumerate(values)]
    return ca.Function(name or ref.name(), ref_in, outs, ref.name_in(), ref.name_out())
