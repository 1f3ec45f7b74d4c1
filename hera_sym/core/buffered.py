"""CasADi functions called through numpy buffers (``Function.buffer``): no DM is built per
call, which is most of a small function's cost from Python (a trim's Newton solve, a run's
start, one output point)."""

from __future__ import annotations

import threading

import numpy as np


class Buffered:
    """A casadi.Function evaluated into preallocated numpy arrays (``Function.buffer``).

    Inputs are given by name as arrays of the input's shape, or as a column broadcast over
    the input's columns; outputs come back as fresh arrays of the outputs' shapes. A failing
    evaluation raises RuntimeError, as a call of the function does. The buffer is one memory:
    calls from several threads take turns (a lock), and :meth:`stats` are those of the last
    call (hold :attr:`lock` around a call and its statistics to read them safely).
    """

    def __init__(self, fun, inputs, outputs):
        self.fun = fun
        self.lock = threading.RLock()
        self._buf, self._eval = fun.buffer()
        # casadi stores matrices column-major: hold each one transposed in C order
        self._in = {n: np.zeros(fun.size_in(n)[::-1]) for n in inputs}
        self._out = [np.zeros(fun.size_out(n)[::-1]) for n in outputs]
        for n, a in self._in.items():
            self._buf.set_arg(fun.index_in(n), memoryview(a))
        for n, a in zip(outputs, self._out, strict=True):
            self._buf.set_res(fun.index_out(n), memoryview(a))

    def __call__(self, **args):
        with self.lock:
            for n, v in args.items():
                dst = self._in[n].T
                v = np.asarray(v, float)
                if v.size == dst.size:
                    dst[...] = v.reshape(dst.shape)
                elif v.ndim == 2 and v.shape[0] == dst.shape[0]:  # fewer columns: the last
                    dst[:, :v.shape[1]] = v
                    dst[:, v.shape[1]:] = v[:, -1:]
                else:
                    dst[...] = v.reshape(-1, 1)
            self._eval()
            return tuple(a.T.copy() for a in self._out)

    def stats(self):
        """The statistics of the last call (e.g. a rootfinder's ``success``)."""
        return self._buf.stats()
