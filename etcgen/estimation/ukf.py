"""Unscented Kalman filter for the unmeasured throttle states (paper Sec. III-C, eqs. 17-18).

State (SI at the API): [omega_m, theta, m_f] and, with ``ukf.load_state``, the load torque m_L
(a random walk, faster while the plate moves fast: ``q_m_L_moving_Nm``; it acts on the plate
exactly like a voltage offset R_a m_L / (K_t K_ch), eq. 3 with eq. 8, so F passes it to the DT
PWA model as a shifted input; while the reading rests, ``load_rest_samples``, the update leaves
its mean). F is the DT PWA model, H picks theta. The measurement noise is
the quantiser's q^2/12 plus the sensor noise. Internally the state is scaled (m_f and m_L by
``design.m_f_scale``, as in the synthesis) so that the covariance stays well conditioned in
float32 as well.

Options (off by default; measured trade-offs in the parameter file):
- ``quantised_update``: where the prior of the reading is narrow (sd <= 2 quanta) and the
  reading's cell likely, the update conditions on theta_meas +- q/2 (moment matching of the
  truncated normal) instead of adding q^2/12 of Gaussian noise, so a reading the prediction
  already explains leaves the estimate where the model put it;
- ``slide_omega_rad_s``: a sliding mean faster than this propagates every sigma point with its
  own m_f (no sigma point in a breakaway cell; removes omega-hat's 3-5 rad/s lag in fast moves).

Robustness:
- innovation gating: the normalised innovation nu / sqrt(S) is compared with ``gate_sigma``; S
  includes a model-error term that grows with the estimated speed (the DT model errs by a few
  tenths of a degree per step while moving), so genuine motion is never gated out while an outlier
  at rest is;
- re-acquisition: after ``gate_reacquire`` consecutive gated measurements the next finite one
  that the gate would also reject is accepted, with P0 added to the covariance first (one that
  passes the gate is accepted as usual, without widening): an outlier lasts a sample, a
  disagreement that persists means the estimate has lost the plate (a model error off the
  nominal plant, a stuck reading that releases), and gating it any longer lets the plate run
  away from a prediction the law steers by;
- the covariance is symmetrised after each update; the sigma-point square root is a Cholesky
  factor, retried once with a diagonal jitter; if that also fails, the covariance is reset to P0
  (the mean is kept) and the event is counted in ``cholesky_resets``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams
from etcgen.model.pwa import PWAModel
from etcgen.model.sensor import UnchangedReading

Array = NDArray[np.float64]

JITTER_REL = 1e-9  # diagonal jitter (relative to the trace) for a failed Cholesky factorisation
#: The quantised update acts where the prior of the reading is narrower than this many quanta
#: (wider, the Gaussian q^2/12 update is as good: Sheppard's correction) ...
CELL_SD_MAX_QUANTA = 2.0
#: ... and gives the reading's cell at least this prior probability (farther out, the tails'
#: moments lose their accuracy in float32: the Gaussian update takes the surprise instead).
CELL_P_MIN = 1e-3
INV_SQRT2, INV_SQRT2PI = 1.0 / math.sqrt(2.0), 1.0 / math.sqrt(2.0 * math.pi)


@dataclass(frozen=True)
class UpdateResult:
    accepted: bool  # False: the measurement was gated out, the prediction is kept
    nis_sigma: float  # |innovation| / sqrt(S)


class ThrottleUKF:
    """UKF with F = the DT PWA model and H = theta (SI at every method)."""

    def __init__(self, params: ThrottleParams, model: PWAModel | None = None) -> None:
        self.p = params
        self.model = PWAModel(ukf_model_params(params)) if model is None else model
        u = params.ukf
        self.n = 4 if u.load_state else 3
        s = params.design.m_f_scale
        self.scale = np.array([1.0, 1.0, s, s])[: self.n]
        lam = u.alpha**2 * (self.n + u.kappa) - self.n
        self._c = self.n + lam  # sigma points at mean +- sqrt(c) columns of chol(P)
        self.wm = np.full(2 * self.n + 1, 1.0 / (2.0 * self._c))
        self.wc = self.wm.copy()
        self.wm[0] = lam / self._c
        self.wc[0] = lam / self._c + (1.0 - u.alpha**2 + u.beta)
        q_std = np.array([u.q_omega_rad_s, u.q_theta_deg, u.q_m_f_Nm, u.q_m_L_Nm])[: self.n]
        self.Q = np.diag((q_std * self.scale) ** 2)
        #: extra m_L variance per sample (internal units: (q_m_L_moving_Nm m_f_scale)^2) while
        #: |omega-hat| > moving_omega; 0 without the m_L state
        self.q_moving = (u.q_m_L_moving_Nm * s) ** 2 if self.n == 4 else 0.0
        self.moving_omega = u.moving_omega_rad_s
        #: m_L is held while the reading stays unchanged for this many samples (0: never)
        self.load_rest = UnchangedReading(u.load_rest_samples if self.n == 4 else 0)
        #: a sliding mean faster than this propagates every sigma point with its m_f
        #: (``_sliding_fast``)
        self.slide_omega = u.slide_omega_rad_s
        self.m_c_internal = params.friction.M_C_Nm * s
        self.quantised = u.quantised_update
        p0_std = np.array([u.p0_omega_rad_s, params.sensor.quantum_deg, u.p0_m_f_Nm, u.p0_m_L_Nm])[
            : self.n
        ]
        self.P0 = np.diag((p0_std * self.scale) ** 2)
        self.R_quantum = params.sensor.quantum_deg**2 / 12.0
        self.R_noise = params.sensor.noise_std_deg**2
        self.volt_per_Nm = params.volt_per_Nm  # m_L acts as this voltage offset per N m
        self.cholesky_resets = 0
        self.cell_updates = 0  # measurement updates on the quantisation cell (diagnostics)
        self.shared_m_f_predictions = 0  # predictions with every sigma point at the mean's m_f
        self.gated_run = 0  # consecutive gated-out measurements
        #: DT dynamics of each sigma point at the last prediction (diagnostics: where F switches)
        self.last_dynamics = np.full(2 * self.n + 1, -1, dtype=np.int64)
        self.z = np.zeros(self.n)
        self.P = self.P0.copy()
        self.u_prev = 0.0

    # ---- state -----------------------------------------------------------------------------
    def init(self, theta_meas_deg: float, u_prev: float = 0.0) -> None:
        """Plate assumed at rest at the measured angle, friction state unknown (P0)."""
        self.z = np.zeros(self.n)
        self.z[1] = theta_meas_deg
        self.P = self.P0.copy()
        self.u_prev = u_prev
        self.gated_run = 0
        self.load_rest.reset(theta_meas_deg)

    @property
    def x_si(self) -> Array:
        """Estimate [omega_rad_s, theta_deg, m_f_Nm(, m_L_Nm)]."""
        return self.z / self.scale

    @property
    def std_si(self) -> Array:
        return np.sqrt(np.diag(self.P)) / self.scale

    # ---- unscented transform ----------------------------------------------------------------
    def _sqrt(self, P: Array) -> Array:
        try:
            return np.asarray(np.linalg.cholesky(P), dtype=float)
        except np.linalg.LinAlgError:
            pass
        jitter = JITTER_REL * max(float(np.trace(P)), 1e-12)
        try:
            return np.asarray(np.linalg.cholesky(P + jitter * np.eye(self.n)), dtype=float)
        except np.linalg.LinAlgError:
            self.cholesky_resets += 1
            self.P = self.P0.copy()
            return np.asarray(np.linalg.cholesky(self.P), dtype=float)

    def _sigma_points(self) -> Array:
        S = self._sqrt(self.P) * np.sqrt(self._c)
        return np.vstack([self.z, self.z + S.T, self.z - S.T])

    def _f(self, Z: Array, u: float) -> Array:
        """eq. (17): the DT PWA model on every sigma point (internal coordinates)."""
        X = Z / self.scale
        m_L = X[:, 3] if self.n == 4 else np.zeros(len(X))
        offset = m_L * self.volt_per_Nm  # m_L acts as a voltage offset (eqs. 3, 8)
        x4 = np.column_stack([X[:, :3], self.u_prev - offset])
        xn, dyn = self.model.step_batch(x4, u - offset)
        self.last_dynamics = np.asarray(dyn, dtype=np.int64)
        out = np.column_stack([xn[:, :3], m_L]) if self.n == 4 else xn[:, :3]
        return out * self.scale

    # ---- filter steps -----------------------------------------------------------------------
    def predict(self, u: float) -> None:
        """Time update with the voltage applied over the coming sample."""
        Q = self._process_noise()
        Z = self._sigma_points()
        if self._sliding_fast():
            Z[:, 2] = self.z[2]
            self.shared_m_f_predictions += 1
        Z = self._f(Z, u)
        z = self.wm @ Z
        D = Z - z
        self.z = z
        self.P = _sym(D.T @ (self.wc[:, None] * D) + Q)
        self.u_prev = u

    def _sliding_fast(self) -> bool:
        """The mean slides (s m_f >= M_C with s the sign of omega) faster than
        ``ukf.slide_omega_rad_s`` (0: never): then every sigma point is propagated with the
        mean's m_f. The sliding
        map neither reads m_f nor leaves it free (m_f+ := s (1 + eps) M_C), while a point that
        m_f's spread puts below M_C falls into a breakaway cell (presliding until T/(2n), with
        its damping), which is not a state a plate this fast can be in: such points made
        omega-hat lag a fast move by 3-5 rad/s."""
        w, m_f = float(self.z[0]), float(self.z[2])
        if self.slide_omega <= 0.0:  # off
            return False
        if w > self.slide_omega:
            return m_f >= self.m_c_internal
        if w < -self.slide_omega:
            return m_f <= -self.m_c_internal
        return False

    def _process_noise(self) -> Array:
        """Q, with the m_L random walk widened by ``q_m_L_moving_Nm`` while the estimated speed
        (before this prediction) exceeds ``moving_omega_rad_s``: a long fast move is where an
        inertia or torque constant off the model shows as a torque error, and m_L then takes it
        up within a sample or two instead of letting the law brake late on the nominal model."""
        if self.q_moving <= 0.0 or not abs(float(self.z[0])) > self.moving_omega:
            return self.Q
        Q = self.Q.copy()
        Q[3, 3] += self.q_moving
        return Q

    def update(self, theta_meas_deg: float) -> UpdateResult:
        """Measurement update with one quantised angle (eq. 18: H = theta plus noise).

        H is linear, so the unscented transform is exact without sigma points: the predicted
        measurement is z_1, its spread P_11 and the cross covariance P e_1 (the weights sum to
        one, the points are symmetric and 2 wc_i (n + lambda) = 1 for i > 0)."""
        load_held = self._load_at_rest(theta_meas_deg)
        y_mean = float(self.z[1])
        model_err = self.p.ukf.model_error_deg + self.p.ukf.model_error_deg_per_rad_s * abs(
            float(self.z[0])
        )
        Sz = float(self.P[1, 1]) + self.R_noise + model_err**2  # the reading's error, unquantised
        S = Sz + self.R_quantum
        nu = theta_meas_deg - y_mean
        nis = abs(nu) / np.sqrt(S)
        if not nis <= self.p.ukf.gate_sigma:  # also NaN and inf
            if not (self.gated_run >= self.p.ukf.gate_reacquire and np.isfinite(nu)):
                self.gated_run += 1
                return UpdateResult(False, float(nis))
            # re-acquisition: the disagreement outlasted an outlier; accept it, widened
            self.P = self.P + self.P0
            Sz = float(self.P[1, 1]) + self.R_noise + model_err**2
            S = Sz + self.R_quantum
        self.gated_run = 0
        m_L = float(self.z[3]) if load_held else 0.0
        C = self.P[:, 1].copy()
        cell = self._cell_moments(nu, Sz) if self.quantised else None
        if cell is None:
            K = C / S
            self.z = self.z + K * nu
            self.P = _sym(self.P - np.outer(K, K) * S)
        else:  # moment matching: E[x | cell] and Cov[x | cell] of the linear-Gaussian prior
            shift, var = cell
            self.cell_updates += 1
            self.z = self.z + C * (shift / Sz)
            self.P = _sym(self.P - np.outer(C, C) * ((Sz - var) / Sz**2))
        if load_held:  # m_L^ stays; its variance updates, so that a long rest does not build it up
            self.z[3] = m_L
        return UpdateResult(True, float(nis))

    def _load_at_rest(self, theta_meas_deg: float) -> bool:
        """Whether the reading stayed unchanged for ``ukf.load_rest_samples`` samples (counted
        here, on every reading): then the update leaves m_L^ where it is. At rest the load and
        the presliding friction torque act as one sum that the reading cannot split, and the
        update would move m_L^ by the quantisation error of the reading (the plate rests
        anywhere in its quantum) as if it were a load. Its variance updates as usual, so that
        it does not grow over a long rest and throw m_L^ at the first move."""
        return self.load_rest.rests(theta_meas_deg)

    def _cell_moments(self, nu: float, Sz: float) -> tuple[float, float] | None:
        """Mean shift and variance of the prior N(0, Sz) of the reading's error (theta plus
        model error and sensor noise, relative to the prediction) truncated to the reading's
        quantisation cell [nu - q/2, nu + q/2]; None where the Gaussian update is used instead
        (``CELL_SD_MAX_QUANTA``, ``CELL_P_MIN``)."""
        q = self.p.sensor.quantum_deg
        sd = math.sqrt(Sz)
        if not sd <= CELL_SD_MAX_QUANTA * q:
            return None
        a, b = (nu - 0.5 * q) / sd, (nu + 0.5 * q) / sd
        if a > 0.0:  # the probability from the nearer tail (no cancellation)
            prob = 0.5 * (math.erfc(a * INV_SQRT2) - math.erfc(b * INV_SQRT2))
        else:
            prob = 0.5 * (math.erfc(-b * INV_SQRT2) - math.erfc(-a * INV_SQRT2))
        if not prob >= CELL_P_MIN:
            return None
        pa, pb = math.exp(-0.5 * a * a) * INV_SQRT2PI, math.exp(-0.5 * b * b) * INV_SQRT2PI
        ratio = (pa - pb) / prob
        var = Sz * (1.0 + (a * pa - b * pb) / prob - ratio * ratio)
        return sd * ratio, min(max(var, 0.0), Sz)


def ukf_model_params(p: ThrottleParams) -> ThrottleParams:
    """The parameters of the UKF's DT model: the design's, with ``ukf.switch_subdivisions``."""
    design = dataclasses.replace(p.design, switch_subdivisions=p.ukf.switch_subdivisions)
    return dataclasses.replace(p, design=design)


def _sym(P: Array) -> Array:
    return 0.5 * (P + P.T)
