"""Unscented Kalman filter for the unmeasured throttle states (paper Sec. III-C, eqs. 17-18).

State (SI at the API): [omega_m, theta, m_f], then the load terms:
- with ``ukf.load_state``, the load torque m_L (a random walk, faster while the plate moves fast:
  ``q_m_L_moving_Nm``);
- with ``ukf.friction_state``, the friction's share d_f off the model (a random walk: the
  throttle's Coulomb friction is (1 + d_f) M_C, so its friction torque is m_f + d_f m_f).
Together they add the torque m_L + d_f m_f to the model's, which acts on the plate exactly like
a voltage offset R_a (m_L + d_f m_f) / (K_t K_ch) (eq. 3 with eq. 8), so F passes it to the DT
PWA model as a shifted input, and the step compensates it (``load_offset_V``). While the reading
rests (``load_rest_samples``) the update leaves their means. Their sigma points (the Cholesky
columns of the load terms, last in the state, move only the load terms) differ from the central
point only in the offset, so they are propagated by the central point's affine map instead of
locating their own: within a cell the map is affine in the offset, and the load terms' spread is
a small share of the torque. F is the DT PWA model, H picks theta. The measurement noise is the
quantiser's q^2/12 plus the sensor noise. Internally the state is scaled (m_f and m_L by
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
        s = params.design.m_f_scale
        #: the load terms after [omega, theta, m_f]: (name, scale, p0 std, q std), SI
        terms = [("m_L", s, u.p0_m_L_Nm, u.q_m_L_Nm)] if u.load_state else []
        terms += [("d_f", 1.0, u.p0_d_f, u.q_d_f)] if u.friction_state else []
        self.n = 3 + len(terms)
        names = [t[0] for t in terms]
        #: index of m_L and of d_f in the state (None: not estimated)
        self.i_load = 3 + names.index("m_L") if "m_L" in names else None
        self.i_fric = 3 + names.index("d_f") if "d_f" in names else None
        self.scale = np.array([1.0, 1.0, s] + [t[1] for t in terms])
        #: the sigma points F locates: the central one and those of [omega, theta, m_f]; the
        #: load terms' own points take the central point's map (module docstring)
        self.located = np.zeros(2 * self.n + 1, dtype=bool)
        self.located[:4] = True
        self.located[self.n + 1 : self.n + 4] = True
        lam = u.alpha**2 * (self.n + u.kappa) - self.n
        self._c = self.n + lam  # sigma points at mean +- sqrt(c) columns of chol(P)
        self.wm = np.full(2 * self.n + 1, 1.0 / (2.0 * self._c))
        self.wc = self.wm.copy()
        self.wm[0] = lam / self._c
        self.wc[0] = lam / self._c + (1.0 - u.alpha**2 + u.beta)
        q_std = np.array([u.q_omega_rad_s, u.q_theta_deg, u.q_m_f_Nm] + [t[3] for t in terms])
        self.Q = np.diag((q_std * self.scale) ** 2)
        #: extra m_L variance per sample (internal units: (q_m_L_moving_Nm m_f_scale)^2) while
        #: |omega-hat| > moving_omega; 0 without the m_L state
        self.q_moving = (u.q_m_L_moving_Nm * s) ** 2 if self.i_load is not None else 0.0
        self.moving_omega = u.moving_omega_rad_s
        #: the load terms are held while the reading stays unchanged for this many samples
        #: (0: never)
        self.load_rest = UnchangedReading(u.load_rest_samples if terms else 0)
        #: a sliding mean faster than this propagates every sigma point with its m_f
        #: (``_sliding_fast``)
        self.slide_omega = u.slide_omega_rad_s
        self.m_c_internal = params.friction.M_C_Nm * s
        self.quantised = u.quantised_update
        p0_std = np.array(
            [u.p0_omega_rad_s, params.sensor.quantum_deg, u.p0_m_f_Nm] + [t[2] for t in terms]
        )
        self.P0 = np.diag((p0_std * self.scale) ** 2)
        self.R_quantum = params.sensor.quantum_deg**2 / 12.0
        self.R_noise = params.sensor.noise_std_deg**2
        self.volt_per_Nm = params.volt_per_Nm  # a load torque acts as this voltage offset per N m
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

    def anchor_at_rest(self, theta_meas_deg: float, half_width_deg: float) -> None:
        """The plate rests at the reading: omega^ := 0 and theta^ within ``half_width_deg`` of
        it (both are in SI in the filter's state too); the covariance stays."""
        self.z[0] = 0.0
        lo, hi = theta_meas_deg - half_width_deg, theta_meas_deg + half_width_deg
        self.z[1] = min(max(float(self.z[1]), lo), hi)

    @property
    def x_si(self) -> Array:
        """Estimate [omega_rad_s, theta_deg, m_f_Nm(, m_L_Nm)(, d_f)]."""
        return self.z / self.scale

    @property
    def has_load_terms(self) -> bool:
        """Whether the filter estimates a load torque (m_L, d_f) that the step compensates."""
        return self.n > 3

    def load_offset_V(self) -> float:
        """The voltage that compensates the estimated load terms, R_a (m_L + d_f m_f) / (K_t K_ch)
        (0 without them)."""
        return float(self._offset_Nm(self.x_si[None, :])[0]) * self.volt_per_Nm

    def _offset_Nm(self, X: Array) -> Array:
        """The torque m_L + d_f m_f the load terms add, per row of the SI states X."""
        out = np.zeros(len(X))
        if self.i_load is not None:
            out = out + X[:, self.i_load]
        if self.i_fric is not None:
            out = out + X[:, self.i_fric] * X[:, 2]
        return out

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
        """eq. (17): the DT PWA model on every sigma point (internal coordinates); the load
        terms' own sigma points take the central point's map (module docstring)."""
        X = Z / self.scale
        offset = self._offset_Nm(X) * self.volt_per_Nm  # a voltage offset (eqs. 3, 8)
        x4 = np.column_stack([X[:, :3], self.u_prev - offset])
        located = self.located
        xn = np.empty_like(x4)
        dyn = np.empty(len(X), dtype=np.int64)
        xn[located], dyn[located] = self.model.step_batch(x4[located], u - offset[located])
        shared = ~located
        if shared.any():
            d = self.model.dynamics[int(dyn[0])]
            Xi = self.model.to_internal(x4[shared])
            xn[shared] = self.model.to_si(Xi @ d.A.T + np.outer(u - offset[shared], d.B) + d.f)
            dyn[shared] = dyn[0]
        self.last_dynamics = dyn
        return np.column_stack([xn[:, :3], X[:, 3:]]) * self.scale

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
        i = self.i_load
        assert i is not None  # q_moving > 0 only with the m_L state
        Q[i, i] += self.q_moving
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
        held = self.z[3:].copy()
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
        if load_held:  # the load terms stay; their variance updates (a long rest does not grow it)
            self.z[3:] = held
        return UpdateResult(True, float(nis))

    def _load_at_rest(self, theta_meas_deg: float) -> bool:
        """Whether the reading stayed unchanged for ``ukf.load_rest_samples`` samples (counted
        here, on every reading): then the update leaves m_L^ and d_f^ where they are. At rest
        the load and the presliding friction torque act as one sum that the reading cannot
        split, and the update would move m_L^ by the quantisation error of the reading (the
        plate rests anywhere in its quantum) as if it were a load. Their variance updates as
        usual, so that it does not grow over a long rest and throw them at the first move."""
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
