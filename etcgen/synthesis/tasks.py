"""Synthesis work units that run on any ``concurrent.futures.Executor`` (or dask).

Every task is a top-level function of plain, picklable arguments (the parameter set and
numpy arrays) and is deterministic: its random numbers come from a generator seeded by the
task's own identity, never from the worker. A worker builds the augmented system of a
parameter set once and keeps it (``_system``), so a task ships only its polytopes.

``run_tasks`` maps a task over chunks and returns the results in submission order, so the
synthesis result does not depend on the executor, the number of workers or the scheduling.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams
from etcgen.geometry import Polytope, lp_count
from etcgen.synthesis.augmented import NXB, AugmentedSystem

Array = NDArray[np.float64]
PolyArrays = tuple[Array, Array]  # (A, b) of an H-polytope
T = TypeVar("T")
R = TypeVar("R")

#: Hit-and-run settings for the ranking samples of a one-step set (not a proof).
SAMPLE_BURN_IN = 20
SAMPLE_THIN = 2
SAMPLE_CHAINS = 8

_SYSTEMS: dict[str, AugmentedSystem] = {}


def _system(params: ThrottleParams) -> AugmentedSystem:
    """The augmented system of ``params``, built once per process."""
    key = params.hash()
    if key not in _SYSTEMS:
        _SYSTEMS.clear()
        _SYSTEMS[key] = AugmentedSystem(params)
    return _SYSTEMS[key]


def register_system(aug: AugmentedSystem) -> None:
    """Let tasks that run in this process reuse an already built system."""
    _SYSTEMS.clear()
    _SYSTEMS[aug.params.hash()] = aug


def chunks(items: Sequence[T], size: int) -> list[Sequence[T]]:
    """Consecutive slices of at most ``size`` items."""
    return [items[k : k + size] for k in range(0, len(items), size)]


def run_tasks(
    executor: Executor | None,
    fn: Callable[..., R],
    args: Iterable[tuple[Any, ...]],
    progress: Callable[[int], None] | None = None,
) -> list[R]:
    """``fn(*a)`` for every ``a`` of ``args``, in order; inline when ``executor`` is None."""
    out: list[R] = []
    if executor is None:
        for a in args:
            out.append(fn(*a))
            if progress is not None:
                progress(1)
        return out
    global REMOTE_LPS
    futures = [executor.submit(_counted, fn, *a) for a in args]
    for f in futures:
        res, lps = f.result()
        out.append(res)
        REMOTE_LPS += lps
        if progress is not None:
            progress(1)
    return out


#: LPs solved by tasks on executors (other processes do not count in ``lp_count``).
REMOTE_LPS = 0


def _counted(fn: Callable[..., R], *a: Any) -> tuple[R, int]:
    n0 = lp_count()
    res = fn(*a)
    return res, lp_count() - n0


# ---- tasks --------------------------------------------------------------------------------------


def pre_task(
    params: ThrottleParams,
    pairs: Sequence[tuple[int, int]],
    targets: Sequence[PolyArrays],
    margin: float,
    n_samples: int,
    seed: tuple[int, ...],
) -> list[tuple[int, Array, Array, Array]]:
    """One-step sets H = pre(i, T_j ⊖ margin) (eq. 37) for ``pairs`` (i, j) with ``targets[j]``
    given here, and ``n_samples`` hit-and-run samples of each (projected onto xbar, with the
    Chebyshev centre first). Returns (position in ``pairs``, H.A, H.b, samples) per non-empty H.
    """
    aug = _system(params)
    out = []
    for k, (i, j) in enumerate(pairs):
        A, b = targets[j]
        H = aug.pre(i, Polytope(A, b - margin) if margin > 0 else Polytope(A, b))
        if H is None:
            continue
        rng = np.random.default_rng((*seed, i, j))
        c = H.chebyshev()[0]
        try:
            S = H.sample_hit_and_run(
                n_samples, rng, burn_in=SAMPLE_BURN_IN, thin=SAMPLE_THIN, n_chains=SAMPLE_CHAINS
            )
        except ValueError:
            S = np.zeros((0, NXB + 1))
        out.append((k, H.A, H.b, np.vstack([c[None, :], S])[:, :NXB]))
    return out


def hits_task(cands: Sequence[PolyArrays], boxes: Array, pool: Array) -> NDArray[np.bool_]:
    """hits[k, p]: candidate k gives a non-empty du interval at pool state p, tested for the
    pool states inside the candidate's outer box ``boxes[k]`` (2, 5) (outside: no hit)."""
    out = np.zeros((len(cands), pool.shape[0]), dtype=bool)
    for k, (A, b) in enumerate(cands):
        lo, hi = boxes[k]
        sel = np.flatnonzero(np.all((pool >= lo) & (pool <= hi), axis=1))
        if sel.size:
            a, c = Polytope(A, b).interval(pool[sel])
            out[k, sel] = a <= c
    return out


def project_task(H: Sequence[PolyArrays]) -> list[tuple[PolyArrays, PolyArrays]]:
    """Each H without redundant rows, and its exact projection proj H (eq. 30,
    Fourier-Motzkin of du) without redundant rows."""
    out = []
    for A, b in H:
        Hm = Polytope(A, b).minimal()
        R_ = AugmentedSystem.proj(Hm).minimal()
        out.append(((Hm.A, Hm.b), (R_.A, R_.b)))
    return out
