"""Fixed-point (or float32) tables of the online law (paper Sec. IV-C, eq. 39) from an artifact.

The C law ``etc_law`` (templates ``etc_law.c.j2``) and its bit-exact Python model
(:mod:`etcgen.law.model`) both read these tables. Everything here is decided at emit time
from the artifact alone (no cache in git).

**Input quantisation.** etc_law receives xbar = [omega_rad_s, theta_deg, m_f_Nm, u_prev_V, r_deg]
(SI, float32). Component j is first checked against the artifact's input box (float32 bounds
rounded inward, so the C box lies inside the reference's; NaN fails every comparison), then
quantised as ``q_j = trunc(x_j * 2^e_j) - Z_j`` (int32): multiplying a float32 by a power of two
is exact, so the only error is the truncation, |x_j 2^e_j - (q_j + Z_j)| < 1 (and exactly 0 where
every float32 of the box is a multiple of 2^-e_j, e.g. theta, r >= 8 deg). e_j is the largest
exponent with |q_j| < 2^Q_BITS over the box; Z_j centres the range (theta and r share e and Z,
so q_r - q_theta is r - theta exactly). The internal scaling of the artifact (``art.scale``,
m_f x 1e4) is folded into the row coefficients at emit time instead of being applied to the
input in float32 (exact in the former, rounded in the latter).

**Rows.** Every row a du + g.x <= b of a region (internal units, row-normalised in R^6) and of
an X^I piece (a = 0) is stored once (identical rows of different regions are shared) in one of
three forms of beta(x) = c + h.x_SI:

* upper, a > DU_COEF_MIN: du <= beta with h = -g scale / a, c = b / a;
* lower, a < -DU_COEF_MIN: du >= beta, same h and c;
* state, |a| <= DU_COEF_MIN: 0 <= beta with h = -g scale, c = b - |a| du_max. The reference law
  keeps rows with ELIM_ZERO_COEF < |a| <= DU_COEF_MIN as du rows; here they become state rows
  tightened by |a| du_max, which implies the du row for every |du| <= du_max (the C law clamps
  its interval to the du box), so the fixed-point code never multiplies by a huge 1/a.

**Fixed-point evaluation** (numeric = "fixed"): per stored row the integers W_j (per-column width
16, 24 or 32 bits, chosen from the data), C (20, 24 or 32 bits; a 20-bit C shares one 32-bit word
with k, the kind and the du shift) and the exponents s, k <= K_MAX give the int64

    V = sum_j W_j q_j + C 2^k,    V / 2^s ~ beta_tightened(x),

with W_j = round(h_j 2^-e_j 2^s). A state row holds iff V >= 0; an upper (lower) row gives the
du bound floor(V / 2^sh) (ceil), sh = s - e_u <= SH_MAX, in the common du quantum 2^-e_u (e_u is
lowered, by at most DU_EXP_DROP_MAX bits, when a du row needs s < e_u; a du row's s is lowered to
e_u + SH_MAX where it would be larger). The accumulation never overflows: ``encode_fixed`` checks
sum_j |W_j| max|q_j| + |C| 2^k < 2^62 for every row.

**Tightening** (the proof of conservativeness, per row, in row-normalised internal units). The
C law evaluates a row only after the box test of a polytope that uses it, so q lies in the row's
range (``row_ranges``: centre m_j, half-width R_j per column, the union of those boxes). With
delta_j = W_j 2^-s - w_j (the coefficient rounding, known exactly; w_j = h_j 2^-e_j), whose value
delta.m at the centre moves into the constant, and F_j the truncation of q_j:

    |beta(x) - (V / 2^s - (C 2^k / 2^s - c_t))| <= E = sum_j |w_j| F_j + sum_j |delta_j| R_j + eps64

where c_t is the tightened constant and eps64 bounds the float64 arithmetic of this module. C is
rounded towards the safe side (floor for state and upper rows, ceil for lower rows) and so is the
final shift, so neither adds error. The constant is moved by tau / |a'| (a' = a for du rows, 1 for
state rows) with tau = |a'| E + STRICT_DELTA (+ |a| du_max for near-state rows): any (x, du)
the integer code accepts then satisfies the float row with slack >= STRICT_DELTA. The largest tau
must not exceed ``meta["margins"]["target_margin"]``, the margin by which the synthesis shrank
every target set; ``build_tables`` raises ``LawTablesError`` otherwise.

**Float32 evaluation** (numeric = "float"): beta = fl(c~ + h~_0 x_0 + ... + h~_4 x_4) in this
order (``-ffp-contract=off``: no fused multiply-add), with h~ = float32(h) per SI unit and
E = sum_j |h~_j - h_j| X_j + gamma_6 (|c~| + sum_j |h~_j| X_j) + 6 * 2^-149 + eps64 (X_j = max |x_j|
over the box; gamma_6 = 6u / (1 - 6u), u = 2^-24, Higham's bound for recursive summation).

**Why no tie rule between cells is needed.** The reference law (``ReferenceLaw.active_ok``)
skips a region whose dynamics i is not the one the DT model applies, i.e. where a cell of lower
index also holds (x, du) (closed cells share facets). A point the C law accepts satisfies every
row of its region H_i^z with slack >= STRICT_DELTA, so the 6-D ball of radius STRICT_DELTA around
it lies in H_i^z, a subset of the cell Dbar_i; its image (x, u = u_prev + du) has a 5-D ball of
the same radius inside the PWA cell of dynamics i. Cells of a partition have disjoint interiors,
so (x, u) is at least STRICT_DELTA away from every other cell: the DT model's cell tolerance
(1e-9, ``PWAModel.locate``) cannot make a lower cell hold unless that cell's Hoffman constant
exceeds STRICT_DELTA / 1e-9 = 1000. The C law therefore needs no active-dynamics test. By the
same argument the reference's midpoint of region k (which has slack >= STRICT_DELTA / 2 in the
cell, the slack being linear along du) passes ``active_ok``, so the C level is never below the
reference's.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen.geometry.tolerances import ELIM_ZERO_COEF
from etcgen.law.index import KIND_LOWER, KIND_STATE, KIND_UPPER, LawCosts, LawIndex, PolyRows
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.augmented import I_R, I_TH, NXB

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: |q_j| < 2^Q_BITS over the input box (int64 accumulation headroom, see ``encode_fixed``).
Q_BITS = 28
#: Slack (row-normalised internal units) by which every accepted point satisfies its float rows.
STRICT_DELTA = 1e-6
#: The near-state rows' extra tightening |a| du_max stays below this (row units).
NEAR_STATE_TIGHTENING = 5e-5
#: The du quantum 2^-e_u is the finest with |du| <= du_max below 2^FLOAT_EXACT_BITS quanta, so
#: the integer du converts to float32 exactly.
FLOAT_EXACT_BITS = 24
#: A du row may coarsen the du quantum by at most this many bits (2^-e_u stays ~1e-6 V).
DU_EXP_DROP_MAX = 4
#: Storage widths tried for the coefficient columns and the constant (bits).
COEF_WIDTHS = (16, 24, 32)
CONST_WIDTHS = (20, 24, 32)
#: With a 20-bit constant, C, k, the row kind and the du shift share one 32-bit word
#: (C 20 | k 5 | kind 2 | sh 5 bits): the shift must then stay below 2^PACKED_SH_BITS.
PACKED_C_WIDTH = 20
PACKED_SH_BITS = 5
#: The chosen widths keep the worst tightening below this fraction of the target margin ...
TIGHTENING_BUDGET_FRACTION = 0.9
#: ... and the narrowest such layout is taken whose level equals the float reference law's on
#: at least this share of sampled in-set states (AGREEMENT_SAMPLES_PER_REGION per region): the
#: integer regions are smaller than the float ones, so a state near a boundary may need one
#: level more.
LEVEL_AGREEMENT = 0.999
AGREEMENT_SAMPLES_PER_REGION = 5
AGREEMENT_SEED = 11
#: Per-row exponent used when a row has no state coefficient (a pure du bound).
S_NO_COEF = 40
#: The largest du shift sh = s - e_u: the C law compares a bound B (int32) with V as the
#: product B 2^sh of two int32 factors, so 2^sh must be an int32.
SH_MAX = 30
#: |V| bound of the int64 accumulation (leaves a factor 2 of headroom to INT64_MAX).
ACC_LIMIT = 2**62
#: C 2^k is computed as the 32 x 32 -> 64-bit product C * (int32)2^k: k <= 30.
K_MAX = 30
#: Relative accuracy of the float64 arithmetic of this module (a few ulps, generous).
EPS64 = 64 * 2.0**-53
#: float32 unit roundoff, Higham's gamma_6 and the subnormal absolute error of 6 operations.
U32 = 2.0**-24
GAMMA6 = 6 * U32 / (1 - 6 * U32)
TINY32 = 6 * 2.0**-149

NUMERIC = ("fixed", "float")


class LawTablesError(ValueError):
    """The artifact cannot be turned into conservative tables (names the field at fault)."""


# ---- input quantisation ------------------------------------------------------------------------


@dataclass(frozen=True)
class Quantizer:
    """Input box and int32 quantisation q_j = trunc(x_j 2^exp_j) - zero_j of the SI xbar."""

    lo: NDArray[np.float32]  # float32 box, rounded inward
    hi: NDArray[np.float32]
    exp: IntArray
    zero: IntArray
    qmax: IntArray  # max |q_j| over the box
    trunc: Array  # bound on the truncation |x 2^e - (q + Z)| (0 or 1)
    xmax: Array  # max |x_j| over the box (SI)
    scale: Array  # internal = SI * scale

    def quantize(self, X: NDArray[Any]) -> tuple[NDArray[np.bool_], NDArray[np.float32], IntArray]:
        """(good, float32 xbar, q) of SI states as the C code computes them (q = 0 if bad)."""
        X32 = np.atleast_2d(np.asarray(X)).astype(np.float32)
        with np.errstate(invalid="ignore"):
            good = np.all(np.isfinite(X32) & (X32 >= self.lo) & (X32 <= self.hi), axis=1)
        mul = np.ldexp(np.float32(1.0), self.exp.astype(np.int32)).astype(np.float32)
        X0 = np.where(good[:, None], X32, np.float32(0.0)).astype(np.float32)
        Q = (X0 * mul).astype(np.int64) - self.zero
        return good, X32, np.where(good[:, None], Q, 0)


def _f32_inward(x: float, up: bool) -> np.float32:
    """The float32 nearest to x on the inner side (>= x if ``up``, else <= x)."""
    v = np.float32(x)
    if up and float(v) < x:
        v = np.nextafter(v, np.float32(np.inf))
    if not up and float(v) > x:
        v = np.nextafter(v, np.float32(-np.inf))
    return np.float32(v)


def quantizer(art: ControllerArtifact) -> Quantizer:
    """The quantisation of the artifact's input box (``meta["input_box_si"]``)."""
    box = art.meta["input_box_si"]
    lo_d, hi_d = np.asarray(box["lo"], dtype=float), np.asarray(box["hi"], dtype=float)
    if lo_d.shape != (NXB,) or not np.all(lo_d < hi_d) or not np.all(np.isfinite(lo_d + hi_d)):
        raise LawTablesError(f"meta['input_box_si'] must be a finite box of {NXB} ranges")
    lo = np.array([_f32_inward(v, True) for v in lo_d], dtype=np.float32)
    hi = np.array([_f32_inward(v, False) for v in hi_d], dtype=np.float32)
    glo, ghi = lo.astype(float), hi.astype(float)
    for j in (I_TH, I_R):  # theta and r share e and Z: q_r - q_theta is r - theta
        glo[j], ghi[j] = min(glo[I_TH], glo[I_R]), max(ghi[I_TH], ghi[I_R])
    exp, zero = np.zeros(NXB, dtype=np.int64), np.zeros(NXB, dtype=np.int64)
    for j in range(NXB):
        exp[j], zero[j] = _exponent(float(glo[j]), float(ghi[j]))
    q_lo = np.trunc(np.ldexp(lo.astype(float), exp)).astype(np.int64) - zero
    q_hi = np.trunc(np.ldexp(hi.astype(float), exp)).astype(np.int64) - zero
    # every float32 with |x| >= 2^(23 - e) is a multiple of 2^-e: no truncation error
    least = np.where(glo > 0, glo, np.where(ghi < 0, -ghi, 0.0))
    trunc = np.where(least >= np.ldexp(1.0, 23 - exp), 0.0, 1.0)
    return Quantizer(
        lo=lo,
        hi=hi,
        exp=exp,
        zero=zero,
        qmax=np.maximum(np.abs(q_lo), np.abs(q_hi)),
        trunc=trunc,
        xmax=np.maximum(np.abs(glo), np.abs(ghi)),
        scale=art.scale,
    )


