"""facegeo.workflow.jobs: the workflow's per-scan stages done a batch of scans at a time."""

import dataclasses
import os

import numpy as np
import pytest

from facegeo.workflow import jobs as fb
from facegeo.data.manifest import read_manifest
from facegeo.io.meshes import read_mesh
from facegeo.curves.pipeline import CurveOptions, scan_to_face
from facegeo.mesh.preprocess import PreprocessOptions
from facegeo.workflow.rejection import read_rejection
from facegeo.io.store import read_face


def test_batches_are_balanced_round_robin_and_cover_every_scan_once():
    ids = [f"s{i}" for i in range(9)]
    out = fb.batches(ids, 8)
    assert [len(b) for b in out] == [5, 4]
    assert out[0] == ["s0", "s2", "s4", "s6", "s8"]
    for n in range(0, 30):
        for size in (1, 3, 8, 50):
            got = fb.batches(ids[:0] + [f"x{i}" for i in range(n)], size)
            sizes = [len(b) for b in got]
            assert len(got) == max(1, -(-n // size))
            assert max(sizes) - min(sizes) <= 1 and max(sizes) <= size
            assert sorted(s for b in got for s in b) == sorted(f"x{i}" for i in range(n))
    with pytest.raises(ValueError, match="scans_per_job"):
        fb.batches(ids, 0)


def test_blocks_tile_the_upper_triangle_once():
    for n in range(0, 23):
        for size in (1, 4, 7, 40):
            got = fb.blocks(n, size)
            k = max(1, -(-n // size))
            assert len(got) == k * (k + 1) // 2 and got[0] == (0, 0)
            assert all(r <= c for r, c in got) and got == sorted(got)
            ids = [f"x{i}" for i in range(n)]
            # every pair (i <= j) of scans lies in exactly one block
            cover = np.zeros((n, n), dtype=int)
            for r, c in got:
                rows = [int(s[1:]) for s in fb.block_ids(ids, r, size)]
                cols = [int(s[1:]) for s in fb.block_ids(ids, c, size)]
                assert len(rows) <= size and len(cols) <= size
                for i in rows:
                    for j in cols:
                        if r < c or i <= j:     # a diagonal block holds its upper triangle
                            cover[i, j] += 1
            np.testing.assert_array_equal(cover, np.triu(np.ones((n, n), dtype=int)))
    assert fb.block_ids(["a", "b", "c"], "1", 2) == ["c"]   # wildcard values are strings
    with pytest.raises(ValueError, match="block_size"):
        fb.blocks(5, 0)


def test_frames_and_curves_batches_match_the_one_scan_pipeline(tmp_path):
    """The batch writes what `scan_to_face` computes in memory, scan by scan, and a broken
    scan in the batch is rejected without stopping the others."""
    from facegeo.data.synthetic import generate_synth

    generate_synth(tmp_path / "data", 1, ["neutral", "smile"], seed=3, n_vertices=4000,
                   show_progress=False)
    table = read_manifest(tmp_path / "data" / "manifest.csv")
    good = table.iloc[:2]
    broken = tmp_path / "broken.ply"
    broken.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 10\n")
    rows = [{"scan_id": r.scan_id, "path": r.path, "units": "mm", "nose_tip": None}
            for r in good.itertuples()]
    rows.insert(1, {"scan_id": "broken", "path": str(broken), "units": "mm", "nose_tip": None})
    pre = PreprocessOptions()
    cfg = {"levels": 6, "points": 40, "max_level": 50.0, "distance": "heat",
           "extraction": "isoline", "min_levels": None}
    quiet = dict(log=lambda *_: None)
    status = fb.frames_batch(rows, tmp_path / "fr", preprocess=dataclasses.asdict(pre),
                             distance="heat", safety=0.95, **quiet)
    assert [s["status"] for s in status] == ["ok", "rejected", "ok"]
    assert status[1]["step"] == "read"
    curve_rows = [{"scan_id": r["scan_id"], "subject": "x", "expression": "y", "path": r["path"]}
                  for r in rows]
    status = fb.curves_batch(curve_rows, tmp_path / "fr", tmp_path / "cr", max_level=50.0,
                             curves=cfg, **quiet)
    assert [s["status"] for s in status] == ["ok", "rejected", "ok"]
    assert read_rejection(fb.curve_path(tmp_path / "cr", "broken"))["step"] == "read"
    options = CurveOptions(n_levels=6, n_samples=40, max_level=50.0)
    for r in good.itertuples():
        face = read_face(fb.curve_path(tmp_path / "cr", r.scan_id))
        direct = scan_to_face(read_mesh(r.path), preprocess_options=pre,
                              curve_options=options).face
        # the batch reads the meshes back from PLY files (float32 coordinates)
        np.testing.assert_allclose(face.points, direct.points, atol=1e-3)
        assert np.array_equal(face.valid, direct.valid)
        assert face.attrs["scan_id"] == r.scan_id
    # the status tables change when (and only when) the scans' files do: the same work
    # elsewhere gives the same digests, another L other ones
    again = fb.curves_batch(curve_rows, tmp_path / "fr", tmp_path / "cr2", max_level=50.0,
                            curves=cfg, **quiet)
    other = fb.curves_batch(curve_rows, tmp_path / "fr", tmp_path / "cr3", max_level=40.0,
                            curves=cfg, **quiet)
    assert [s["digest"] for s in again] == [s["digest"] for s in status]
    digests = [(s["digest"], o["digest"]) for s, o in zip(status, other)]
    assert [a != b for a, b in digests] == [True, False, True]
    assert len({s["digest"] for s in status}) == 3


def test_frames_batch_rejects_a_file_past_max_bytes_at_the_read_step(tmp_path):
    """``dataset.max_file_mib`` reaches the reader: a scan file over the limit is rejected at
    ``read`` with its size, and the same file is read (then fails later) under a larger one."""
    from facegeo.data.synthetic import generate_synth

    generate_synth(tmp_path / "data", 1, ["neutral"], seed=3, n_vertices=2000,
                   show_progress=False)
    row = next(read_manifest(tmp_path / "data" / "manifest.csv").itertuples())
    size = os.path.getsize(row.path)
    rows = [{"scan_id": row.scan_id, "path": row.path, "units": "mm", "nose_tip": None}]
    kwargs = dict(preprocess=dataclasses.asdict(PreprocessOptions()), distance="heat",
                  safety=0.95, log=lambda *_: None)
    status = fb.frames_batch(rows, tmp_path / "small", max_bytes=size // 2, **kwargs)
    assert status[0]["status"] == "rejected" and status[0]["step"] == "read"
    assert "MiB" in status[0]["reason"] and os.path.basename(row.path) in status[0]["reason"]
    status = fb.frames_batch(rows, tmp_path / "large", max_bytes=2 * size, **kwargs)
    assert status[0]["status"] == "ok"


def test_subject_batches_hold_every_subject_once_in_a_fixed_order():
    members = {f"s{i:02d}": [f"s{i:02d}_{e}" for e in range(1 + i % 3)] for i in range(11)}
    shuffled = dict(reversed(list(members.items())))
    for size in (1, 2, 4, 11, 50):
        got = fb.subject_batches(members, size)
        assert got == fb.subject_batches(shuffled, size)      # whatever the table's order
        flat = [s for b in got for s in b]
        assert sorted(flat) == sorted(members) and len(flat) == len(set(flat))
        assert all(b == sorted(b) for b in got) and max(len(b) for b in got) <= size
        assert len(got) == -(-len(members) // size)
    loo = fb.subject_batches(members, 3, min_scans=2)
    assert sorted(s for b in loo for s in b) == sorted(
        s for s, ids in members.items() if len(ids) >= 2)
    assert fb.subject_batches(members, 4)[0] == ["s00", "s03", "s06", "s09"]   # round-robin
    assert fb.subject_batches({}, 4) == [[]]
    with pytest.raises(ValueError, match="subjects_per_job"):
        fb.subject_batches(members, 0)


def _tree(root):
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_batches_of_subject_means_write_what_each_subject_alone_writes(tmp_path):
    """A batch writes every subject's mean (and leave-one-out means) byte for byte as a job
    of that subject alone would, and the mean is `karcher_mean` of the subject's faces."""
    from helpers import synthetic_face

    from facegeo.geometry.curve_space import GeodesicParams
    from facegeo.geometry.karcher import karcher_mean
    from facegeo.io.store import write_faces

    faces = []
    for i, (subject, expr) in enumerate((s, e) for s in ("a", "b") for e in ("n", "x", "y")):
        face = synthetic_face(30 + i, k_levels=3, n=24, name=f"{subject}_{expr}")
        face.attrs.update(subject=subject, expression=expr, frame=np.eye(4),
                          nose_tip=np.zeros(3))
        faces.append(face)
    store = tmp_path / "faces.zarr"
    write_faces(store, faces)
    subjects = [("a", ["a_n", "a_x", "a_y"]), ("b", ["b_n", "b_x", "b_y"])]
    karcher = {"tol": 1e-4, "max_iter": 4, "max_halvings": 8, "exp_steps": 10}
    quick = GeodesicParams(T=6, max_iter=20)
    opts = dict(karcher=karcher, params=quick, log=lambda *_: None)
    equal = lambda _faces: (1.0, 1.0, 1.0)  # noqa: E731
    status = fb.subject_means_batch(store, subjects, tmp_path / "batch", equal, **opts)
    assert [s["subject"] for s in status] == ["a", "b"]
    assert [s["n_scans"] for s in status] == [3, 3]
    loo = fb.leave_one_out_batch(store, subjects, tmp_path / "batch", equal, **opts)
    assert [{k: v for k, v in s.items() if k != "digest"} for s in loo] == [
        {"subject": "a", "n_scans": 3, "n_means": 3}, {"subject": "b", "n_scans": 3, "n_means": 3}]
    alone_status = []
    for subject, ids in subjects:
        alone_status += fb.subject_means_batch(store, [(subject, ids)], tmp_path / "alone",
                                               equal, **opts)
        alone_status += fb.leave_one_out_batch(store, [(subject, ids)], tmp_path / "alone",
                                               equal, **opts)
    batch, alone = _tree(tmp_path / "batch"), _tree(tmp_path / "alone")
    assert batch == alone
    # the status rows stand for the files: same files, same digests; each subject its own
    assert sorted(s["digest"] for s in status + loo) == sorted(s["digest"] for s in alone_status)
    assert len({s["digest"] for s in status + loo}) == 4
    assert {"means/a.json", "means/b.ply", "means/loo/a/a_x.json",
            "means/loo/b/b_y.ply"} <= set(batch)
    mean = read_face(fb.mean_paths(tmp_path / "batch", "b")["store"])
    direct = karcher_mean(faces[3:], (1.0, 1.0, 1.0), tol=1e-4, max_iter=4, max_halvings=8,
                          exp_steps=10, params=quick).mean
    np.testing.assert_allclose(mean.velocity, direct.velocity, atol=1e-12)
    assert mean.attrs["subject"] == "b" and mean.attrs["members"] == ["b_n", "b_x", "b_y"]
    without = read_face(tmp_path / "batch" / "means" / "loo" / "a" / "a_x.zarr")
    assert without.attrs["members"] == ["a_n", "a_y"]


def test_curves_batch_keeps_partial_levels_when_the_config_asks(tmp_path):
    """``curves.partial_levels`` reaches the extraction: on a scan cut off beside the nose
    (the far cheek missing, as at a strong yaw), the levels that cross the cut are missing
    without it and kept with their bridged samples marked invalid with it."""
    from facegeo.data.synthetic import synth_scan
    from facegeo.data.scanner import ScannerSettings
    from facegeo.io.meshes import write_mesh
    from facegeo.mesh.base import Mesh

    scan = synth_scan(3, 1, "neutral", n_vertices=4000, scanner=ScannerSettings.none())[0]
    mesh, tip = scan.mesh, scan.nose_tip                     # generator frame: +x across
    keep = (mesh.vertices[mesh.triangles][:, :, 0] < tip[0] + 30.0).all(axis=1)
    path = tmp_path / "cut.ply"
    write_mesh(path, Mesh(mesh.vertices, mesh.triangles[keep]))
    rows = [{"scan_id": "cut", "path": str(path), "units": "mm", "nose_tip": None}]
    quiet = dict(log=lambda *_: None)
    fb.frames_batch(rows, tmp_path / "fr", preprocess=dataclasses.asdict(PreprocessOptions()),
                    distance="heat", safety=0.95, **quiet)
    curve_rows = [{"scan_id": "cut", "subject": "x", "expression": "y", "path": str(path)}]
    cfg = {"levels": 6, "points": 40, "max_level": 50.0, "distance": "heat",
           "extraction": "isoline", "min_levels": 2}
    faces = {}
    for partial in (False, True):
        out = tmp_path / f"cr{int(partial)}"
        status = fb.curves_batch(curve_rows, tmp_path / "fr", out, max_level=50.0,
                                 curves={**cfg, "partial_levels": partial}, **quiet)
        assert status[0]["status"] == "ok", status
        faces[partial] = read_face(fb.curve_path(out, "cut"))
    off, on = faces[False], faces[True]
    assert off.n_valid < 6 and off.sample_valid is None
    assert on.n_valid > off.n_valid
    mask = on.sample_valid
    assert mask is not None and mask.shape == (6, 40)
    partial_levels = np.flatnonzero(on.valid & ~mask.all(axis=1))
    assert len(partial_levels) >= 1
    # the closed levels are the same levels, every sample valid
    assert (on.valid >= off.valid).all() and mask[off.valid].all()
    assert (mask[on.valid].mean(axis=1) >= 0.5).all()


def test_kernels_compile_the_decimation_only_for_data_that_may_be_dense():
    assert fb.may_be_dense({"kind": "folder", "manifest": "m.csv"})
    assert fb.may_be_dense({"kind": "morphable", "scanner": {"kind": "range"}})
    assert not fb.may_be_dense({"kind": "synthetic", "scanner": {"kind": "mesh"}})
    assert not fb.may_be_dense({"kind": "synthetic"}) and not fb.may_be_dense(None)


def test_karcher_tables_gather_in_scan_order_unchanged_and_refuse_overlaps():
    import pandas as pd

    from facegeo.workflow.jobs import gather_karcher_tables

    cols = ["scan_id", "subject", "a", "b"]
    t1 = pd.DataFrame([["b2", "b", "0.30000000000000004", "0.1"]], columns=cols)
    t0 = pd.DataFrame([["a1", "a", "0.2", "1e-300"], ["a0", "a", "0.5", "0.25"]], columns=cols)
    out = gather_karcher_tables([t1, t0], ["a0", "a1", "b2", "c3"], ["a", "b"])
    assert out["scan_id"].tolist() == ["a0", "a1", "b2"]
    assert out.loc[2, "a"] == "0.30000000000000004" and out.loc[1, "b"] == "1e-300"
    empty = gather_karcher_tables([], ["a0"], ["a", "b"])
    assert list(empty.columns) == cols and len(empty) == 0
    with pytest.raises(ValueError, match="in two karcher tables"):
        gather_karcher_tables([t0, t0], ["a0", "a1"], ["a", "b"])
    with pytest.raises(ValueError, match="not accepted: \\['b2'\\]"):
        gather_karcher_tables([t1], ["a0"], ["a", "b"])
    with pytest.raises(ValueError, match="other columns"):
        gather_karcher_tables([t0, t1.rename(columns={"b": "c"})], ["a0", "a1", "b2"], ["a"])
