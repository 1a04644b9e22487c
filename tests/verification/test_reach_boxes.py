"""The reachable boxes that prune the MILP: an over-approximation, so no feasible path is lost."""

from __future__ import annotations

import numpy as np
import pytest

from etcgen.config import load_params
from etcgen.model.pwa import NX, PWAModel
from etcgen.model.validation import hold_voltage
from etcgen.verification.milp import _state_box
from etcgen.verification.reach_boxes import BOX_TOL, input_rows, reach, tighten

P = load_params()
MODEL = PWAModel(P)
ANYWHERE = [(np.array([[1.0, 0, 0, 0, 0]]), np.array([1e9]))]  # a target that holds everything


def test_tighten_narrows_by_a_row_and_detects_an_excluding_row() -> None:
    G, g = np.array([[1.0, 1.0]]), np.array([0.5])
    lo, hi = tighten(G, g, np.zeros(2), np.ones(2)) or (None, None)
    assert lo is not None and hi is not None
    np.testing.assert_allclose(hi, [0.5, 0.5], atol=1e-8)
    np.testing.assert_allclose(lo, [0.0, 0.0])
    assert tighten(np.array([[-1.0, 0.0]]), np.array([-2.0]), np.zeros(2), np.ones(2)) is None


def _random_paths(x0: np.ndarray, steps: int, n: int, seed: int) -> tuple[list, list]:
    """Admissible random inputs (|u|, |du| and the current limit) from x0 on the DT model:
    the (x, u) and active dynamics of every step."""
    rng = np.random.default_rng(seed)
    G, g = input_rows(P)
    X = np.repeat(x0[None, :], n, axis=0)
    zs, acts = [], []
    for _ in range(steps):
        Xi = MODEL.to_internal(X)
        # u range per path from the input rows with x fixed: G[:, :NX] x + G[:, NX] u <= g
        rest = g[None, :] - Xi @ G[:, :NX].T
        up = np.where(G[:, NX] > 0, rest / np.where(G[:, NX] > 0, G[:, NX], 1), np.inf).min(1)
        dn = np.where(G[:, NX] < 0, rest / np.where(G[:, NX] < 0, G[:, NX], 1), -np.inf).max(1)
        U = dn + (up - dn) * rng.random(n)
        Xn, act = MODEL.step_batch(X, U)
        zs.append(np.column_stack([Xi, U]))
        acts.append(act)
        lo, hi = _state_box(MODEL, P)
        keep = np.all((MODEL.to_internal(Xn) >= lo) & (MODEL.to_internal(Xn) <= hi), axis=1)
        X = Xn[keep]
        n = len(X)
        if n == 0:
            break
    return zs, acts


@pytest.mark.parametrize(("theta0", "omega0"), [(40.0, 0.0), (20.3, -60.0), (13.0, 30.0)])
def test_every_sampled_path_stays_in_the_boxes_of_its_dynamics(
    theta0: float, omega0: float
) -> None:
    """At rest, near limp-home while moving, next to the closed stop: every step of 4000 random
    admissible 3-step paths uses a candidate dynamics and lies in its [x; u] box."""
    x0 = np.array([omega0, theta0, 0.0, hold_voltage(P, theta0)])
    lo, hi = _state_box(MODEL, P)
    R = reach(P, MODEL, MODEL.to_internal(x0), 3, ANYWHERE, 0.0, lo, hi)
    assert R is not None
    zs, acts = _random_paths(x0, 3, 4000, seed=int(theta0))
    for k, (Z, act) in enumerate(zip(zs, acts, strict=True)):
        cells = R.steps[k].cells
        missing = set(np.unique(act).tolist()) - set(cells)
        assert not missing, f"step {k}: dynamics {missing} used but not a candidate"
        for i in np.unique(act):
            zlo, zhi = cells[int(i)]
            Zi = Z[act == i]
            assert np.all(Zi >= zlo - 1e-6) and np.all(Zi <= zhi + 1e-6), (k, i)
    # and the boxes are far from the whole state box: the pruning does something
    assert len(R.steps[1].cells) < len(MODEL.dynamics) / 4


def test_a_target_out_of_reach_is_proven_empty() -> None:
    """From rest at 40 deg, 30 deg away in two steps is beyond any admissible input."""
    x0 = MODEL.to_internal(np.array([0.0, 40.0, 0.0, hold_voltage(P, 40.0)]))
    far = [(np.array([[0, -1.0, 0, 0, 1.0], [0, 1.0, 0, 0, -1.0]]), np.array([0.1, 0.1]))]
    lo, hi = _state_box(MODEL, P)
    assert reach(P, MODEL, x0, 2, far, 70.0, lo, hi) is None
    near = reach(P, MODEL, x0, 2, far, 40.0, lo, hi)
    assert near is not None and near.pieces == [0]
    assert BOX_TOL < 1e-6