def _exponent(lo: float, hi: float) -> tuple[int, int]:
    """Largest e with |trunc(x 2^e) - Z| < 2^Q_BITS and |x 2^e| < 2^31 on [lo, hi], and the
    centre Z = round(mid 2^e) (0 for a symmetric box)."""
    mid = 0.5 * (lo + hi)
    half = max(hi - mid, mid - lo)
    e = math.floor(math.log2((2**Q_BITS - 2) / half))
    while True:
        z = round(math.ldexp(mid, e))
        ends = [math.trunc(math.ldexp(v, e)) for v in (lo, hi)]
        if max(abs(v - z) for v in ends) < 2**Q_BITS - 1 and max(map(abs, ends)) < 2**31 - 1:
            return e, z
        e -= 1


# ---- the rows in float64 ----------------------------------------------------------------------


@dataclass(frozen=True)
class RowForms:
    """The stored rows as beta(x_SI) = c + h.x_SI (du <=, du >= or 0 <= beta by ``kind``)."""

    kind: IntArray  # KIND_UPPER, KIND_LOWER, KIND_STATE
    h: Array  # (n, 5) per SI unit
    c: Array  # (n,)
    weight: Array  # |a'|: row units per beta unit (|a| for du rows, 1 for state rows)
    extra: Array  # near-state tightening |a| du_max (row units), else 0

    def take(self, perm: IntArray) -> RowForms:
        """The forms of rows ``perm`` (in that order)."""
        return RowForms(
            self.kind[perm], self.h[perm], self.c[perm], self.weight[perm], self.extra[perm]
        )

    @property
    def safe_dir(self) -> IntArray:
        """-1 where beta must be lowered to be conservative (state, upper), +1 (lower)."""
        return np.where(self.kind == KIND_LOWER, 1, -1).astype(np.int64)


