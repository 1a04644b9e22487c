"""The tightening of the law's tables: every (x, du) the integer / float32 rows accept satisfies
the artifact's float rows with slack >= STRICT_DELTA, within the synthesis target margin."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from etcgen.law.tables import (
    ACC_LIMIT,
    K_MAX,
    KIND_LOWER,
    KIND_STATE,
    KIND_UPPER,
    SH_MAX,
    STRICT_DELTA,
    LawTablesError,
    Quantizer,
    build_tables,
    du_exponent,
    encode_fixed,
    row_forms,
)
from etcgen.synthesis.artifact import ControllerArtifact

from .conftest import Emitted


def _near_rows(
    law: Emitted, n_rows: int, per_row: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(hyperplane ids, SI states) with states in the input box within 1e-3 of each row's
    hyperplane (state part), so that the rounding decides."""
    t = law.tables
    q = t.quant
    rows = t.store.rows
    hs = rng.choice(rows.shape[0], size=min(n_rows, rows.shape[0]), replace=False)
    lo, hi = q.lo.astype(float), q.hi.astype(float)
    ids, X = [], []
    for h in hs:
        g, a, b = rows[h, :5], rows[h, 5], rows[h, 6]
        r_lo, r_hi = lo, hi
        if t.fixed is not None:  # where the C law evaluates the row (its polytopes' boxes)
            c, half = t.q_range.centre[h], t.q_range.half[h]
            r_lo = np.maximum(np.ldexp(c - half + q.zero, -q.exp), lo)
            r_hi = np.minimum(np.ldexp(c + half + q.zero, -q.exp), hi)
        x = rng.uniform(r_lo, r_hi, size=(per_row, 5)) * q.scale  # internal
        du = rng.uniform(-t.du_max, t.du_max, size=per_row) if t.forms.kind[h] else 0.0
        gn = g @ g
        if gn > 1e-12:  # onto the hyperplane, then +- up to 1e-3
            off = (b - a * du - x @ g) / gn + rng.uniform(-1e-3, 1e-3, per_row) / np.sqrt(gn)
            x = x + off[:, None] * g[None, :]
        x = np.clip(x / q.scale, lo, hi)
        ids.append(np.full(per_row, h))
        X.append(x)
    return np.concatenate(ids), np.vstack(X)


@pytest.fixture(scope="module", params=["fixed", "float"])
def law(request: pytest.FixtureRequest) -> Emitted:
    return request.getfixturevalue(f"{request.param}_law")


def test_accepted_points_satisfy_the_float_rows_strictly(law: Emitted) -> None:
    t = law.tables
    ids, X = _near_rows(law, 400, 50, np.random.default_rng(7))  # 50 states per row
    _, X32, Q = t.quant.quantize(X)
    # the bound holds where the C law evaluates a row: inside the boxes of its polytopes
    rng = t.q_range
    inside = np.all(np.abs(Q - rng.centre[ids]) <= rng.half[ids], axis=1)
    inside = inside | (t.fixed is None)  # the float rows are bounded over the whole input box
    vals = np.concatenate(
        [
            law.model._values(ids[i : i + 1], Q[i : i + 50], X32[i : i + 50])[:, 0]
            for i in range(0, ids.size, 50)
        ]
    )
    kind = t.forms.kind[ids]
    if t.fixed is not None:
        sh = t.fixed.sh[ids]
        bound = np.where(kind == KIND_LOWER, -((-vals) >> sh), vals >> sh).astype(float)
        bound = bound * 2.0**-t.du_exp
        accepted_state = vals >= 0
    else:
        bound = vals.astype(float)
        accepted_state = vals >= 0
    rows = t.store.rows[ids]
    xi = X32.astype(float) * t.quant.scale  # internal value of what the law received
    gx = np.einsum("ij,ij->i", rows[:, :5], xi)
    a, b = rows[:, 5], rows[:, 6]
    st = kind == KIND_STATE
    # state rows (and near-state rows, for any |du| <= du_max): slack >= delta where accepted
    slack_state = b - gx - np.abs(a) * t.du_max
    assert np.all(slack_state[st & accepted_state & inside] >= STRICT_DELTA * (1 - 1e-6))
    assert (st & accepted_state & inside).sum() > 100 and (st & ~accepted_state).sum() > 100
    # du rows: the computed bound itself satisfies the row with slack >= delta
    du_rows = kind != KIND_STATE
    slack_du = b - gx - a * bound
    assert np.all(slack_du[du_rows & inside] >= STRICT_DELTA * (1 - 1e-6))
    assert (du_rows & inside).sum() > 1000
    assert np.all(np.isin(kind[du_rows], [KIND_UPPER, KIND_LOWER]))
    # and the bound is not vacuous: within 2 tau / |a| (+ one du quantum) of the exact one
    m = du_rows & inside
    tau, ad = t.tightening[ids][m], np.abs(a[m])
    quantum = 0.0  # the resolution of the stored constant and of the du quantum (fixed)
    if t.fixed is not None:
        quantum = 2.0 ** (t.fixed.k - t.fixed.s)[ids][m] + 2.0**-t.du_exp
    assert np.all(slack_du[m] / ad <= 2 * tau / ad + quantum + 1e-9)


