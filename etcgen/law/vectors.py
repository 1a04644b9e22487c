"""Test states for the generated law, in categories (SI xbar, float64 rows of 5).

Used by the back-to-back tests (C against the bit-exact model and the reference law) and by
``benchmarks/bench_law.py``:

* ``uniform``: hit-and-run samples of every region (projected on xbar), per level;
* ``centres``: Chebyshev centres of every region and X^I piece;
* ``facet_in`` / ``facet_out``: points 1e-6 .. 1e-3 (log-uniform, internal units) inside or
  outside a random facet of a region or X^I piece, from its centre along the facet normal;
* ``outside``: uniform in the input box and far from the reference (|r - theta| up to 40 deg);
* ``nonfinite``: NaN / +-inf in random components of covered states;
* ``out_of_range``: one component just or far beyond the input box.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from etcgen.geometry import Polytope
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.augmented import I_R, I_TH, NXB

Array = NDArray[np.float64]
CATEGORIES = ("uniform", "centres", "facet_in", "facet_out", "outside", "nonfinite", "out_of_range")


def _box(art: ControllerArtifact) -> tuple[Array, Array]:
    b = art.meta["input_box_si"]
    return np.asarray(b["lo"], dtype=float), np.asarray(b["hi"], dtype=float)


def uniform_states(
    art: ControllerArtifact, per_region: int, rng: np.random.Generator
) -> dict[int, Array]:
    """{level: SI states} by hit-and-run in each region of the level."""
    out: dict[int, list[Array]] = {}
    for k in range(art.n_regions):
        H = art.region(k)
        try:
            S = H.sample_hit_and_run(per_region, rng, burn_in=20, thin=2, n_chains=4)
        except ValueError:
            S = H.chebyshev()[0][None, :]
        out.setdefault(int(art.arrays["region_level"][k]), []).append(S[:, :NXB] / art.scale)
    return {z: np.vstack(v) for z, v in sorted(out.items())}


def _polytopes(art: ControllerArtifact) -> list[Polytope]:
    return [art.region(k) for k in range(art.n_regions)] + art.xi_pieces()


def centre_states(art: ControllerArtifact) -> Array:
    return np.array([P.chebyshev()[0][:NXB] / art.scale for P in _polytopes(art)])


def facet_states(art: ControllerArtifact, n: int, rng: np.random.Generator, sign: float) -> Array:
    """n states eps inside (sign = -1) or outside (+1) a random facet of a random polytope."""
    polys = _polytopes(art)
    out = np.empty((n, NXB))
    for i in range(n):
        P = polys[int(rng.integers(len(polys)))].normalized()
        c = P.chebyshev()[0]
        r = int(rng.integers(P.n_rows))
        eps = 10.0 ** rng.uniform(-6, -3)
        a = P.A[r]
        x = c + (P.b[r] - a @ c + sign * eps) * a  # on the facet's hyperplane, moved by eps
        out[i] = x[:NXB] / art.scale
    return out


def outside_states(art: ControllerArtifact, n: int, rng: np.random.Generator) -> Array:
    lo, hi = _box(art)
    U = rng.uniform(lo, hi, size=(n, NXB))
    far = U[: n // 2]
    far[:, I_R] = np.clip(
        far[:, I_TH] + rng.choice([-1.0, 1.0], far.shape[0]) * rng.uniform(5.0, 40.0, far.shape[0]),
        lo[I_R],
        hi[I_R],
    )
    return U


def nonfinite_states(base: Array, n: int, rng: np.random.Generator) -> Array:
    X = base[rng.integers(base.shape[0], size=n)].copy()
    j = rng.integers(NXB, size=n)
    X[np.arange(n), j] = rng.choice([np.nan, np.inf, -np.inf], size=n)
    return X


def out_of_range_states(
    art: ControllerArtifact, base: Array, n: int, rng: np.random.Generator
) -> Array:
    lo, hi = _box(art)
    X = base[rng.integers(base.shape[0], size=n)].copy()
    j = rng.integers(NXB, size=n)
    up = rng.random(n) < 0.5
    width = hi - lo
    step = np.where(rng.random(n) < 0.5, 10.0 ** rng.uniform(-6, 0, n), rng.uniform(0, 1, n))
    X[np.arange(n), j] = np.where(up, hi[j] + step * width[j], lo[j] - step * width[j])
    # the float32 neighbours just beyond the box
    m = n // 10
    X[:m, 0] = np.nextafter(np.float32(hi[0]), np.float32(np.inf))
    return X


def law_states(
    art: ControllerArtifact, rng: np.random.Generator, per_region: int = 40, n_other: int = 1500
) -> dict[str, Array]:
    """All categories (``uniform`` merged over levels)."""
    uni = uniform_states(art, per_region, rng)
    U = np.vstack(list(uni.values()))
    return {
        "uniform": U,
        "centres": centre_states(art),
        "facet_in": facet_states(art, n_other, rng, -1.0),
        "facet_out": facet_states(art, n_other, rng, 1.0),
        "outside": outside_states(art, n_other, rng),
        "nonfinite": nonfinite_states(U, max(1, n_other // 5), rng),
        "out_of_range": out_of_range_states(art, U, max(1, n_other // 3), rng),
    }