def du_coef_min(du_max: float) -> float:
    """|a| at or below which a row is stored as a (tightened) state row."""
    return max(ELIM_ZERO_COEF, NEAR_STATE_TIGHTENING / du_max)


def row_forms(rows: Array, scale: Array, du_max: float) -> RowForms:
    """Forms of rows [g (5), a, b] (internal units, row-normalised)."""
    g, a, b = rows[:, :NXB], rows[:, NXB], rows[:, NXB + 1]
    amin = du_coef_min(du_max)
    kind = np.where(a > amin, KIND_UPPER, np.where(a < -amin, KIND_LOWER, KIND_STATE))
    weight = np.where(kind == KIND_STATE, 1.0, np.abs(a))
    sdiv = np.where(kind == KIND_STATE, 1.0, a)
    extra = np.where(kind == KIND_STATE, np.abs(a) * du_max, 0.0)
    h = -(g * scale[None, :]) / sdiv[:, None]
    c = b / sdiv - extra
    return RowForms(kind.astype(np.int64), h, c, weight, extra)


# ---- fixed-point encoding ---------------------------------------------------------------------


@dataclass(frozen=True)
class FixedRows:
    """Integer rows: V = sum_j W[:, j] q_j + C 2^k; du bound = V >> sh (floor / ceil)."""

    widths: tuple[int, ...]  # per coefficient column (bits)
    c_width: int
    W: IntArray  # (n, 5)
    C: IntArray
    k: IntArray
    sh: IntArray  # s - e_u for du rows, 0 for state rows
    s: IntArray
    tightening: Array  # tau per row (row units)
    du_exp: int  # e_u: the du quantum 2^-e_u of these rows' bounds


