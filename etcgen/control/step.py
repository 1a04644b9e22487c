"""The full 5 ms control step in Python: the reference the generated ``etc_step`` must equal.

One sample, in this order (the C API contract of ``etc_step``):

1. bad input: theta_meas or ref non-finite or outside ``[sensor.min_deg, sensor.max_deg]`` ->
   ``BAD_INPUT``. The measurement update is skipped (the estimate keeps its prediction), the
   prefilter keeps its state, and the safe voltage is the law's previous voltage (as 7.),
   which holds the plate near where it is; the UKF still predicts with it.
2. prefilter r_f with ref (clamped to the travel less ``prefilter.stop_inset_deg``, paper Sec. V);
3. UKF measurement update with theta_meas (gating inside the filter); then the rest detector
   (``prefilter.rest_samples`` > 0): a reading unchanged for that many samples since the
   reference last changed means the plate rests, and the estimate is anchored there
   (omega^ := 0, theta^ within half a quantum of the reading), since a plate at rest moves the
   prediction of a model that differs from the plant (a weaker motor, more friction) while the
   reading cannot. The count starts afresh with every new reference: a step from rest moves
   the plate inside its quantum for a sample or two before the reading changes, and an
   anchored omega^ = 0 there would make the law push again;
4. the estimate is clamped to the law's input box (``meta["input_box_si"]``) so that a
   momentarily wild estimate is never a bad input to the law; then the prefilter's far-side
   snap with the clamped angle (r_f := r where r lies between the plate and r_f) and its rest
   snap with the clamped speed (r_f := r near r at rest, :mod:`etcgen.control.prefilter`);
5. at rest within the tracking origin of r (|r - theta_meas| <= design.tracking_error_deg,
   r_f = r) du = 0 with status 0, the quiet steady state of X^I, whatever the estimated
   presliding state (one quantum cannot observe it), and the applied voltage (the load offset
   of 7. included) is held; otherwise
   the motor's authority learned at rest (:mod:`etcgen.control.authority`): a reading that
   stays unchanged while the law's previous voltage lies beyond the model's friction band of
   that reading updates the gain g of applied per model voltage, and the law's previous
   voltage moves to the band's edge; then the
   law on xbar = [omega^, theta^, m_f^, u_prev, r_f] with u_prev the law's own previous voltage;
   if it answers OUTSIDE with r_f farther than ``governor_deg`` from theta^, the law once more
   with the reference governed to that distance (:mod:`etcgen.control.governor`);
6. fallback (:func:`etcgen.control.fallback.fallback_voltage`) when the law still answers OUTSIDE;
7. the plant's voltage g u_law plus the load offset R_a m_L / (K_t K_ch) when the m_L state is
   on (taken on every sample the law answers above level 0 or falls back; X^I keeps the offset
   it was entered with, so that its du = 0 keeps the applied voltage), limited (when either
   acts) so that the current of eq. (8) at the law's last speed input stays within
   ``limits.i_a_max_A`` (or the law's own);
8. saturation of the total to +-u_max and to the du limit around the previous total;
9. UKF prediction with the model's voltage, the applied one over g.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ThrottleParams, stored_params
from etcgen.control.authority import AuthorityGain
from etcgen.control.fallback import armature_current, fallback_voltage, voltage_for_current
from etcgen.control.governor import governed_reference, governor_step_deg
from etcgen.control.prefilter import Prefilter
from etcgen.estimation.ukf import ThrottleUKF
from etcgen.law.model import LawModel, c_budget
from etcgen.law.tables import build_tables
from etcgen.model.sensor import UnchangedReading
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.law import BAD_INPUT, OUTSIDE, ReferenceLaw

Array = NDArray[np.float64]
#: A law maps xbar (SI + degrees) to (du_volt, status): status >= 0 the level used, else
#: OUTSIDE / BAD_INPUT (the codes of the C API).
Law = Callable[[Array], tuple[float, int]]


@dataclass(frozen=True)
class StepResult:
    u_volt: float  # applied voltage
    status: int  # level used, OUTSIDE (fallback applied) or BAD_INPUT
    xbar: Array  # the law's input (after the clamp); unchanged on BAD_INPUT
    accepted: bool  # the UKF accepted the measurement
    governed: bool = False  # the law answered for the governed reference
    held: bool = False  # the quiet steady state held the applied voltage (step 5)


class ControlStep:
    """Prefilter + UKF + law + fallback + saturation, one call per sample."""

    def __init__(
        self,
        params: ThrottleParams,
        law: Law,
        input_lo: Array,
        input_hi: Array,
        ukf: ThrottleUKF | None = None,
        governor_deg: float = 0.0,
    ) -> None:
        self.p = params
        self.law = law
        self.governor_deg = governor_deg  # e_gov; 0: no governor
        self.lo, self.hi = np.asarray(input_lo, float), np.asarray(input_hi, float)
        self.ukf = ThrottleUKF(params) if ukf is None else ukf
        self.prefilter = Prefilter.from_params(params)
        self.u_law = 0.0  # the law's own previous voltage (u_prev of xbar)
        self.u_total = 0.0  # the previous applied voltage
        self.u_load = 0.0  # the load offset applied (V), as X^I last found it
        self.xbar = np.zeros(5)
        self.rest = UnchangedReading(params.prefilter.rest_samples)  # the rest detector (0: off)
        self.rest_ref = 0.0  # the (clamped, float32) reference the detector's count belongs to
        self.authority = AuthorityGain(params)

    def init(self, theta_meas_deg: float) -> None:
        """r_f = theta_meas, u_prev = 0, the filter at rest with P0 (an invalid theta_meas:
        the lowest reference, the lower stop plus ``prefilter.stop_inset_deg``)."""
        if not self._valid(theta_meas_deg):
            theta_meas_deg = self.prefilter.r_min_deg
        self.ukf.init(theta_meas_deg, 0.0)
        self.prefilter.reset(theta_meas_deg)
        self.u_law = self.u_total = self.u_load = 0.0
        self.xbar = np.zeros(5)  # as etc_init: the offset limit reads xbar[0] on bad input
        self.rest.reset(theta_meas_deg)
        self.rest_ref = float(np.float32(self.prefilter.r_f_deg))
        self.authority.reset(theta_meas_deg)

    def _valid(self, x: float) -> bool:
        s = self.p.sensor
        return math.isfinite(x) and s.min_deg <= x <= s.max_deg

    def _plant_voltage(self, u_law: float) -> float:
        """The learned gain times u_law plus the load offset (eqs. 3, 8), limited so that the
        armature current of eq. (8) at the law's last speed input (omega-hat clamped to its box,
        xbar[0]; kept on bad input) stays within ``limits.i_a_max_A``, or within the law's own
        current where that is larger: a gain or an m_L that took up a model error must not drive
        the plant past its current."""
        if not self.ukf.has_load_terms and not self.authority.enabled:
            return u_law
        u = self.authority.gain * u_law + self.u_load
        w = float(self.xbar[0])
        i_cap = max(abs(armature_current(self.p, u_law, w)), self.p.limits.i_a_max_A)
        u_lo, u_hi = voltage_for_current(self.p, -i_cap, w), voltage_for_current(self.p, i_cap, w)
        return min(max(u, u_lo), u_hi)

    def _saturate(self, u: float) -> float:
        lim = self.p.limits
        u = min(max(u, self.u_total - lim.du_max_V), self.u_total + lim.du_max_V)
        return min(max(u, -lim.u_max_V), lim.u_max_V)

    def step(self, theta_meas_deg: float, ref_deg: float) -> StepResult:
        if not (self._valid(theta_meas_deg) and self._valid(ref_deg)):
            u = self._apply(self._plant_voltage(self.u_law))
            return StepResult(u, BAD_INPUT, self.xbar.copy(), False)
        r_f = self.prefilter.step(ref_deg)
        accepted = self.ukf.update(theta_meas_deg).accepted
        at_rest = self._rest(theta_meas_deg, self.prefilter.clamp(ref_deg))
        x = np.clip(self.ukf.x_si[:3], self.lo[:3], self.hi[:3])
        self.prefilter.far_side_snap(ref_deg, float(x[1]))
        r_f = self.prefilter.snap(ref_deg, float(x[0]))
        r = self.prefilter.clamp(ref_deg)
        hold = at_rest and r_f == r and abs(r - theta_meas_deg) <= self.p.design.tracking_error_deg
        if hold:
            self.authority.skip(theta_meas_deg)
        else:
            self.u_law = self.authority.learn(theta_meas_deg, self.u_law)
        self.xbar = np.array([x[0], x[1], x[2], self.u_law, r_f])
        governed = False
        if hold:
            du, status = 0.0, 0  # the quiet steady state
        else:
            du, status = self.law(self.xbar)
        if status < 0:
            du, status, governed = self._governed(x[1], r_f)
        if status >= 0:
            u_law = self.u_law + du
        else:
            status = OUTSIDE
            u_law = fallback_voltage(self.p, x[0], x[1], r_f, self.u_law)
        # the law's voltage stays within the limits by construction; the fallback's too
        self.u_law = min(max(u_law, -self.p.limits.u_max_V), self.p.limits.u_max_V)
        if self.ukf.has_load_terms and status != 0:  # X^I keeps the offset it was entered with
            self.u_load = self.ukf.load_offset_V()
        # the quiet steady state holds the applied voltage, the load offset included
        u = self._apply(self.u_total if hold else self._plant_voltage(self.u_law))
        return StepResult(u, status, self.xbar.copy(), accepted, governed, hold)

    def _rest(self, theta_meas_deg: float, r: float) -> bool:
        """The rest detector (step 3, module doc) with the clamped reference r: whether the
        plate rests; if so the estimate is anchored at the reading."""
        r32 = float(np.float32(r))
        if r32 != self.rest_ref:  # a new reference: count the readings from here
            self.rest.reset(theta_meas_deg)
            self.rest_ref = r32
        if not self.rest.rests(theta_meas_deg):
            return False
        self.ukf.anchor_at_rest(theta_meas_deg, 0.5 * self.p.sensor.quantum_deg)
        return True

    def _governed(self, theta: float, r_f: float) -> tuple[float, int, bool]:
        """(du, status, governed) of the law at the governed reference (OUTSIDE if none)."""
        r_gov = governed_reference(theta, r_f, self.governor_deg)
        if r_gov is None:
            return 0.0, OUTSIDE, False
        xg = self.xbar.copy()
        xg[4] = self.prefilter.clamp(r_gov)  # to the travel, as r
        if isinstance(self.law, ArtifactLaw):  # the step's work budget: what the first call left
            du, status = self.law(xg, budget=self.law.remaining())
        else:
            du, status = self.law(xg)
        return du, status, status >= 0

    def _apply(self, u: float) -> float:
        u = self._saturate(u)
        self.u_total = u
        self.ukf.predict(u / self.authority.gain)  # the model's voltage
        return u


class StepController:
    """A ControlStep as the closed loop's Controller (``model.closed_loop``): the voltage only."""

    def __init__(self, step: ControlStep) -> None:
        self.s = step

    def init(self, theta_meas_deg: float) -> None:
        self.s.init(theta_meas_deg)

    def step(self, theta_meas_deg: float, ref_deg: float) -> float:
        return self.s.step(theta_meas_deg, ref_deg).u_volt


