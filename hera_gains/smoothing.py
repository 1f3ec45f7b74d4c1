"""Regularization and fill of gain surfaces on a (V, h) grid.

Rule (one rule for both jobs, applied to each gain separately, in log space so a gain stays
positive): minimize over the full grid ``z = log K``

    sum over designed points (z - z_designed)^2
        + mu * sum over the grid (d2z/di^2)^2 + 2 (d2z/di dj)^2 + (d2z/dj^2)^2

with second differences on unit index spacing (the discrete thin-plate energy; i is the
airspeed index, j the altitude index). ``mu`` > 0 smooths the designed points a little and
fills the others; ``mu`` = 0 keeps the designed points exactly and fills the others with the
thin-plate (biharmonic) extension of them. Either way a filled point continues the slopes
of its designed neighbours instead of freezing a plateau, so the cubic B-spline through the
table does not ring at the envelope boundary.
"""

from __future__ import annotations

import numpy as np

from hera_sym.core.errors import HeraError


class FillError(HeraError):
    """Too few designed points to fill a gain surface."""


def _second_differences(n):
    """(n-2) x n matrix of second differences (empty for n < 3)."""
    if n < 3:
        return np.zeros((0, n))
    d = np.zeros((n - 2, n))
    for k in range(n - 2):
        d[k, k:k + 3] = (1.0, -2.0, 1.0)
    return d


def _first_differences(n):
    d = np.zeros((n - 1, n))
    for k in range(n - 1):
        d[k, k:k + 2] = (-1.0, 1.0)
    return d


def roughness_operator(nv, nh):
    """Stacked operator ``D`` with ``|D z|^2`` the thin-plate energy of ``z`` (flattened
    row-major, airspeed slowest)."""
    iv, ih = np.eye(nv), np.eye(nh)
    dvv = np.kron(_second_differences(nv), ih)
    dhh = np.kron(iv, _second_differences(nh))
    dvh = np.sqrt(2.0) * np.kron(_first_differences(nv), _first_differences(nh))
    return np.vstack([dvv, dhh, dvh])


def smooth_fill(values, known, mu):
    """Regularized and filled surface (module docstring).

    Parameters
    ----------
    values : (nV, nh) array; entries where ``known`` is False are ignored
    known : (nV, nh) bool array, the designed points
    mu : smoothing weight >= 0

    Returns
    -------
    (nV, nh) array
    """
    values = np.asarray(values, float)
    known = np.asarray(known, bool)
    nv, nh = values.shape
    if known.sum() < 3:
        raise FillError(f"only {int(known.sum())} designed points on the {nv} x {nh} grid: "
                        "at least 3 are needed to fill the gain tables")
    d = roughness_operator(nv, nh)
    k = known.ravel()
    v = np.where(known, values, 0.0).ravel()
    if mu > 0.0:
        w = np.diag(k.astype(float))
        lhs = w + mu * d.T @ d + 1e-12 * np.eye(nv * nh)
        z = np.linalg.solve(lhs, w @ v)
    else:
        z = v.copy()
        free = ~k
        if free.any():
            df, dk = d[:, free], d[:, k]
            sol, *_ = np.linalg.lstsq(df.T @ df + 1e-12 * np.eye(int(free.sum())),
                                      -df.T @ (dk @ v[k]), rcond=None)
            z[free] = sol
    return z.reshape(nv, nh)


def smooth_fill_log(values, known, mu):
    """:func:`smooth_fill` of ``log(values)``, returned as values (all positive)."""
    safe = np.where(known, np.asarray(values, float), 1.0)
    if np.any(safe <= 0):
        raise FillError("gains must be positive to be smoothed in log space")
    return np.exp(smooth_fill(np.log(safe), known, mu))