@dataclass(frozen=True)
class RowRanges:
    """Per row, the centre and half-width (q units, per column) of the q at which the C law can
    evaluate it: the union of the boxes of the polytopes that use the row, since a polytope's
    rows are tested only after its box test passed (``etc_best``, ``etc_in_xi``)."""

    centre: Array  # (n, 5)
    half: Array  # (n, 5)

    @classmethod
    def whole(cls, quant: Quantizer, n: int) -> RowRanges:
        qmax = quant.qmax.astype(float)
        return cls(np.zeros((n, qmax.size)), np.broadcast_to(qmax, (n, qmax.size)).copy())


def _limit(bits: int) -> int:
    return 2 ** (bits - 1) - 1


def _row_exponents(w: Array, widths: tuple[int, ...]) -> IntArray:
    """Largest s with |round(w_j 2^s)| within every column's width (S_NO_COEF if w = 0)."""
    lim = np.array([_limit(b) for b in widths], dtype=float)
    aw = np.abs(w)
    with np.errstate(divide="ignore"):
        sj = np.where(aw > 0, np.floor(np.log2(lim[None, :] / np.where(aw > 0, aw, 1.0))), np.inf)
    s = np.min(sj, axis=1)
    return np.where(np.isfinite(s), np.minimum(s, 62), S_NO_COEF).astype(np.int64)


def encode_fixed(
    forms: RowForms,
    quant: Quantizer,
    du_exp: int,
    widths: tuple[int, ...],
    c_width: int,
    q_range: RowRanges | None = None,
) -> FixedRows | None:
    """Integer rows at the given storage widths, or None if a du row cannot be represented
    (its exponent would fall more than DU_EXP_DROP_MAX below ``du_exp``). A du row whose
    exponent s is below ``du_exp`` coarsens the common du quantum to 2^-min(s) instead. The
    tightening proof is in the module doc. ``q_range``: where each row can be evaluated (default:
    the whole input box)."""
    w = forms.h * np.ldexp(1.0, -quant.exp)[None, :]  # per LSB of q
    c0 = forms.c + w @ quant.zero.astype(float)  # constant of the centred q
    s = _row_exponents(w, widths)
    du = forms.kind != KIND_STATE
    rng = q_range if q_range is not None else RowRanges.whole(quant, w.shape[0])
    for _ in range(64):
        enc = _encode_at(forms, quant, w, c0, s, c_width, rng)
        over = (_acc_bound(enc[0], enc[1], enc[2], quant.qmax) >= ACC_LIMIT) | (enc[2] > K_MAX)
        if not over.any():
            break
        s = np.where(over, s - 1, s)
    else:  # pragma: no cover - the bound and k shrink by 2 per step
        raise LawTablesError("int64 accumulation bound or k <= K_MAX not reached")
    e_u = min(du_exp, int(s[du].min())) if du.any() else du_exp
    if e_u < du_exp - DU_EXP_DROP_MAX:
        return None
    fine = du & (s > e_u + SH_MAX)
    if fine.any():  # coarser rows: W and C 2^k shrink, so the bounds above still hold
        s = np.where(fine, e_u + SH_MAX, s)
        enc = _encode_at(forms, quant, w, c0, s, c_width, rng)
        over = (_acc_bound(enc[0], enc[1], enc[2], quant.qmax) >= ACC_LIMIT) | (enc[2] > K_MAX)
        if over.any():  # pragma: no cover - lowering s halves every magnitude
            raise LawTablesError("int64 accumulation bound or k <= K_MAX lost by the shift cap")
    W, C, k, tau = enc
    sh = np.where(du, s - e_u, 0)
    return FixedRows(widths, c_width, W, C, k, sh.astype(np.int64), s, tau, e_u)


def _encode_at(
    forms: RowForms,
    quant: Quantizer,
    w: Array,
    c0: Array,
    s: IntArray,
    c_width: int,
    rng: RowRanges,
) -> tuple[IntArray, IntArray, IntArray, Array]:
    """(W, C, k, tau) for the row exponents s. The coefficient rounding delta = W 2^-s - w is
    known exactly, so its value at the centre of the row's q range moves into the constant and
    only delta (q - centre) over the range's half-width is a tightening."""
    p = np.ldexp(1.0, s)[:, None]
    W = np.rint(w * p)
    delta = W / p - w
    qmax = quant.qmax.astype(float)
    mag = np.abs(c0) + np.abs(w) @ np.abs(quant.zero.astype(float)) + np.abs(w) @ qmax
    mag = mag + np.abs(delta) @ qmax
    E = np.abs(w) @ quant.trunc + np.sum(np.abs(delta) * rng.half, axis=1) + EPS64 * mag
    tau = forms.weight * E + STRICT_DELTA + forms.extra
    c0 = c0 - np.sum(delta * rng.centre, axis=1)
    t = c0 + forms.safe_dir * (tau / forms.weight)
    t = t + forms.safe_dir * EPS64 * np.abs(t)  # the float64 rounding of t, to the safe side
    C, k = _constant(t, s, forms.safe_dir, c_width)
    # the constant's rounding (to the safe side) shrinks the row further: count it, so that the
    # tightening is the whole distance between the float and the integer row
    tau = tau + forms.weight * np.abs(np.ldexp(C.astype(float), k - s) - t)
    return W.astype(np.int64), C, k, tau