def test_worst_tightening_within_the_target_margin(
    law: Emitted, small_artifact: ControllerArtifact
) -> None:
    margin = small_artifact.meta["margins"]["target_margin"]
    assert STRICT_DELTA < law.tables.worst_tightening <= margin
    assert np.all(law.tables.tightening >= STRICT_DELTA)


def test_errors_name_the_field(small_artifact: ControllerArtifact) -> None:
    def variant(section: str, key: str, value: float) -> ControllerArtifact:
        meta = {**small_artifact.meta, section: {**small_artifact.meta[section], key: value}}
        return dataclasses.replace(small_artifact, meta=meta)

    with pytest.raises(LawTablesError, match=r"meta\['margins'\]\['target_margin'\]"):
        build_tables(variant("margins", "target_margin", 1e-6))
    with pytest.raises(LawTablesError, match="zero_margin_fraction"):
        build_tables(variant("law", "zero_margin_fraction", 0.3))


def test_quantiser(fixed_law: Emitted, small_artifact: ControllerArtifact) -> None:
    q = fixed_law.tables.quant
    assert np.all(np.abs(q.qmax) < 2**28) and q.exp[1] == q.exp[4] and q.zero[1] == q.zero[4]
    box = small_artifact.meta["input_box_si"]  # the float32 box lies inside the reference's
    assert np.all(q.lo.astype(float) >= box["lo"]) and np.all(q.hi.astype(float) <= box["hi"])
    assert q.trunc[1] == 0.0 and q.trunc[4] == 0.0  # theta, r >= 8 deg: exact quantisation
    good, _, Q = q.quantize(np.array([[0.0, 50.0, 0.0, 0.0, 50.0], [np.nan, 50, 0, 0, 50]]))
    assert good.tolist() == [True, False] and Q[0, 1] == Q[0, 4]