class ArtifactLaw:
    """The law of an artifact as a ``Law``: the bit-exact model of the generated C law
    (``numeric`` "fixed" or "float") with the work budget ``work_budget`` (the parameter
    file's ``firmware.law_work_budget``, 0: none), or the float reference law with
    ``numeric=None`` (no budget). ``region`` and ``work`` are those of the last call (-1 / 0 if
    none), as ``etc_law_region()`` and ``etc_law_work()``."""

    def __init__(
        self, art: ControllerArtifact, numeric: str | None = "fixed", work_budget: int = 0
    ) -> None:
        self.budget = c_budget(work_budget)
        self._model: LawModel | None = None
        self._ref: ReferenceLaw | None = None
        if numeric is None:
            self._ref = ReferenceLaw(art)
        else:
            self._model = LawModel(build_tables(art, numeric), budget=self.budget)
        self.region = -1
        self.work = 0

    def __call__(self, xbar: Array, budget: int | None = None) -> tuple[float, int]:
        X = np.asarray(xbar, dtype=float)[None, :]
        if self._model is None:
            assert self._ref is not None
            r = self._ref(X)
        else:
            self._model.budget = self.budget if budget is None else int(budget)
            found = self._model.search(X)
            r, self.work = found.result, int(found.work[0])
        self.region = int(r.region[0])
        return float(r.du[0]), int(r.level[0])

    def remaining(self) -> int:
        """The step's budget less the last call's work (ETC_WORK_BUDGET - etc_law_work())."""
        return self.budget - self.work


def artifact_step(
    art: ControllerArtifact, numeric: str | None = "fixed", params: ThrottleParams | None = None
) -> ControlStep:
    """The Python etc_step of an artifact (its parameters unless ``params``), calling the
    bit-exact model of the generated C law by default."""
    p = stored_params(art.meta["params"]) if params is None else params
    box = art.meta["input_box_si"]
    return ControlStep(
        p,
        ArtifactLaw(art, numeric, p.firmware.law_work_budget),
        np.array(box["lo"]),
        np.array(box["hi"]),
        governor_deg=governor_step_deg(art),
    )