def _constant(t: Array, s: IntArray, safe_dir: IntArray, c_width: int) -> tuple[IntArray, IntArray]:
    """C, k with C 2^k ~ t 2^s rounded to the safe side and |C| within ``c_width`` bits."""
    lim = _limit(c_width)
    at = np.abs(t) * np.ldexp(1.0, s)
    with np.errstate(divide="ignore"):
        k = np.where(at > 0, np.ceil(np.log2(np.maximum(at, 1e-300) / (lim - 1))), 0)
    k = np.maximum(k, 0).astype(np.int64)
    for _ in range(4):
        x = t * np.ldexp(1.0, s - k)
        C = np.where(safe_dir < 0, np.floor(x), np.ceil(x))
        big = np.abs(C) > lim
        if not big.any():
            return C.astype(np.int64), k
        k = k + big
    raise LawTablesError("constant does not fit its width")  # pragma: no cover


def _acc_bound(W: IntArray, C: IntArray, k: IntArray, qmax: IntArray) -> NDArray[np.float64]:
    """Upper bound of |V| = |sum W q + C 2^k| per row (float64, rounded up by 1e-12)."""
    b = np.abs(W).astype(float) @ qmax.astype(float) + np.abs(C) * np.ldexp(1.0, k)
    return b * (1 + 1e-12)


def row_header_bytes(c_width: int) -> int:
    """Bytes per row besides the coefficients: C, k and kind | sh (packed for 20-bit C)."""
    return 4 if c_width == PACKED_C_WIDTH else c_width // 8 + 2


