"""Batched output simulation of the CT plant for the fit: many parameter sets, one input record.

A fit evaluates the CT plant (``etcgen.model.plant``) once per residual and once more per
parameter for the Jacobian, on logs of tens of thousands of samples. This module runs a batch of
parameter sets side by side through the same model (``etcgen.model.ct.CTModel``, eqs. 1-10):

* inside a mode the state z = [x, u, m_L, 1] is propagated exactly by the mode's matrix
  exponential over one sub-step, for every member of the batch in one vectorised product;
* a member whose guards become positive during a sub-step has the switching event located by
  bisection on the exact solution (precomputed exponentials of h/2^j), its state snapped onto
  the boundary by its ``ThrottlePlant`` and the next mode selected by the model's boundary rules
  (``CTModel.select_mode``), with the plant's rule for a switch that repeats at once;
* at each sample the held input changes; a member whose guards are positive for the new input,
  or whose plate is pinned at a stop, re-selects its mode, as the plant's step does.

So the modes, the boundary rules and the stop handling are the plant's own (the tests hold the
two to 1e-6 deg through both stops and limp-home); the batch only shares the products. The
exponentials are numpy products rather than scipy.linalg.expm, whose LAPACK calls cost ~10 ms
each on a machine whose BLAS threads contend (about 20 us here).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams
from etcgen.model.ct import FrictionMode, Segment
from etcgen.model.plant import GUARD_TOL, MAX_EVENTS_PER_SAMPLE, ZENO_STEP, ThrottlePlant

Array = NDArray[np.float64]

#: Longest sub-step of the batched propagation [s]: guards are checked at least this often, so
#: that a guard that crosses and returns within a sub-step (presliding rings at ~35 Hz) is not
#: missed; the plant's own default is finer (0.25 ms) for the closed-loop benches.
MAX_SUBSTEP_S = 1e-3
#: Bisection depth of an event inside a sub-step: located to h/2^EVENT_LEVELS (60 ps at 1 ms).
EVENT_LEVELS = 24

_KEYS = [(fm, seg) for fm in FrictionMode for seg in Segment]
_INDEX = {k: i for i, k in enumerate(_KEYS)}
_PINNED = np.array([fm in (FrictionMode.STOP_LOW, FrictionMode.STOP_HIGH) for fm, _ in _KEYS])
_N_STATE = 4  # [i_a, omega_m, theta, m_f] with armature dynamics (eq. 1)
_N_AUG = _N_STATE + 3
_MAX_GUARDS = 6


@dataclass(frozen=True)
class SimOutput:
    """Sampled outputs of a batch: angle and current at the start of every sample."""

    theta_deg: Array  # (batch, samples)
    current_A: Array  # (batch, samples)
    max_abs_current_A: Array  # (batch,) over every sub-step
    max_abs_omega_rad_s: Array  # (batch,)


def substeps_for(dt: float) -> int:
    """Sub-steps per sample so that none is longer than MAX_SUBSTEP_S."""
    return max(1, int(np.ceil(dt / MAX_SUBSTEP_S - 1e-9)))


def dyadic_expm(M: Array, h: float, levels: int) -> Array:
    """exp(M h / 2^j) for j = 0 .. levels of a stack of matrices M (..., n, n), numpy only.

    Each level by its own scaling and squaring of a degree-12 Taylor polynomial (norm of the
    scaled argument at most 1/2), so that no level inherits the rounding of a finer one.
    scipy.linalg.expm would do, but its LAPACK calls cost ~10 ms each on a loaded machine
    whose BLAS threads contend, against ~20 us for these numpy products.
    """
    out = np.empty((levels + 1, *M.shape))
    eye = np.broadcast_to(np.eye(M.shape[-1]), M.shape)
    norm = float(np.max(np.abs(M).sum(axis=-1))) * h
    for j in range(levels + 1):
        a = norm / 2.0**j
        s = max(0, int(np.ceil(np.log2(a / 0.5)))) if a > 0.5 else 0
        X = M * (h / 2.0 ** (j + s))
        term = eye.copy()
        acc = eye.copy()
        for k in range(1, 13):
            term = term @ X / k
            acc = acc + term
        for _ in range(s):
            acc = acc @ acc
        out[j] = acc
    return out


def _dyadic_levels(frac: float) -> list[int]:
    """Levels j (pieces 2^-j) whose sum is frac in [0, 1] to 2^-EVENT_LEVELS, largest last."""
    n = round(frac * 2**EVENT_LEVELS)
    return [j for j in range(EVENT_LEVELS, -1, -1) if n >> (EVENT_LEVELS - j) & 1]


class BatchPlant:
    """A batch of CT plants (one parameter set each) driven by one held-input record."""

    def __init__(self, params: Sequence[ThrottleParams], dt: float) -> None:
        self.params = list(params)
        self.dt = dt
        self.n_sub = substeps_for(dt)
        self.h = dt / self.n_sub
        b = len(self.params)
        # the plants lend their model (modes, boundary rules) and their snapping of a state
        # onto a crossed boundary; their own step is not used
        self.plants = [ThrottlePlant(p, armature=True, substep=self.h) for p in self.params]
        nk = len(_KEYS)
        self.phis = np.zeros((b, EVENT_LEVELS + 1, nk, _N_AUG, _N_AUG))
        self.zeno = np.zeros((b, nk, _N_AUG, _N_AUG))
        self.G = np.zeros((b, nk, _MAX_GUARDS, _N_AUG))
        self.G[:, :, :, -1] = -1.0  # padding rows: never positive
        for i, plant in enumerate(self.plants):
            M = np.array([plant.model.modes[key].augmented for key in _KEYS])
            self.phis[i] = dyadic_expm(M, self.h, EVENT_LEVELS)
            self.zeno[i] = dyadic_expm(M, ZENO_STEP, 0)[0]
            for k, key in enumerate(_KEYS):
                g = plant.model.modes[key].G
                self.G[i, k, : g.shape[0]] = g
        # one product gives the next state and its guards: rows [phi; G phi]
        self.step_op = np.concatenate(
            [self.phis[:, 0], np.einsum("bkgj,bkjl->bkgl", self.G, self.phis[:, 0])], axis=2
        )

    def run(
        self,
        u: Array,
        theta0_deg: float | Array,
        m_L: float | Array = 0.0,
    ) -> SimOutput:
        """Simulate every member from rest at theta0 (with u[0] applied) through the record u.

        Row k of the outputs is the state at the start of sample k, before u[k] acts for dt.
        """
        bsz = len(self.plants)
        n = len(u)
        th0 = np.broadcast_to(np.asarray(theta0_deg, dtype=float), (bsz,))
        mL = np.broadcast_to(np.asarray(m_L, dtype=float), (bsz,))
        z = np.zeros((bsz, _N_AUG))
        mode = np.zeros(bsz, dtype=int)
        for i, plant in enumerate(self.plants):
            x0 = plant.model.rest_state(float(th0[i]), float(u[0]), float(mL[i]))
            key, xs = plant.model.select_mode(x0, float(u[0]), float(mL[i]))
            z[i, :_N_STATE] = xs
            mode[i] = _INDEX[key]
        z[:, 5] = mL
        z[:, 6] = 1.0
        theta = np.empty((bsz, n))
        cur = np.empty((bsz, n))
        imax = np.zeros(bsz)
        wmax = np.zeros(bsz)
        rows = np.arange(bsz)
        op = self.step_op[rows, mode]
        G = self.G[rows, mode]
        for k in range(n):
            theta[:, k] = z[:, 2]
            cur[:, k] = z[:, 0]
            uk = float(u[k])
            z[:, 4] = uk
            g0 = np.matmul(G, z[:, :, None])[:, :, 0]
            # a pinned plate is released by the model's selection at the sample, as in the
            # plant's step: the pull-off guard row of a stop mode lacks the spring's constant
            # term (CTModel._guards), so it cannot be relied on alone
            again = np.any(g0 > GUARD_TOL, axis=1) | _PINNED[mode]
            for ii in np.flatnonzero(again):
                i = int(ii)
                mode[i] = self._reselect(i, z[i], uk, float(mL[i]))
                op[i], G[i] = self.step_op[i, mode[i]], self.G[i, mode[i]]
            for _ in range(self.n_sub):
                y = np.matmul(op, z[:, :, None])[:, :, 0]
                crossed = np.any(y[:, _N_AUG:] > GUARD_TOL, axis=1)
                zn = y[:, :_N_AUG]
                if crossed.any():
                    for ii in np.flatnonzero(crossed):
                        i = int(ii)
                        zn[i], mi = self._event_step(i, z[i], int(mode[i]), uk, float(mL[i]))
                        mode[i] = mi
                        op[i], G[i] = self.step_op[i, mode[i]], self.G[i, mode[i]]
                z = np.ascontiguousarray(zn)
                np.maximum(imax, np.abs(z[:, 0]), out=imax)
                np.maximum(wmax, np.abs(z[:, 1]), out=wmax)
        return SimOutput(theta, cur, imax, wmax)

    def _reselect(self, i: int, z: Array, u: float, m_L: float) -> int:
        key, xs = self.plants[i].model.select_mode(z[:_N_STATE], u, m_L)
        z[:_N_STATE] = xs
        return _INDEX[key]

    def _event_step(self, i: int, z0: Array, mode: int, u: float, m_L: float) -> tuple[Array, int]:
        """One sub-step of member i through the switching events inside it.

        The sub-step is a queue of dyadic pieces h/2^j; a piece whose end crosses a guard is
        split in two, down to h/2^EVENT_LEVELS, where the crossing counts as located: the state
        is snapped onto the boundary of the guard crossed furthest (ThrottlePlant._snap) and
        the next mode selected by the model's boundary rules (CTModel.select_mode), as the
        plant does after its root finding.
        """
        plant = self.plants[i]
        model = plant.model
        z = z0.copy()
        pieces = [0]  # levels j of the pieces h/2^j still to go, the next one last
        events = 0
        moved = True  # time has passed since the last switch (else a switch would repeat)
        while pieces:
            j = pieces.pop()
            zn = self.phis[i, j, mode] @ z
            g = self.G[i, mode] @ zn
            if not np.any(g > GUARD_TOL):
                z, moved = zn, True
                continue
            if j < EVENT_LEVELS:
                pieces += [j + 1, j + 1]
                continue
            key = _KEYS[mode]
            crossed = int(np.argmax(g))
            snapped = plant._snap(zn[:_N_STATE], model.modes[key], crossed)
            new_key, xs = model.select_mode(snapped, u, m_L)
            z = zn
            z[:_N_STATE] = xs
            if new_key == key and not moved:
                # the plant's rule for a switch that repeats at once (a plate driven into a
                # stop while its presliding state pushes it off): creep ZENO_STEP ignoring the
                # guard, then clamp to the travel and select again
                left = sum(2.0**-lv for lv in pieces) * self.h - ZENO_STEP
                z = self.zeno[i, _INDEX[key]] @ z
                new_key, xs = model.select_mode(plant._clamp_travel(z[:_N_STATE]), u, m_L)
                z[:_N_STATE] = xs
                pieces = _dyadic_levels(max(left, 0.0) / self.h)
            moved = False
            mode = _INDEX[new_key]
            events += 1
            if events > MAX_EVENTS_PER_SAMPLE:
                raise RuntimeError(f"plant: more than {MAX_EVENTS_PER_SAMPLE} mode switches")
        return z, mode


def simulate(
    params: ThrottleParams, u: Array, dt: float, theta0_deg: float, m_L: float = 0.0
) -> SimOutput:
    """One parameter set through the record u (a batch of one)."""
    return BatchPlant([params], dt).run(u, theta0_deg, m_L)
