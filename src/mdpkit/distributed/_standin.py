"""Stand-in for the planning kernels and stopping rule until they land on main."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def bellman_sweep(indptr, indices, data, r_flat, gamma, V, n_actions, V_out, pol_out):  # type: ignore[no-untyped-def]
    n = V_out.shape[0]
    for i in range(n):
        best = -np.inf
        arg = 0
        for a in range(n_actions):
            k = i * n_actions + a
            acc = 0.0
            for p in range(indptr[k], indptr[k + 1]):
                acc += data[p] * V[indices[p]]
            q = r_flat[k] + gamma * acc
            if q > best:
                best = q
                arg = a
        V_out[i] = best
        pol_out[i] = arg


@numba.njit(cache=True)
def policy_sweep(indptr, indices, data, r_flat, gamma, V, n_actions, pol, V_out):  # type: ignore[no-untyped-def]
    n = V_out.shape[0]
    for i in range(n):
        k = i * n_actions + pol[i]
        acc = 0.0
        for p in range(indptr[k], indptr[k + 1]):
            acc += data[p] * V[indices[p]]
        V_out[i] = r_flat[k] + gamma * acc


def macqueen_bounds(dmin: float, dmax: float, gamma: float) -> tuple[float, float]:
    c = gamma / (1.0 - gamma)
    return c * dmin, c * dmax


def bound_corrected(V: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return V + 0.5 * (lo + hi)


def error_bound(lo: float, hi: float) -> float:
    return 0.5 * (hi - lo)
