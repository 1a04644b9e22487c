"""Render the C law (etc_controller.h, etc_law.h, etc_law.c) from :class:`LawTables`.

Every number reaches the templates as a Python int or float and is formatted there by the
round-tripping filters of :mod:`etcgen.codegen.render`; this module only chooses C types and
lays the tables out (``law_layout``), and reports their bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from etcgen.codegen.render import render
from etcgen.law.cost import work_costs
from etcgen.law.index import BOX_OFFSET, BOX_SHIFT, NP
from etcgen.law.model import c_budget
from etcgen.law.tables import (
    KIND_LOWER,
    KIND_UPPER,
    PACKED_C_WIDTH,
    SH_MAX,
    LawTables,
    row_header_bytes,
)
from etcgen.synthesis.artifact import ControllerArtifact
from etcgen.synthesis.law import BAD_INPUT, OUTSIDE

#: The row kind sits in the top 2 bits of etc_hp_ksh.
KIND_SHIFT = 6
#: C element types by (signed, bytes).
_CTYPES = {
    (False, 1): "uint8_t",
    (False, 2): "uint16_t",
    (False, 4): "uint32_t",
    (True, 2): "int16_t",
    (True, 4): "int32_t",
    (True, 1): "int8_t",
}


@dataclass(frozen=True)
class CTable:
    """One const table: name, C element type, values (flattened), shape suffix, bytes."""

    name: str
    ctype: str
    values: list[int] | list[float]
    inner: int  # row length of a 2-D table, 0 for 1-D
    comment: str
    per_line: int = 12  # entries per line of a 1-D table's initialiser

    @property
    def dims(self) -> str:
        n = len(self.values)
        return f"[{n // self.inner}][{self.inner}]" if self.inner else f"[{n}]"

    @property
    def is_float(self) -> bool:
        return self.ctype == "float"

    @property
    def elem_bytes(self) -> int:
        return {"uint8_t": 1, "int8_t": 1, "uint16_t": 2, "int16_t": 2}.get(self.ctype, 4)

    @property
    def bytes(self) -> int:
        return self.elem_bytes * len(self.values)


def _check_bits(name: str, values: Any, bits: int, signed: bool = True) -> None:
    """Raise ValueError naming the first entry of ``values`` that a ``bits``-bit integer
    (two's complement if ``signed``) cannot hold, with the range it must lie in."""
    v = np.asarray(values, dtype=np.int64).ravel()
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
    bad = v[(v < lo) | (v > hi)]
    if bad.size:
        kind = "signed" if signed else "unsigned"
        raise ValueError(f"{name}: {int(bad[0])} does not fit {bits} bits ({kind}: {lo} .. {hi})")


def _unsigned(
    name: str, values: Any, comment: str, inner: int = 0, ctype: str | None = None
) -> CTable:
    v = np.asarray(values, dtype=np.int64).ravel()
    if v.size == 0:  # C has no empty arrays
        v = np.zeros(max(inner, 1), dtype=np.int64)
    top = int(v.max())
    if int(v.min()) < 0:
        raise ValueError(f"{name}: negative entries in an unsigned table")
    nb = 1 if top < 2**8 else 2 if top < 2**16 else 4
    if ctype is not None:  # a fixed type (a C function takes the table as a parameter)
        _check_bits(name, v, 8 * {"uint8_t": 1, "uint16_t": 2, "uint32_t": 4}[ctype], signed=False)
        return CTable(name, ctype, v.tolist(), inner, comment)
    return CTable(name, _CTYPES[(False, nb)], v.tolist(), inner, comment)


def _signed(name: str, values: Any, bits: int, comment: str, inner: int = 0) -> CTable:
    v = np.asarray(values, dtype=np.int64).ravel()
    if v.size == 0:
        v = np.zeros(max(inner, 1), dtype=np.int64)
    _check_bits(name, v, bits)
    return CTable(name, _CTYPES[(True, bits // 8)], v.tolist(), inner, comment)


def _floats(name: str, values: Any, comment: str, inner: int = 0) -> CTable:
    v = np.asarray(values, dtype=np.float32).ravel()
    if v.size == 0:
        v = np.zeros(max(inner, 1), dtype=np.float32)
    return CTable(name, "float", [float(x) for x in v], inner, comment)


def _kind_code(kind: Any) -> Any:
    """0 state, 1 upper, 2 lower (the C law's row kinds)."""
    k = np.asarray(kind, dtype=np.int64)
    return np.where(k == KIND_UPPER, 1, np.where(k == KIND_LOWER, 2, 0))


#: etc_hp starts with this many pad bytes: record h is etc_hp[LEAD + h stride ..], and the C
#: law reads its fields through rec = &etc_hp[h stride] at offsets >= LEAD, where gcc merges a
#: field's byte loads into one load (it does not for the byte rec[0] itself).
LEAD = 1


@dataclass(frozen=True)
class RowRecord:
    """The byte layout of one hyperplane's record in etc_hp (fixed point, little-endian
    fields; offsets from the record's first byte): the header at 0, then the W columns,
    32-bit ones first and 24-bit ones last (a 24-bit field is read with a 4-byte load, so a
    pad byte follows the last record)."""

    c_width: int
    stride: int  # bytes per record
    k_offset: int  # k, then kind << 6 | sh (unpacked header only)
    cols: tuple[tuple[int, int], ...]  # per W column j: (offset, bits)

    @property
    def packed(self) -> bool:
        """C, k, the kind and the du shift in one 32-bit word (``PACKED_FIELDS``)."""
        return self.c_width == PACKED_C_WIDTH


#: The packed header word (20-bit C), low bits first: C 20 | k 5 | kind 2 | sh 5 bits.
PACKED_FIELDS = {"c": (0, 20), "k": (20, 5), "kind": (25, 2), "sh": (27, 5)}


def row_record(widths: tuple[int, ...], c_width: int) -> RowRecord:
    """The record layout of fixed-point rows with these column and constant widths."""
    head = row_header_bytes(c_width)
    order = sorted(range(len(widths)), key=lambda j: {32: 0, 16: 1, 24: 2}[widths[j]])
    cols: dict[int, tuple[int, int]] = {}
    at = head
    for j in order:
        cols[j] = (at, widths[j])
        at += widths[j] // 8
    return RowRecord(c_width, at, c_width // 8, tuple(cols[j] for j in range(len(widths))))


def _le_bytes(values: Any, bits: int) -> Any:
    """(n, bits / 8) little-endian two's complement bytes of values."""
    u = np.asarray(values, dtype=np.int64) % (1 << bits)
    return np.stack([(u >> (8 * i)) & 0xFF for i in range(bits // 8)], axis=1)


def row_record_table(t: LawTables) -> tuple[RowRecord, CTable]:
    """The fixed-point rows as one byte table of records (``row_record``), one per line."""
    f = t.fixed
    assert f is not None
    if f.sh.size and int(f.sh.max()) > SH_MAX:  # etc_polytope's int32 factor 2^sh
        raise ValueError(f"a du shift exceeds {SH_MAX}")  # pragma: no cover
    kind = _kind_code(t.forms.kind)
    rec = row_record(f.widths, f.c_width)
    n = f.W.shape[0]
    out = np.zeros((n, rec.stride), dtype=np.int64)
    _check_bits("etc_hp C", f.C, f.c_width)
    if rec.packed:
        fields = {"c": f.C % (1 << 20), "k": f.k, "kind": kind, "sh": f.sh}
        word = np.zeros(n, dtype=np.int64)
        for name, (lsb, nbits) in PACKED_FIELDS.items():
            v = np.asarray(fields[name], dtype=np.int64)
            _check_bits(f"etc_hp {name}", v, nbits, signed=False)
            word |= v << lsb
        out[:, 0:4] = _le_bytes(word, 32)
        comment = "C 20 | k 5 | kind 2 | sh 5 bits (low first)"
    else:
        out[:, 0 : rec.k_offset] = _le_bytes(f.C, f.c_width)
        out[:, rec.k_offset] = f.k
        out[:, rec.k_offset + 1] = f.sh + (kind << KIND_SHIFT)
        comment = f"C ({f.c_width}-bit), k, kind << {KIND_SHIFT} | sh"
    for j, (off, bits) in enumerate(rec.cols):
        _check_bits(f"etc_hp W_{j}", f.W[:, j], bits)
        out[:, off : off + bits // 8] = _le_bytes(f.W[:, j], bits)
        comment += f", W_{j} {bits}-bit at {off}"
    values = [*([0] * LEAD), *out.ravel().tolist(), 0]
    comment = (
        f"a pad byte, then per hyperplane {rec.stride} bytes, little-endian: {comment}; "
        "V = sum W q + C 2^k, du bound = V >> sh (floor: upper kind 1, ceil: lower 2; 0 state); "
        "a pad byte"
    )
    return rec, CTable("etc_hp", "uint8_t", values, 0, comment, per_line=rec.stride)


def row_tables(t: LawTables) -> list[CTable]:
    """The hyperplane tables (fixed: the record table ``etc_hp``; float: h, c, kind)."""
    kind = _kind_code(t.forms.kind)
    if t.fixed is not None:
        return [row_record_table(t)[1]]
    assert t.floats is not None
    return [
        _floats("etc_hp_h", t.floats.h, "beta = c + h.x (x SI)", 5),
        _floats("etc_hp_c", t.floats.c, "tightened constants"),
        _unsigned("etc_hp_kind", kind, "0 state (beta >= 0), 1 upper, 2 lower", ctype="uint8_t"),
    ]


def polytope_tables(t: LawTables) -> list[CTable]:
    """Row references (early-exit order), first row of each polytope, boxes."""
    s, ix = t.store, t.index
    return [
        _unsigned("etc_own_first", s.own_first, "own hyperplanes of polytope k: first[k] .."),
        _unsigned("etc_shared_first", s.shared_first, "shared rows of polytope k in etc_shared"),
        _unsigned("etc_shared", s.shared_refs, "hyperplanes a polytope shares with earlier ones"),
        _unsigned(
            "etc_row_own",
            np.packbits(s.own_mask, bitorder="little"),
            "per row reference (early-exit order): 1 own row, 0 the next shared one",
            ctype="uint8_t",
        ),
        _unsigned("etc_reg_box", ix.region_box, "box of p per region", 2 * NP, "uint16_t"),
        _unsigned("etc_xi_box", ix.xi_box, "box of p per X^I piece", 2 * NP, "uint16_t"),
    ]


def index_tables(t: LawTables) -> list[CTable]:
    """The shared tree and, per leaf and set (leaf-major), the start of its list."""
    sets = t.index.sets
    g0 = sets[0]
    if any(g.root != g0.root or not np.array_equal(g.child, g0.child) for g in sets[1:]):
        raise ValueError("the law's sets must share one tree (etcgen.law.index.shared_tree)")
    starts: list[int] = []
    items: list[int] = []
    for leaf in range(g0.n_leaves):
        for g in sets:
            starts.append(len(items))
            items.extend(g.leaf_list(leaf).tolist())
    starts.append(len(items))
    big = max([g0.axis.size, g0.n_leaves, 1])
    cbits = 16 if big < 2**15 else 32
    return [
        _unsigned("etc_node_axis", g0.axis, "p coordinate of each node", ctype="uint8_t"),
        _signed("etc_node_thr", g0.thr, 32, "p[axis] < thr: left child"),
        _signed("etc_node_child", g0.child.ravel(), cbits, "left, right (< 0: leaf -(l + 1))", 2),
        _unsigned("etc_leaf_start", starts, "first list entry of leaf l, set s: [l * sets + s]"),
        _unsigned("etc_leaf_item", items, "candidates (search order)"),
        _unsigned("etc_box_perm", t.index.box_perm, "box coordinates, most selective first"),
    ]


def law_layout(t: LawTables) -> list[CTable]:
    return [*row_tables(t), *polytope_tables(t), *index_tables(t)]


def _work_context(t: LawTables, work_budget: int) -> dict[str, Any]:
    wc = work_costs(t)
    return {
        "w_set": wc.sets,
        "w_node": wc.nodes,
        "w_cand": wc.candidates,
        "w_coord": wc.coords,
        "w_pass": wc.box_pass,
        "w_row": wc.rows,
        "need_set": wc.need_set,
        "need_cand": wc.need_candidate,
        "work_budget": c_budget(work_budget),
    }


def _context(
    art: ControllerArtifact, t: LawTables, tables: list[CTable], work_budget: int = 0
) -> dict[str, Any]:
    q = t.quant
    total = sum(x.bytes for x in tables)
    summary = (
        f"Time-optimal law: {t.levels} cost levels, {t.regions} regions, "
        f"{t.store.rows.shape[0]} hyperplanes, {total} table bytes ({t.numeric})."
    )
    ctx: dict[str, Any] = {
        "param_hash": art.meta["param_hash"],
        "artifact_sha256": art.digest(),
        "summary": summary,
        "fixed": t.numeric == "fixed",
        "tables": tables,
        "table_bytes": total,
        "levels": t.levels,
        "regions": t.regions,
        "hyperplanes": int(t.store.rows.shape[0]),
        "n_sets": len(t.index.sets),
        "root": int(t.index.sets[0].root),
        "n_p": NP,
        "outside": OUTSIDE,
        "bad_input": BAD_INPUT,
        "in_lo": [float(v) for v in q.lo],
        "in_hi": [float(v) for v in q.hi],
        "in_mul": [float(np.ldexp(1.0, int(e))) for e in q.exp],
        "in_zero": [int(z) for z in q.zero],
        "box_offset": BOX_OFFSET,
        "box_shift": BOX_SHIFT,
        "kind_shift": KIND_SHIFT,
        "du_quantum": float(np.ldexp(1.0, -t.du_exp)),
        "du_max_q": t.du_max_q,
        "du_max_f": float(t.du_max_f),
        "zero_num": t.zero_num,
        "zero_den": t.zero_den,
        "zero_frac_f": float(t.zero_frac_f),
        "bonus_q": t.bonus_q,
        "bonus_f": float(t.bonus_f),
        "worst_tightening": t.worst_tightening,
        "target_margin": t.target_margin,
        **_work_context(t, work_budget),
    }
    if t.fixed is not None:
        rec = row_record(t.fixed.widths, t.fixed.c_width)
        ctx["widths"] = list(t.fixed.widths)
        ctx["c_width"] = t.fixed.c_width
        ctx["hp_stride"] = rec.stride
        ctx["hp_cols"] = [[LEAD + off, bits] for off, bits in rec.cols]
        ctx["hp_c_offset"] = LEAD
        ctx["hp_k_offset"] = LEAD + rec.k_offset
        ctx["packed"] = {name: list(v) for name, v in PACKED_FIELDS.items()}
    return ctx


def law_sources(
    art: ControllerArtifact, t: LawTables, with_step: bool = False, work_budget: int = 0
) -> tuple[dict[str, str], list[CTable]]:
    """({file name: text} of etc_controller.h, etc_law.h, etc_law.c; the table layout).
    ``with_step`` declares etc_ctx_t and etc_step in etc_controller.h (etc_step.c and the UKF
    sources are then part of the directory). ``work_budget``: ETC_WORK_BUDGET (0: none)."""
    tables = law_layout(t)
    ctx = _context(art, t, tables, work_budget)
    ctx["with_step"] = with_step
    names = ("etc_controller.h", "etc_law.h", "etc_law.c")
    return {name: render(f"{name}.j2", **ctx) for name in names}, tables
