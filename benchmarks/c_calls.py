"""One compiled CasADi function timed in a C loop (``unit_cost.c``), as the CVODE driver calls
it: the unit costs of the simulation benchmark's floor."""

from __future__ import annotations

import ctypes
import hashlib
import statistics
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np

from hera_sym.core.cbuild import cache_dir, find_compiler

SOURCE = Path(__file__).resolve().parent / "unit_cost.c"
ROUNDS = 5  # timed rounds of a call; their median is the cost
_LIB = []  # the timing loop's library, loaded once


def _library():
    if not _LIB:
        text = SOURCE.read_bytes()
        cc = find_compiler()
        key = hashlib.sha256(text + " ".join(cc).encode()).hexdigest()[:16]
        path = cache_dir() / "bench" / f"unit_cost_{key}.so"
        if not path.is_file():
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.tmp")
            subprocess.run([*cc, "-O2", "-fPIC", "-shared", str(SOURCE), "-o", str(tmp)],
                           check=True)
            tmp.replace(path)
        lib = ctypes.CDLL(str(path))
        lib.hera_time_calls.restype = ctypes.c_double
        lib.hera_time_calls.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                        ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                        ctypes.c_int, ctypes.c_int,
                                        ctypes.POINTER(ctypes.c_int)]
        _LIB.append(lib)
    return _LIB[0]


def per_call(library, name, columns, repeat=200):
    """Median wall time [s] of one call of the function ``name`` of the compiled ``library``
    over the argument sets ``columns`` (a dict: input name -> array [nnz, n_cols], dense,
    column-major; an input not given is zero), called in turn ``repeat`` times per round."""
    fn = ca.external(name, library)
    lib = ctypes.CDLL(library)
    pointer = ctypes.cast(getattr(lib, name), ctypes.c_void_p)
    n_cols = next(iter(columns.values())).shape[1]
    n_arg, n_res = int(fn.sz_arg()), int(fn.sz_res())
    data = {k: np.asfortranarray(np.asarray(v, float)) for k, v in columns.items()}
    for k, v in data.items():
        if v.shape[0] != fn.nnz_in(k):
            raise ValueError(f"{name}: {k} has {v.shape[0]} values a column, not {fn.nnz_in(k)}")
    args = (ctypes.c_void_p * (n_arg * n_cols))()
    for j in range(n_cols):
        for k, v in data.items():
            args[j * n_arg + fn.index_in(k)] = v.ctypes.data + j * v.shape[0] * v.itemsize
    outs = [np.zeros(max(fn.nnz_out(i), 1)) for i in range(fn.n_out())]
    res = (ctypes.c_void_p * n_res)(*(o.ctypes.data for o in outs))
    iw = np.zeros(max(int(fn.sz_iw()), 1), np.int64)
    w = np.zeros(max(int(fn.sz_w()), 1))
    failed = ctypes.c_int(0)
    timer = _library().hera_time_calls

    def once(rep):
        return timer(pointer, args, n_arg, res, iw.ctypes.data, w.ctypes.data, n_cols, rep,
                     ctypes.byref(failed))

    once(max(repeat // 10, 1))  # warm
    times = [once(repeat) for _ in range(ROUNDS)]
    if failed.value:  # every call's, the warm-up's included
        raise RuntimeError(f"{name}: {failed.value} calls failed")
    return statistics.median(times)