def test_a_du_row_finer_than_the_shift_allows_is_reencoded_at_sh_max() -> None:
    """A du row whose coefficients are so small that its exponent s would put the du shift
    s - e_u above SH_MAX is encoded again at s = e_u + SH_MAX: its bound still satisfies the
    float row with slack >= STRICT_DELTA and stays within its tightening of the exact bound,
    the accumulation stays within ACC_LIMIT, and the other rows keep their encoding."""
    e = 27  # q_j = trunc(x_j 2^27) on the box [-1, 1]^5 (SI = internal units)
    one = np.ones(5)
    quant = Quantizer(
        lo=-one.astype(np.float32),
        hi=one.astype(np.float32),
        exp=np.full(5, e, dtype=np.int64),
        zero=np.zeros(5, dtype=np.int64),
        qmax=np.full(5, 2**e, dtype=np.int64),
        trunc=one.copy(),
        xmax=one.copy(),
        scale=one.copy(),
    )
    du_max = 1.0
    du_exp = du_exponent(du_max)

    def row(g: list[float], a: float, b: float) -> list[float]:
        v = np.array([*g, a, b])
        return list(v / np.linalg.norm(v[:6]))

    tiny = 2.0**-24  # |w| ~ 2^-51 per LSB of q: a 16-bit W fills its width only at s = 65
    rows = np.array(
        [
            row([0.5, -0.2, 0.1, 0.3, -0.1], 0.8, 0.1),  # an ordinary upper row
            row([tiny, -0.5 * tiny, 0.0, 0.0, 0.0], 1.0, 0.05),  # upper, too fine
            row([-tiny, 0.0, 0.7 * tiny, 0.0, 0.0], -1.0, 0.05),  # lower, too fine
        ]
    )
    forms = row_forms(rows, np.ones(5), du_max)
    assert forms.kind.tolist() == [KIND_UPPER, KIND_UPPER, KIND_LOWER]
    widths, c_width = (16,) * 5, 32
    enc = encode_fixed(forms, quant, du_exp, widths, c_width)
    assert enc is not None and enc.du_exp == du_exp
    # the branch's condition on these inputs: the largest s at which the fine rows' W fit 16
    # bits, taken down to the encoder's 62 (where their C 2^k still fits the accumulation),
    # lies more than SH_MAX above e_u
    w = np.abs(forms.h) * 2.0**-e
    s_free = [min(62, math.floor(math.log2((2**15 - 1) / w[i].max()))) for i in (1, 2)]
    assert min(s_free) - du_exp > SH_MAX
    assert enc.sh.tolist()[1:] == [SH_MAX, SH_MAX] and enc.sh.max() <= SH_MAX
    assert enc.s.tolist()[1:] == [du_exp + SH_MAX] * 2
    assert np.all(np.abs(enc.W[1:]).max(axis=1) > 0)  # the re-encoded W still carry the rows
    assert np.all(enc.k <= K_MAX)
    acc = np.abs(enc.W).astype(float) @ quant.qmax + np.abs(enc.C) * np.ldexp(1.0, enc.k)
    assert np.all(acc < ACC_LIMIT)
    alone = encode_fixed(forms.take(np.array([0])), quant, du_exp, widths, c_width)
    assert alone is not None
    for name in ("W", "C", "k", "sh", "s"):
        assert np.array_equal(getattr(alone, name)[0], getattr(enc, name)[0]), name
    # the integer bounds (V = sum W q + C 2^k, floor / ceil of V / 2^sh, in quanta 2^-e_u)
    # against the float rows on the box's corners and random states
    rng = np.random.default_rng(3)
    corners = np.array([[(i >> j) & 1 for j in range(5)] for i in range(32)]) * 2.0 - 1.0
    X = np.vstack([corners, rng.uniform(-1.0, 1.0, (300, 5))]).astype(np.float32)
    Q = np.trunc(X.astype(float) * 2.0**e).astype(np.int64)
    for h in range(3):
        g, a, b = rows[h, :5], rows[h, 5], rows[h, 6]
        tau = float(enc.tightening[h])
        quantum = 2.0 ** (int(enc.k[h]) - int(enc.s[h])) + 2.0**-du_exp
        for x, q in zip(X.astype(float), Q, strict=True):
            V = int(enc.W[h] @ q) + (int(enc.C[h]) << int(enc.k[h]))
            sh = int(enc.sh[h])
            bound = (V >> sh) if a > 0 else -((-V) >> sh)
            du = bound * 2.0**-du_exp
            slack = b - g @ x - a * du
            assert slack >= STRICT_DELTA * (1 - 1e-6), (h, x)
            assert slack / abs(a) <= 2 * tau / abs(a) + quantum + 1e-9, (h, x)
