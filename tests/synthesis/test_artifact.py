"""The controller artifact: deterministic file, scheduling-independent content, the reference
law that reads only the artifact, and the checks of `etcgen verify` on a small synthesis."""

from __future__ import annotations

import json
import os
import zipfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from etcgen.synthesis.artifact import ArtifactError, ControllerArtifact, load, save, to_bytes
from etcgen.synthesis.augmented import AugmentedSystem
from etcgen.synthesis.controller import synthesize
from etcgen.synthesis.law import BAD_INPUT, OUTSIDE, ReferenceLaw
from etcgen.verification.checks import Verifier
from tests.conftest import small_params


@pytest.fixture(scope="module")
def art(small_artifact: ControllerArtifact) -> ControllerArtifact:
    """The session's small artifact (tests/conftest.py), synthesised from small_params()."""
    return small_artifact


def test_file_is_deterministic_and_round_trips(art: ControllerArtifact, tmp_path: Path) -> None:
    a, b = save(art, tmp_path / "a.npz"), save(art, tmp_path / "sub" / "b.npz")
    assert a.read_bytes() == b.read_bytes()
    back = load(a)
    assert back.digest() == art.digest()
    assert back.meta == json.loads(json.dumps(art.meta))
    for k, v in art.arrays.items():
        assert np.array_equal(back.arrays[k], v)
    # no pickle inside: every entry is a plain .npy
    with zipfile.ZipFile(a) as zf:
        assert all(n.endswith(".npy") for n in zf.namelist())
    np.load(a, allow_pickle=False)["region_A"]


def test_meta_is_self_describing(art: ControllerArtifact) -> None:
    m = art.meta
    p = small_params()
    assert m["param_hash"] == p.hash() and m["params"] == p.to_dict()
    assert m["regions"] == art.n_regions == sum(m["regions_per_level"])
    lev = art.arrays["region_level"]
    assert np.all(np.diff(lev) >= 0)  # search order: levels upward
    assert m["levels_reached"] == lev.max() == 2
    assert m["row_refs"] == art.arrays["region_A"].shape[0] >= m["distinct_hyperplanes"]
    norms = np.linalg.norm(art.arrays["region_A"], axis=1)
    assert np.allclose(norms, 1.0)  # row-normalised
    assert not any(k in json.dumps(m) for k in ("seconds", "lps", "worker"))


def test_load_rejects_bad_files(art: ControllerArtifact, tmp_path: Path) -> None:
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ArtifactError, match="not an etcgen controller"):
        load(junk)
    old = ControllerArtifact({**art.meta, "format_version": 0}, dict(art.arrays))
    (tmp_path / "old.npz").write_bytes(to_bytes(old))
    with pytest.raises(ArtifactError, match="format_version 0"):
        load(tmp_path / "old.npz")


def test_same_artifact_on_a_process_pool(art: ControllerArtifact) -> None:
    with ProcessPoolExecutor(2) as ex:
        par = synthesize(small_params(), executor=ex)[0]
    assert par.digest() == art.digest()


def test_same_artifact_on_a_dask_cluster(art: ControllerArtifact) -> None:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        if os.environ.get("CI") == "true":
            raise
        pytest.skip("dask.distributed not installed (pip install 'etcgen[dask]')")
    with (
        # the scheduler's HTTP server on a free port: 8787 may be taken on a shared machine
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster,
        Client(cluster) as client,
    ):
        par = synthesize(small_params(), executor=client.get_executor())[0]
    assert par.digest() == art.digest()


def test_law_bad_input_and_outside(art: ControllerArtifact) -> None:
    law = ReferenceLaw(art)
    aug = AugmentedSystem(small_params())
    rest = aug.to_si(aug.resting_state(30.0, 30.0))[0]
    X = np.array([rest] * 6)
    X[1, 0] = np.nan
    X[2, 1] = np.inf
    X[3, 1] = 150.0  # theta beyond the travel
    X[4, 4] = 5.0  # r beyond the travel
    X[5, 0] = 140.0  # fast, far from r: not in X^1..X^2
    res = law(X)
    assert res.level[0] == 0 and res.region[0] >= 0
    assert list(res.level[1:5]) == [BAD_INPUT] * 4
    assert res.level[5] == OUTSIDE
    assert np.all(res.du[1:] == 0.0) and np.all(res.region[1:] == -1)


def test_law_is_quiet_at_rest(art: ControllerArtifact) -> None:
    aug = AugmentedSystem(small_params())
    rs = np.linspace(14.0, 100.0, 30)
    X = aug.to_si(np.array([aug.resting_state(r, r) for r in rs]))
    res = ReferenceLaw(art)(X)
    assert np.all(res.level == 0)
    assert np.all(res.du == 0.0)  # du = 0 keeps the rest (quiet steady-state voltage)


def test_invariance_and_closed_loop(art: ControllerArtifact) -> None:
    v = Verifier(art)
    inv = v.invariance(2000)
    assert inv["passed"], inv
    assert inv["states"] > 1000
    cl = v.closed_loop(100)
    assert cl["passed"], cl
    assert v.resting_in_xi(30)["passed"]


def test_table_levels_against_the_milp(art: ControllerArtifact) -> None:
    res = Verifier(art).optimality(n=8, seed=4)
    assert res["states"] >= 6
    assert res["table_lower"] == 0, res["mismatches"]
    assert res["equal"] >= res["states"] - 1, res["mismatches"]