def fixed_candidates(
    forms: RowForms,
    quant: Quantizer,
    du_exp: int,
    budget: float,
    q_range: RowRanges | None = None,
) -> Iterator[FixedRows]:
    """The storage layouts whose worst tightening stays within ``budget``, narrowest first
    (bytes per row; ties: the smaller worst, then the smaller median tightening), encoded
    lazily one size at a time. All-32-bit storage closes the sequence as the fallback."""
    combos = [(w, cw) for w in itertools.product(COEF_WIDTHS, repeat=NXB) for cw in CONST_WIDTHS]
    by_size: dict[int, list[tuple[tuple[int, ...], int]]] = {}
    for w, cw in combos:
        by_size.setdefault(sum(w) // 8 + row_header_bytes(cw), []).append((w, cw))
    for size in sorted(by_size):
        group: list[tuple[float, float, int, FixedRows]] = []
        for w, cw in by_size[size]:
            enc = encode_fixed(forms, quant, du_exp, w, cw, q_range)
            if enc is None or (cw == PACKED_C_WIDTH and enc.sh.max(initial=0) >> PACKED_SH_BITS):
                continue
            t = enc.tightening
            worst = float(t.max()) if t.size else 0.0
            if worst <= budget:
                group.append((worst, float(np.median(t)) if t.size else 0.0, len(group), enc))
        yield from (g[3] for g in sorted(group, key=lambda g: g[:3]))
    wide = encode_fixed(forms, quant, du_exp, (32,) * NXB, 32, q_range)
    if wide is None:
        raise LawTablesError("a du row cannot be represented in 32-bit fixed point")
    yield wide


# ---- float32 encoding -------------------------------------------------------------------------


@dataclass(frozen=True)
class FloatRows:
    """float32 rows: beta = fl(c + h_0 x_0 + ... + h_4 x_4)."""

    h: NDArray[np.float32]  # (n, 5)
    c: NDArray[np.float32]
    tightening: Array


def encode_float(forms: RowForms, quant: Quantizer) -> FloatRows:
    """float32 rows tightened by the float32 rounding bound of the module doc."""
    h32 = forms.h.astype(np.float32)
    X = quant.xmax
    dh = np.abs(h32.astype(float) - forms.h) @ X
    hx = np.abs(h32.astype(float)) @ X
    mag_c = np.abs(forms.c)
    for _ in range(8):
        E = dh + GAMMA6 * (mag_c + hx) + TINY32 + EPS64 * (np.abs(forms.c) + np.abs(forms.h) @ X)
        tau = forms.weight * E + STRICT_DELTA + forms.extra
        t = forms.c + forms.safe_dir * (tau / forms.weight)
        c32 = _f32_directed(t, forms.safe_dir)
        new = np.abs(c32.astype(float))
        if np.all(new <= mag_c):
            return FloatRows(h32, c32, tau)
        mag_c = np.maximum(mag_c, new)
    raise LawTablesError("float32 tightening did not converge")  # pragma: no cover


def _f32_directed(t: Array, safe_dir: IntArray) -> NDArray[np.float32]:
    """float32 of t rounded down (safe_dir < 0) or up (safe_dir > 0)."""
    v = t.astype(np.float32)
    down = (safe_dir < 0) & (v.astype(float) > t)
    up = (safe_dir > 0) & (v.astype(float) < t)
    v = np.where(down, np.nextafter(v, np.float32(-np.inf)), v)
    v = np.where(up, np.nextafter(v, np.float32(np.inf)), v)
    return v.astype(np.float32)


# ---- the tables --------------------------------------------------------------------------------


@dataclass(frozen=True)
class RowStore:
    """The distinct rows and, per region / X^I piece, its row references (regions first, then
    X^I pieces, in one array)."""

    rows: Array  # (n, 7): g (5), a, b
    refs: IntArray  # hyperplane index per stored row reference
    reg_first: IntArray  # (R + 1,) into refs
    xi_first: IntArray  # (P + 1,) into refs (after the regions')
    #: (R + P + 1,) or empty: after ``own_blocks``, polytope k's own rows (those it is the first
    #: to use) are the hyperplanes own_first[k] .. own_first[k+1]-1; its references keep the
    #: early-exit order, own and shared rows interleaved (``own_mask``).
    own_first: IntArray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def polytope_refs(self, xi: bool, k: int) -> IntArray:
        first = self.xi_first if xi else self.reg_first
        return self.refs[first[k] : first[k + 1]]

    @property
    def bounds(self) -> IntArray:
        """(R + P + 1,): polytope k's references are refs[bounds[k] : bounds[k+1]]."""
        return np.concatenate([self.reg_first, self.xi_first[1:]])

    @property
    def own_mask(self) -> NDArray[np.bool_]:
        """Per reference: an own row of its polytope (numbered from own_first[k] on; a shared
        row was first used by an earlier polytope, so its number is below own_first[k])."""
        if self.own_first.size == 0:
            return np.zeros(self.refs.size, dtype=bool)
        poly = np.repeat(np.arange(self.bounds.size - 1), np.diff(self.bounds))
        return self.refs >= self.own_first[poly]

    @property
    def shared_refs(self) -> IntArray:
        """The references that are not own rows (all of them before ``own_blocks``)."""
        return self.refs[~self.own_mask]

    @property
    def shared_first(self) -> IntArray:
        """(R + P + 1,) into ``shared_refs``."""
        return self.bounds - self.own_first


def own_blocks(store: RowStore) -> tuple[RowStore, IntArray]:
    """Renumber the hyperplanes so that the rows each polytope is the first to use (its own
    rows) get consecutive numbers, in the polytope's early-exit order; the references keep
    that order, so the C law stores only the shared references and one bit per reference
    (own or shared). Returns the store and perm (new hyperplane j is old row perm[j])."""
    b = store.bounds
    seen = np.zeros(store.rows.shape[0], dtype=bool)
    new_id = np.full(store.rows.shape[0], -1, dtype=np.int64)
    own_first, nxt = [0], 0
    for k in range(b.size - 1):
        hp = store.refs[b[k] : b[k + 1]]
        own = ~seen[hp]
        seen[hp[own]] = True
        new_id[hp[own]] = np.arange(nxt, nxt + int(own.sum()))
        nxt += int(own.sum())
        own_first.append(nxt)
    assert nxt == store.rows.shape[0], "every stored row belongs to some polytope"
    perm = np.argsort(new_id, kind="stable")
    out = dataclasses.replace(
        store,
        rows=store.rows[perm],
        refs=new_id[store.refs],
        own_first=np.array(own_first, dtype=np.int64),
    )
    return out, perm


def row_store(art: ControllerArtifact) -> RowStore:
    """Distinct rows in order of first use (X^I pieces' rows get a = 0); references in the
    artifact's row order."""
    a = art.arrays
    reg = np.column_stack([a["region_A"], a["region_b"]])
    xi = np.column_stack([a["xi_A"], np.zeros(a["xi_A"].shape[0]), a["xi_b"]])
    allrows = np.vstack([reg, xi]).astype(float)
    _, first, inv = np.unique(allrows, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    ids = rank[inv.ravel()].astype(np.int64)
    return RowStore(
        rows=allrows[first[order]],
        refs=ids,
        reg_first=a["region_ptr"].astype(np.int64),
        xi_first=a["xi_ptr"].astype(np.int64) + reg.shape[0],
    )


def ordered_store(
    store: RowStore, forms: RowForms, boxes: tuple[Array, Array], scale: Array, du_max: float
) -> RowStore:
    """The store with each polytope's rows in early-exit order (``law_order``)."""
    from etcgen.law.order import polytope_order

    parts = []
    for xi, box in ((False, boxes[0]), (True, boxes[1])):
        for k in range(box.shape[0]):
            hp = store.polytope_refs(xi, k)
            seed = k + (1 << 20) * xi
            order = polytope_order(hp, forms.kind, forms.h, forms.c, box[k], scale, du_max, seed)
            parts.append(order)
    refs = np.concatenate(parts) if parts else store.refs
    assert refs.size == store.refs.size
    return dataclasses.replace(store, refs=refs.astype(np.int64))


@dataclass(frozen=True)
class LawTables:
    """Everything etc_law needs."""

    numeric: str
    quant: Quantizer
    store: RowStore
    forms: RowForms
    fixed: FixedRows | None
    floats: FloatRows | None
    du_exp: int
    du_max: float
    du_max_q: int
    du_max_f: np.float32
    zero_num: int
    zero_den: int
    zero_frac_f: np.float32
    bonus_q: int
    bonus_f: np.float32
    levels: int  # cost levels N (level sets 0..N)
    regions: int
    target_margin: float
    index: LawIndex
    q_range: RowRanges  # where each row's fixed-point bound holds (its polytopes' boxes)

    @property
    def tightening(self) -> Array:
        rows = self.fixed if self.fixed is not None else self.floats
        assert rows is not None
        return rows.tightening

    @property
    def worst_tightening(self) -> float:
        t = self.tightening
        return float(t.max()) if t.size else 0.0


def _zero_fraction(x: float) -> tuple[int, int]:
    f = Fraction(x)
    if f.denominator > 2**16 or not 0 <= f < Fraction(1, 2):
        raise LawTablesError(
            f"meta['law']['zero_margin_fraction'] = {x} must be a binary fraction in [0, 0.5) "
            "with a denominator <= 2^16, so that the integer rule equals the reference's"
        )
    return f.numerator, f.denominator


def du_exponent(du_max: float) -> int:
    """e_u: the finest du quantum 2^-e_u with du_max 2^e_u <= 2^FLOAT_EXACT_BITS."""
    return math.floor(math.log2(2**FLOAT_EXACT_BITS / du_max))


def row_ranges(store: RowStore, index: LawIndex, quant: Quantizer) -> RowRanges:
    """The q range of every hyperplane: the union over the polytopes that use it of the q
    their (outward-rounded) box codes admit, clipped to the input box."""
    from etcgen.law.index import BOX_OFFSET, BOX_SHIFT

    boxes = np.concatenate([index.region_box, index.xi_box]).astype(np.int64)
    boxes = boxes[:, np.argsort(index.box_perm), :][:, :NXB, :]  # p order; q = p[:NXB]
    qmax = quant.qmax.astype(np.int64)
    lo = np.maximum((boxes[:, :, 0] << BOX_SHIFT) - BOX_OFFSET, -qmax)
    hi = np.minimum(((boxes[:, :, 1] + 1) << BOX_SHIFT) - 1 - BOX_OFFSET, qmax)
    poly = np.repeat(np.arange(boxes.shape[0]), np.diff(store.bounds))
    n = store.rows.shape[0]
    rlo, rhi = np.tile(qmax, (n, 1)), np.tile(-qmax, (n, 1))
    np.minimum.at(rlo, store.refs, lo[poly])
    np.maximum.at(rhi, store.refs, hi[poly])
    rlo, rhi = rlo.astype(float), rhi.astype(float)
    return RowRanges(centre=np.floor((rlo + rhi) / 2), half=np.maximum(rhi - rlo, 0) / 2 + 1)


def _check_margin(art: ControllerArtifact, numeric: str, tau: Array) -> None:
    margin = float(art.meta["margins"]["target_margin"])
    worst = float(tau.max()) if tau.size else 0.0
    if worst > margin:
        raise LawTablesError(
            f"the worst {numeric} tightening {worst:.3g} exceeds meta['margins']"
            f"['target_margin'] = {margin:.3g} (the synthesis margin design.target_margin): the "
            "successor of an accepted state could leave the next level's set; raise "
            "design.target_margin"
        )


def level_agreement(t: LawTables, X: Array, ref_level: IntArray) -> float:
    """Share of the states (all in the covered set) where the integer law's level equals the
    reference's."""
    from etcgen.law.model import LawModel

    return float(np.mean(LawModel(t)(X).level == ref_level)) if X.shape[0] else 1.0


def _agreement_states(art: ControllerArtifact) -> tuple[Array, IntArray]:
    """Uniform in-set states (as float32 values) and their reference levels."""
    from etcgen.law.vectors import uniform_states
    from etcgen.synthesis.law import ReferenceLaw

    rng = np.random.default_rng(AGREEMENT_SEED)
    U = uniform_states(art, AGREEMENT_SAMPLES_PER_REGION, rng)
    X = np.vstack(list(U.values())).astype(np.float32).astype(np.float64)
    ref = ReferenceLaw(art)(X)
    ok = ref.level >= 0
    return X[ok], ref.level[ok].astype(np.int64)


def _index(
    art: ControllerArtifact, quant: Quantizer, store: RowStore, forms: RowForms, du_max: float
) -> tuple[RowStore, LawIndex]:
    """Boxes (LPs), the early-exit row order and the trees."""
    from etcgen.law.index import build_index, projection_boxes

    polys = ([art.region(k) for k in range(art.n_regions)], art.xi_pieces())
    boxes = (projection_boxes(polys[0]), projection_boxes(polys[1]))
    store = ordered_store(store, forms, boxes, quant.scale, du_max)
    index = build_index(  # per-set trees: the search while the encoding is chosen
        quant,
        boxes[0],
        boxes[1],
        np.diff(store.reg_first),
        np.diff(store.xi_first),
        art.arrays["region_level"],
    )
    return store, index


#: Tables already built in this process, by (artifact digest, numeric): LawTables is immutable
#: and the choice of the fixed-point layout samples the law (seconds on the default artifact).
_BUILT: dict[tuple[str, str], LawTables] = {}
_BUILT_MAX = 8


def build_tables(art: ControllerArtifact, numeric: str = "fixed") -> LawTables:
    """The law's tables for ``numeric`` "fixed" (int32 / int64) or "float" (float32)."""
    if numeric not in NUMERIC:
        raise LawTablesError(f"numeric must be one of {', '.join(NUMERIC)}; got {numeric!r}")
    key = (art.digest(), numeric)
    if key not in _BUILT:
        if len(_BUILT) >= _BUILT_MAX:
            _BUILT.pop(next(iter(_BUILT)))
        _BUILT[key] = _build_tables(art, numeric)
    return _BUILT[key]


def _build_tables(art: ControllerArtifact, numeric: str) -> LawTables:
    m = art.meta
    du_max = float(m["params"]["limits"]["du_max_V"])
    law = m["law"]
    num, den = _zero_fraction(float(law["zero_margin_fraction"]))
    bonus = float(law["zero_bonus"])
    if not bonus > 2 * du_max:
        raise LawTablesError(f"meta['law']['zero_bonus'] = {bonus} must exceed 2 du_max")
    quant = quantizer(art)
    store = row_store(art)
    forms = row_forms(store.rows, quant.scale, du_max)
    store, index = _index(art, quant, store, forms, du_max)
    store, perm = own_blocks(store)
    forms = forms.take(perm)
    q_range = row_ranges(store, index, quant)
    e_u0 = du_exponent(du_max)
    floats: FloatRows | None = None

    def tables(fixed: FixedRows | None) -> LawTables:
        e_u = fixed.du_exp if fixed is not None else e_u0
        return LawTables(
            numeric=numeric,
            quant=quant,
            store=store,
            forms=forms,
            fixed=fixed,
            floats=floats,
            du_exp=e_u,
            du_max=du_max,
            du_max_q=math.floor(math.ldexp(du_max, e_u)),
            du_max_f=_f32_inward(du_max, False),
            zero_num=num,
            zero_den=den,
            zero_frac_f=np.float32(law["zero_margin_fraction"]),
            bonus_q=round(math.ldexp(bonus, e_u)),
            bonus_f=np.float32(bonus),
            levels=int(art.arrays["region_level"].max(initial=0)),
            regions=art.n_regions,
            target_margin=float(m["margins"]["target_margin"]),
            index=index,
            q_range=q_range,
        )

    if numeric != "fixed":
        floats = encode_float(forms, quant)
        _check_margin(art, numeric, floats.tightening)
        t0 = tables(None)
        return dataclasses.replace(t0, index=point_location(t0, art))
    budget = TIGHTENING_BUDGET_FRACTION * float(m["margins"]["target_margin"])
    X, ref_level = _agreement_states(art)
    t = None
    for enc in fixed_candidates(forms, quant, e_u0, budget, q_range):  # narrowest first
        t = tables(enc)
        if level_agreement(t, X, ref_level) >= LEVEL_AGREEMENT:
            break
    assert t is not None and t.fixed is not None  # the all-32-bit layout closes the sequence
    _check_margin(art, numeric, t.fixed.tightening)
    return dataclasses.replace(t, index=point_location(t, art))


def poly_rows(t: LawTables) -> PolyRows:
    """The polytopes of fixed-point tables in the C numbering, for the point-location tree."""
    from etcgen.law.index import BOX_OFFSET, BOX_SHIFT

    f, ix = t.fixed, t.index
    box = np.concatenate([ix.region_box, ix.xi_box]).astype(np.int64)
    pbox = box[:, np.argsort(ix.box_perm), :]
    qmax = t.quant.qmax.astype(np.int64)
    lo = np.maximum((pbox[:, :NXB, 0] << BOX_SHIFT) - BOX_OFFSET, -qmax)
    hi = np.minimum(((pbox[:, :NXB, 1] + 1) << BOX_SHIFT) - 1 - BOX_OFFSET, qmax)
    refs = [t.store.polytope_refs(False, k) for k in range(t.regions)]
    refs += [t.store.polytope_refs(True, k) for k in range(ix.xi_box.shape[0])]
    hp = np.concatenate(refs).astype(np.int64)
    seg = np.r_[0, np.cumsum([r.size for r in refs])].astype(np.int64)
    assert ix.ranges is not None
    if f is None:  # float rows: no certified exits or covers (every row counted)
        z = np.zeros(hp.size, dtype=np.int64)
        return PolyRows(
            ix.ranges,
            box,
            np.stack([lo, hi], axis=2),
            seg,
            np.zeros((hp.size, NXB), np.int64),
            z,
            t.forms.kind[hp].astype(np.int64),
            z,
            int(t.du_max_q),
            qmax,
            ix.box_perm,
            certified=False,
        )
    return PolyRows(
        R=ix.ranges,
        box=box,
        qbox=np.stack([lo, hi], axis=2),
        seg=seg,
        W=f.W[hp].astype(np.int64),
        C2k=f.C[hp].astype(np.int64) << f.k[hp].astype(np.int64),
        kind=t.forms.kind[hp].astype(np.int64),
        sh=f.sh[hp].astype(np.int64),
        du_max_q=int(t.du_max_q),
        qmax=qmax,
        perm=ix.box_perm,
    )


def point_location(
    t: LawTables, art: ControllerArtifact, costs: LawCosts | None = None
) -> LawIndex:
    """The index of the tables with the shared point-location tree (``index.shared_tree``),
    its lists pruned to the polytopes that meet their cell (LPs on the artifact's polytopes).
    The index is held to the synthesis' flash allowance (``footprint.INDEX_BYTES`` per
    polytope): the tree grows while its tables fit it, and one whose pruned tables exceed it
    anyway is grown again with fewer leaves."""
    from etcgen.law.index import DEFAULT_COSTS, MAX_LEAVES, index_bytes, pruned_shared, shared_tree
    from etcgen.synthesis.footprint import INDEX_BYTES

    c = DEFAULT_COSTS if costs is None else costs
    pr = poly_rows(t)
    R, P = t.regions, t.index.xi_box.shape[0]
    items = [np.arange(R, R + P, dtype=np.int64)] + [g.items for g in t.index.sets[1:]]
    names = [g.name for g in t.index.sets]
    polys = ([art.region(k) for k in range(art.n_regions)], art.xi_pieces())
    allowance, leaves = INDEX_BYTES * (R + P), MAX_LEAVES
    while True:
        sets, bound = shared_tree(pr, items, names, c, R, max_leaves=leaves, max_bytes=allowance)
        grown = dataclasses.replace(t.index, sets=sets, leaf_bound=bound)
        index = pruned_shared(grown, pr, polys, t.quant, c)
        size, n = index_bytes(index), index.sets[0].n_leaves
        if size <= allowance or n <= 1:
            return index
        leaves = max(1, min(n - 1, int(n * allowance / size)))
