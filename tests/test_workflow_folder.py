"""A real workflow run (FACEGEO_SLOW=1) on a user's folder that mixes good scans with every
kind of bad one."""

import numpy as np
import pytest

from helpers import SLOW, snakemake


def mixed_folder_dataset(root):
    """Good scans of two subjects and the one scan of a third, whose id sorts first (the
    figures must pick their scans from a subject with pairs), then one of each kind of
    problem: a truncated file, an all-NaN file, a flat sheet, a scan whose holes touch the rim
    (repairable), a scan in metres (units auto, repairable) and a scan cut 20 mm below the
    nose tip, above the mouth (too few levels)."""
    from facegeo.data.manifest import write_manifest
    from facegeo.io.meshes import write_mesh
    from facegeo.mesh.base import Mesh
    from facegeo.data.scanner import ScannerSettings
    from facegeo.data.synthetic import generate_synth, synth_scan
    from helpers import grid_mesh

    data = root / "data"
    rows = generate_synth(data, 2, ("neutral", "smile"), seed=5, n_vertices=4000,
                          show_progress=False)
    scans = data / "scans"
    good = scans / f"{rows[0]['scan_id']}.ply"
    blob = good.read_bytes()
    (scans / "truncated.ply").write_bytes(blob[: len(blob) // 2])
    n_vert = 12
    (scans / "allnan.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
        "end_header\nnan nan nan\nnan nan nan\nnan nan nan\n3 0 1 2\n")
    t = np.linspace(0.0, 180.0, n_vert + 1)
    write_mesh(scans / "flat.ply", Mesh(*grid_mesh(t, t)))
    pinched = synth_scan(5, 1, "frown", n_vertices=4000, scanner=ScannerSettings(
        holes=2, rim_touching=1.0, fragments=0), name="pinched")[0].mesh
    write_mesh(scans / "pinched.ply", pinched)
    metres = synth_scan(5, 2, "frown", n_vertices=4000, name="metres")[0].mesh
    write_mesh(scans / "metres.ply", Mesh(metres.vertices / 1000.0, metres.triangles))
    frontal = synth_scan(5, 1, "angry", n_vertices=4000, scanner=ScannerSettings.none())[0]
    cut, tip_y = frontal.mesh, frontal.nose_tip[1]  # generator frame: +y up
    keep = (cut.vertices[cut.triangles][:, :, 1] > tip_y - 20.0).all(axis=1)  # above the mouth
    write_mesh(scans / "cut.ply", Mesh(cut.vertices, cut.triangles[keep]))
    write_mesh(scans / "a_lone.ply", synth_scan(5, 3, "neutral", n_vertices=4000)[0].mesh)
    extra = [("truncated", "s1", "frown", ""), ("allnan", "s2", "angry", ""),
             ("flat", "s2", "squint", ""), ("pinched", "s1", "frown2", ""),
             ("metres", "s2", "frown", "auto"), ("cut", "s1", "angry", "")]
    subject_of = {r["scan_id"]: r["subject"] for r in rows}
    s1, s2 = sorted(set(subject_of.values()))
    table = [{**{k: r[k] for k in ("scan_id", "subject", "expression", "path")}, "units": ""}
             for r in rows]
    table += [{"scan_id": sid, "subject": {"s1": s1, "s2": s2}[subj], "expression": expr,
               "path": f"scans/{sid}.ply", "units": units} for sid, subj, expr, units in extra]
    table.append({"scan_id": "a_lone", "subject": "lone", "expression": "neutral",
                  "path": "scans/a_lone.ply", "units": ""})
    write_manifest(data / "manifest.csv", table)
    return data / "manifest.csv", [r["scan_id"] for r in rows] + ["a_lone"]


@SLOW
def test_mixed_folder_runs_to_the_end_and_lists_what_it_could_not_use(tmp_path):
    import json

    import pandas as pd

    from facegeo.workflow.rejection import read_rejection
    from facegeo.io.store import read_face, read_faces

    manifest, good = mixed_folder_dataset(tmp_path)
    cfg = tmp_path / "my.yaml"
    cfg.write_text(f"dataset: {{kind: folder, manifest: {manifest}}}\n"
                   "curves: {levels: 5, points: 30, max_level: 80.0}\n"
                   "geodesic: {T: 8, max_iter: 40}\n"
                   "baseline: {max_points: 500}\n"
                   "figures: {path_steps: 3}\n"
                   # the user's folder is under test, not the metric fit (the smoke run's)
                   "metric: {train: null}\n")
    r = snakemake(tmp_path, "--cores", "2", "--configfile", str(cfg), timeout=1200)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-5000:]
    res = tmp_path / "results"
    rejected = pd.read_csv(res / "rejected.csv", keep_default_na=False)
    assert list(rejected.columns) == ["scan_id", "step", "reason"]
    steps = dict(zip(rejected["scan_id"], rejected["step"]))
    assert steps == {"truncated": "read", "allnan": "read", "flat": "frame", "cut": "curves"}
    reasons = dict(zip(rejected["scan_id"], rejected["reason"]))
    assert "truncated" in reasons["truncated"] and "non-finite" in reasons["allnan"]
    assert "fewer than min_levels" in reasons["cut"]
    assert all("\n" not in x for x in rejected["reason"])
    accepted = pd.read_csv(res / "data" / "accepted.csv", keep_default_na=False)
    assert sorted(accepted["scan_id"]) == sorted(good + ["pinched", "metres"])
    levels = pd.read_csv(res / "levels.csv", keep_default_na=False).set_index("scan_id")
    assert sorted(levels.index) == sorted(accepted["scan_id"])
    # the repairable scans keep every level: the pinched holes were filled, metres converted
    assert (levels["valid_levels"] == 5).all()
    assert read_face(res / "curves" / "metres.zarr").attrs["units"]["factor"] == 1000.0
    pre = json.loads((res / "preprocessed" / "pinched.json").read_text())
    assert pre["pinched_vertices"] >= 1 and pre["boundary_loops"] == 1
    # rejected scans: markers all the way (no half-written outputs), none in the data set
    for sid in steps:
        assert read_rejection(res / "curves" / f"{sid}.zarr")["step"] == steps[sid]
        assert read_rejection(res / "preprocessed" / f"{sid}.ply") is not None or \
            steps[sid] in ("frame", "curves")
    assert not list(res.rglob("*.tmp"))
    faces = read_faces(res / "faces.zarr")
    assert sorted(f.attrs["scan_id"] for f in faces) == sorted(accepted["scan_id"])
    summary = json.loads((res / "recognition" / "summary.json").read_text())
    n_all = len(good) + 6
    methods = {k: v for k, v in summary.items() if isinstance(v, dict) and "rank1" in v}
    assert {"icp", "karcher"} <= set(methods) and len(methods) >= 3
    for metrics in methods.values():
        assert metrics["failure_to_acquire"] == pytest.approx(4 / n_all)
        assert metrics["n_rejected"] == 4 and metrics["n_scans_total"] == n_all
        assert metrics["rank1_rejected_as_misses"] <= metrics["rank1"]
    assert (res / "report.html").is_file()
    # the figures start at a scan of a subject with pairs, not at the lone scan sorting first
    log = (tmp_path / "logs" / "results" / "figures" / "faces.log").read_text()
    drawn = dict(line.split(": ", 1) for line in log.splitlines()
                 if line.startswith(("same person: ", "different people: ")))
    starts = {drawn[k].split(" -> ")[0] for k in ("same person", "different people")}
    assert len(starts) == 1 and starts <= set(good) - {"a_lone"}
