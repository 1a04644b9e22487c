"""Flash of the law's tables as the synthesis keeps polytopes: the budget that sizes the levels.

The generated law (``etcgen.law.tables``, templates/etc_law.c.j2) stores every distinct
hyperplane once as a row record, a polytope's rows that an earlier polytope already stored as
references, one own/shared bit per row, a box and two table starts per polytope, and the
search index's leaf lists. ``LawFootprint`` counts these while the synthesis runs, with the
rows deduplicated exactly as the law's row store does (equal (A, b) rows, X^I rows with a zero
du column), so that the bytes of a candidate polytope are known before it is kept. The row
record is priced at the 24-bit-constant layout and the index at a per-polytope share, which the
emitted index is held to; ``etcgen emit`` measures the real tables and stops if they exceed the
budget (rows that need a wider fixed-point layout).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from etcgen.config import ConfigError
from etcgen.geometry import Polytope

#: A row record: its header (constant, exponent, kind, shift) and the five coefficients
#: (16/24/16/16/24 bits), with the 24-bit constant (17 bytes; the packed 20-bit constant takes
#: 16). A law whose rows need a wider layout is stopped by ``etcgen emit``.
ROW_BYTES = 17
#: A reference to a row an earlier polytope stored (uint16 hyperplane number).
REF_BYTES = 2
#: Per polytope: its uint16 box over the six search coordinates and its two table starts.
POLY_BYTES = 24 + 2 + 2
#: Per polytope, the index: its entries in the leaf lists (uint16 each) and its share of the
#: tree's nodes and list starts. The emitted index is held to this allowance
#: (``etcgen.law.tables.point_location`` grows a smaller tree where it would exceed it).
INDEX_BYTES = 64


class FlashBudgetError(ConfigError):
    """A flash budget that cannot hold X^I and one cost-to-go level."""


@dataclass
class LawFootprint:
    """Bytes of the law's tables for the polytopes kept so far (``add``), and what a candidate
    would add (``cost``)."""

    budget: int  # bytes the law's tables may take
    rows: set[bytes] = field(default_factory=set)
    refs: int = 0
    shared: int = 0
    polytopes: int = 0

    @staticmethod
    def _keys(A: NDArray[np.float64], b: NDArray[np.float64], xi: bool) -> list[bytes]:
        """Row keys as the law's row store compares them: (A, b), X^I rows with du = 0."""
        if xi:
            A = np.column_stack([A, np.zeros(A.shape[0])])
        rows = np.column_stack([A, b]).astype(np.float64)
        return [r.tobytes() for r in rows]

    def _price(self, P: Polytope, xi: bool) -> tuple[list[bytes], set[bytes], int]:
        """(row keys of ``P``, those not stored yet, bytes that keeping ``P`` adds)."""
        keys = self._keys(P.A, P.b, xi)
        fresh = set(keys) - self.rows
        return keys, fresh, self._bytes(len(fresh), len(keys), len(keys) - len(fresh))

    def cost(self, P: Polytope, xi: bool = False) -> int:
        """Bytes that keeping ``P`` (an H set over (xbar, du), or an X^I piece) adds."""
        return self._price(P, xi)[2]

    def add(self, P: Polytope, xi: bool = False) -> int:
        """Keep ``P``; returns the bytes it added."""
        return self.try_add(P, None, xi)[1]

    def try_add(self, P: Polytope, room: int | None, xi: bool = False) -> tuple[bool, int]:
        """Keep ``P`` if the bytes it adds are at most ``room`` (None: any); returns (kept,
        its bytes)."""
        keys, fresh, added = self._price(P, xi)
        if room is not None and added > room:
            return False, added
        self.rows |= fresh
        self.refs += len(keys)
        self.shared += len(keys) - len(fresh)
        self.polytopes += 1
        return True, added

    @property
    def bytes(self) -> int:
        """Bytes of the tables of the polytopes kept so far."""
        return self._bytes(len(self.rows), self.refs, self.shared, self.polytopes)

    @property
    def left(self) -> int:
        """Bytes of the budget not yet used."""
        return self.budget - self.bytes

    @staticmethod
    def _bytes(rows: int, refs: int, shared: int, polytopes: int = 1) -> int:
        own_bits = (refs + 7) // 8  # an upper bound: the bits of all polytopes share bytes
        return (
            ROW_BYTES * rows
            + REF_BYTES * shared
            + own_bits
            + (POLY_BYTES + INDEX_BYTES) * polytopes
        )
