"""The controller artifact: the law of Sec. IV-C as polyhedra in one self-describing file.

File format (``FORMAT``, version ``FORMAT_VERSION``): a zip of ``.npy`` arrays (``numpy.load``
with ``allow_pickle=False`` reads it) written with fixed entry dates, so the same law gives
the same bytes. ``meta.npy`` holds a JSON text as UTF-8 bytes (format, versions, parameter
hash and values, scalings, margins, rules, size figures); the arrays are, in the internal
coordinates of :mod:`etcgen.synthesis.augmented` (xbar_internal = xbar_SI * ``scale``):

==================  ===========  ==============================================================
array               shape        meaning
==================  ===========  ==============================================================
region_A, region_b  (nnz, 6)     rows of H_i^z over (xbar, du), row-normalised, per region
region_ptr          (R+1,)       rows of region k are region_ptr[k]:region_ptr[k+1]
region_level        (R,)         cost level z (0: X^I's H_i^0), non-decreasing: search order
region_dynamics     (R,)         augmented dynamics i of the region (index into the cells)
region_switches     (R,)         dynamics switches along the region's plan to X^I
xi_A, xi_b, xi_ptr               X^I as a union of pieces over xbar
cell_A, cell_b,                  the cells Dbar_i over (xbar, du) of all augmented dynamics,
cell_ptr                         in model order (the active-dynamics rule, ties to the lower)
==================  ===========  ==============================================================

Nothing that depends on timing or scheduling is stored; that goes to the sidecar log.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etcgen import __version__
from etcgen.geometry import Polytope

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

FORMAT = "etcgen-controller"
FORMAT_VERSION = 1
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
ARRAYS = (
    "region_A",
    "region_b",
    "region_ptr",
    "region_level",
    "region_dynamics",
    "region_switches",
    "xi_A",
    "xi_b",
    "xi_ptr",
    "cell_A",
    "cell_b",
    "cell_ptr",
)


class ArtifactError(ValueError):
    """A controller file that is not a valid etcgen controller of this version."""


def stack_polytopes(polys: list[Polytope]) -> tuple[Array, Array, IntArray]:
    """(A, b, ptr) of a list of polytopes with rows k stored at ptr[k]:ptr[k+1]."""
    dim = polys[0].dim if polys else 0
    A = np.vstack([p.A for p in polys]) if polys else np.zeros((0, dim))
    b = np.concatenate([p.b for p in polys]) if polys else np.zeros(0)
    ptr = np.zeros(len(polys) + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([p.n_rows for p in polys])
    return A, b, ptr


@dataclass(frozen=True)
class ControllerArtifact:
    """A loaded controller: ``meta`` (JSON-able dict) and the arrays of the module doc."""

    meta: dict[str, Any]
    arrays: dict[str, NDArray[Any]]

    def __post_init__(self) -> None:
        missing = [k for k in ARRAYS if k not in self.arrays]
        if missing:
            raise ArtifactError(f"controller file lacks arrays {missing}")
        for k in ARRAYS:
            self.arrays[k].setflags(write=False)

    # ---- views ------------------------------------------------------------------------------
    @property
    def n_regions(self) -> int:
        return int(self.arrays["region_level"].shape[0])

    @property
    def n_levels(self) -> int:
        return int(self.meta["levels_reached"])

    @property
    def scale(self) -> Array:
        """internal xbar = SI xbar * scale."""
        return np.asarray(self.meta["scale"], dtype=float)

    def region(self, k: int) -> Polytope:
        p = self.arrays["region_ptr"]
        sl = slice(int(p[k]), int(p[k + 1]))
        return Polytope(self.arrays["region_A"][sl], self.arrays["region_b"][sl])

    def xi_pieces(self) -> list[Polytope]:
        return _unstack(self.arrays["xi_A"], self.arrays["xi_b"], self.arrays["xi_ptr"])

    def cell(self, i: int) -> Polytope:
        p = self.arrays["cell_ptr"]
        sl = slice(int(p[i]), int(p[i + 1]))
        return Polytope(self.arrays["cell_A"][sl], self.arrays["cell_b"][sl])

    def regions_of_level(self, z: int) -> NDArray[np.intp]:
        return np.flatnonzero(self.arrays["region_level"] == z)

    def digest(self) -> str:
        """sha256 of the file's content (meta and arrays), independent of the file name."""
        return hashlib.sha256(to_bytes(self)).hexdigest()


def _unstack(A: Array, b: Array, ptr: IntArray) -> list[Polytope]:
    return [Polytope(A[ptr[k] : ptr[k + 1]], b[ptr[k] : ptr[k + 1]]) for k in range(len(ptr) - 1)]


# ---- file I/O ----------------------------------------------------------------------------------


def to_bytes(art: ControllerArtifact) -> bytes:
    """The deterministic file content of an artifact."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        meta = json.dumps(art.meta, sort_keys=True, indent=1).encode()
        entries = {"meta": np.frombuffer(meta, dtype=np.uint8)}
        entries.update({k: art.arrays[k] for k in ARRAYS})
        for name, arr in entries.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            one = io.BytesIO()
            np.lib.format.write_array(one, np.ascontiguousarray(arr), allow_pickle=False)
            zf.writestr(info, one.getvalue())
    return buf.getvalue()


def save(art: ControllerArtifact, path: str | Path) -> Path:
    """Write atomically (a temporary file renamed), so no half-written controller remains."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(to_bytes(art))
    tmp.replace(path)
    return path


def load(path: str | Path) -> ControllerArtifact:
    """Read and check a controller file (format, version)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(z["meta"].tobytes().decode())
            arrays = {k: np.array(z[k]) for k in ARRAYS if k in z.files}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as e:
        raise ArtifactError(f"{path}: not an etcgen controller file ({e})") from e
    if meta.get("format") != FORMAT:
        raise ArtifactError(f"{path}: format {meta.get('format')!r}, expected {FORMAT!r}")
    if meta.get("format_version") != FORMAT_VERSION:
        raise ArtifactError(
            f"{path}: format_version {meta.get('format_version')}, this etcgen reads "
            f"{FORMAT_VERSION} (re-run `etcgen synth`)"
        )
    return ControllerArtifact(meta, arrays)


def base_meta() -> dict[str, Any]:
    return {"format": FORMAT, "format_version": FORMAT_VERSION, "etcgen_version": __version__}
