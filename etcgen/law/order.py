"""Order of the rows within each polytope of the law, for early exits (speed only).

The C law stops testing a polytope at the first state row that fails or as soon as its du
interval is empty (the running lower bound exceeds the running upper bound). The result does not
depend on the order (min, max and "all rows hold" commute); the work does. A candidate that
reaches the row tests lies inside the polytope's box, so the order is chosen greedily on
ORDER_SAMPLES points drawn uniformly from that box: each step takes the row that certifies
emptiness for the most still-undecided samples (ties: the one that narrows their intervals the
most). Samples are drawn with a fixed seed per polytope, so the order is deterministic.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from etcgen.synthesis.augmented import I_R, I_TH, NXB

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

ORDER_SAMPLES = 256
#: Kinds as in law_tables (0 state, 1 upper, -1 lower).
_STATE, _UPPER, _LOWER = 0, 1, -1


def box_samples(box: Array, scale: Array, n: int, seed: int) -> Array:
    """Up to n SI states uniform in a (NXB + 1, 2) box of x (internal) and r - theta."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(box[:NXB, 0], box[:NXB, 1], size=(4 * n, NXB))
    e = X[:, I_R] - X[:, I_TH]
    X = X[(e >= box[NXB, 0]) & (e <= box[NXB, 1])][:n]
    return X / scale


def greedy_order(kind: IntArray, beta: Array, du_max: float) -> IntArray:
    """Permutation of the rows (columns of beta: values at the samples) for early exits."""
    m, n = beta.shape
    lo, hi = np.full(m, -du_max), np.full(m, du_max)
    done = np.zeros(m, dtype=bool)
    left = np.ones(n, dtype=bool)
    order = []
    upper, lower, state = kind == _UPPER, kind == _LOWER, kind == _STATE
    for _ in range(n):
        if done.all():  # the rest certifies nothing more: keep the artifact's order
            order += [int(j) for j in np.flatnonzero(left)]
            break
        new_hi = np.where(upper[None, :], np.minimum(hi[:, None], beta), hi[:, None])
        new_lo = np.where(lower[None, :], np.maximum(lo[:, None], beta), lo[:, None])
        cert = (new_lo > new_hi) | (state[None, :] & (beta < 0))
        gain = np.where(left, (cert & ~done[:, None]).sum(axis=0), -1)
        width = np.where(done[:, None], 0.0, np.minimum(new_hi - new_lo, 2 * du_max)).sum(axis=0)
        score = gain * (4.0 * du_max * max(m, 1)) - width  # gain first, then narrowing
        j = int(np.argmax(np.where(left, score, -np.inf)))
        order.append(j)
        left[j] = False
        done |= cert[:, j]
        lo, hi = new_lo[:, j], new_hi[:, j]
    return np.array(order, dtype=np.int64)


def polytope_order(
    hp: IntArray,
    kind: IntArray,
    h: Array,
    c: Array,
    box: Array,
    scale: Array,
    du_max: float,
    seed: int,
) -> IntArray:
    """The rows ``hp`` of one polytope (kinds, forms beta = c + h.x) in early-exit order."""
    X = box_samples(box, scale, ORDER_SAMPLES, seed)
    if X.shape[0] == 0 or hp.size <= 1:
        return hp
    beta = c[hp][None, :] + X @ h[hp].T
    return hp[greedy_order(kind[hp], beta, du_max)]
