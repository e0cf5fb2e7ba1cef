"""Property-based tests of every mesh reader: random valid meshes written in the format read
back exactly; then one random corruption (truncation, byte flips, duplicated and dropped
tokens and lines, count changes, ragged lines, bad numbers, junk, gzip wrappers) and the
reader either returns exactly the written mesh, or what the corrupted file says (a number
changed in a way no reader can tell, read the same by a strict reference reader written
from the format's specification, `tests/mesh_formats.py`), or raises a `FacegeoError` whose
one-line message starts with the file's name. Never another exception, never another mesh.

Run under an address-space limit (`resource.setrlimit`), so that a blow-up fails the test
instead of taking the machine. A fixed, seeded budget runs in the fast suite; FACEGEO_SLOW=1
runs 300 a reader (`bench/corruptions.py` runs 10,000 and prints the counts).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import resource

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mesh_formats import (EXTENSION, FORMATS, KINDS, Shape, _indexed, _range, _soup, corrupt,
                          facegeo_shape, outcome, reference, write)

SLOW = bool(os.environ.get("FACEGEO_SLOW"))
EXAMPLES = 300 if SLOW else 40
#: Address space the readers may take on top of what the test process already has.
MEMORY_BUDGET = 2 * 2 ** 30

coords = st.floats(min_value=-1000.0, max_value=1000.0, width=32, allow_nan=False,
                   allow_infinity=False)


@st.composite
def meshes(draw):
    n = draw(st.integers(3, 20))
    v = np.array(draw(st.lists(st.tuples(coords, coords, coords), min_size=n, max_size=n)),
                 dtype=np.float64)
    polys = draw(st.lists(st.lists(st.integers(0, n - 1), min_size=3, max_size=5, unique=True),
                          min_size=1, max_size=12))
    return v, polys


@st.composite
def grids(draw):
    rows, cols = draw(st.integers(2, 5)), draw(st.integers(2, 5))
    values = draw(st.lists(coords, min_size=3 * rows * cols, max_size=3 * rows * cols))
    valid = draw(st.lists(st.booleans(), min_size=rows * cols, max_size=rows * cols))
    return (np.array(values, np.float64).reshape(rows, cols, 3),
            np.array(valid, bool).reshape(rows, cols))


def _vm_bytes() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


@contextlib.contextmanager
def memory_limit(extra: int = MEMORY_BUDGET):
    """Cap the address space at what the process has now plus `extra` bytes."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = _vm_bytes() + extra
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _expected(fmt: str, mesh) -> Shape:
    """The written mesh, from the generated arrays (not from any reader)."""
    if fmt in ("abs", "bnt"):
        pts, valid = mesh
        if fmt == "bnt":
            pts = pts.copy()
            pts[~valid] = -1.0e6
            rows, cols = valid.shape
            u = np.broadcast_to(np.arange(cols) / max(cols - 1, 1), (rows, cols))
            w = np.broadcast_to((np.arange(rows) / max(rows - 1, 1))[:, None], (rows, cols))
            return _range(pts, pts[..., 2] != -1.0e6, np.stack([u, w], axis=-1))
        return _range(pts, valid, None)
    v, polys = mesh
    if fmt.startswith("stl"):
        tris = [(p[0], p[j], p[j + 1]) for p in polys for j in range(1, len(p) - 1)]
        return _soup(v[np.asarray(tris, int)])
    return _indexed(v, polys)


_counter = itertools.count()


@pytest.mark.parametrize("fmt", FORMATS)
def test_reader_returns_the_written_mesh_or_refuses(fmt, tmp_path):
    strategy = grids() if fmt in ("abs", "bnt") else meshes()
    seen: dict[str, int] = {}

    @settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                     HealthCheck.data_too_large])
    @given(mesh=strategy, variant=st.integers(0, 5), kind=st.sampled_from(KINDS),
           seed=st.integers(0, 2 ** 32 - 1))
    def check(mesh, variant, kind, seed):
        try:
            written = _expected(fmt, mesh)
        except Exception:  # noqa: BLE001  (a generated mesh with nothing to draw)
            return
        data = write(fmt, mesh, variant)
        path = tmp_path / f"m{next(_counter)}{EXTENSION[fmt]}"
        path.write_bytes(data)
        assert reference(fmt, data).equals(written), "the reference misreads a valid file"
        assert facegeo_shape(fmt, path).equals(written), "facegeo misreads a valid file"
        bad, gz = corrupt(fmt, data, kind, np.random.default_rng(seed))
        bad_path = tmp_path / f"c{next(_counter)}{EXTENSION[fmt]}{'.gz' if gz else ''}"
        bad_path.write_bytes(bad)
        result, detail = outcome(fmt, bad_path, written, bad, gz)
        seen[result] = seen.get(result, 0) + 1
        assert result in ("refused", "exact", "changed"), (
            f"{kind} (seed {seed}) of a {fmt} file: {result}: {detail}; file {bad[:300]!r}")

    with memory_limit():
        check()
    assert seen.get("refused", 0) > 0.2 * sum(seen.values()), seen  # the corruptions bite


def test_the_memory_limit_bites():
    with memory_limit(extra=2 ** 28):
        with pytest.raises(MemoryError):
            np.ones(2 ** 30, np.uint8)
    np.ones(2 ** 28, np.uint8)  # and is lifted after
