"""figure_faces: the figures drawn from the faces, in one job: curves on the figure scan
(paper Fig. 4) and the scan before/after pre-processing (Fig. 2); geodesic paths (same person,
different people) and a deformation field; the geodesic path the report's 3D view shows
(`facegeo.viz.view3d.GEODESIC_VIEW_TIMES`: the same pair's faces, so that the report computes
no geodesic).

A pair the data set does not have (no person with two scans, one person only) gets a figure
that says so (`facegeo.viz.selection.pair_notes`); the report shows the same note."""

from pathlib import Path

import numpy as np
from _helpers import geodesic_params, log_to, read_faces, save_npz, step, weights

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.core.tolerances import CURVE_LOG_TOL  # noqa: E402
from facegeo.geometry.face_space import deformation_field, geodesic  # noqa: E402
from facegeo.io.meshes import read_mesh  # noqa: E402
from facegeo.io.store import read_face  # noqa: E402
from facegeo.mesh.base import Mesh  # noqa: E402
from facegeo.viz.figures import (curve_surface, curves_figure, deformation_figure,  # noqa: E402
                                 face_surface, note_figure, preprocess_figure, surfaces_figure)
from facegeo.viz.selection import pair_notes  # noqa: E402
from facegeo.viz.view3d import GEODESIC_VIEW_TIMES  # noqa: E402

# the figure scan
face = read_face(smk.input.store)
scan = face.attrs["scan_id"]
with np.load(smk.input.arrays) as z:
    frame = z["frame"]
with step("figure", f"scan {scan}"):
    curves_figure(read_mesh(smk.input.canonical), face.points[face.valid],
                  Path(smk.output.curves_png), title=f"Level curves: {scan}")
    raw = read_mesh(smk.input.raw)
    factor = float((face.attrs.get("units") or {}).get("factor", 1.0))  # the raw file's units
    if factor != 1.0:
        raw = Mesh(raw.vertices * factor, raw.triangles, name=raw.name)
    preprocess_figure(raw, read_mesh(smk.input.preprocessed),
                      Path(smk.output.preprocess_png), view=frame, title=scan)

# the geodesics
pairs = {kind: tuple(pair) for kind, pair in dict(smk.params.pairs).items()}
notes = pair_notes(pairs)
w = weights(smk.params.weights)
params = geodesic_params(smk.params.geodesic, tol=CURVE_LOG_TOL)  # paths are drawn
times = np.linspace(0.0, 1.0, int(smk.params.steps))
outputs = {"same": smk.output.same_png, "different": smk.output.different_png}
label = {"same": "same person", "different": "different people"}
geos = {}
for kind, out in outputs.items():
    if kind not in pairs:
        with step("geodesic figure", f"note: no {label[kind]} pair"):
            note_figure(notes[f"geodesic_{kind}"], Path(out), title=label[kind])
        print(f"{label[kind]}: {notes[f'geodesic_{kind}']}")
        continue
    a_id, b_id = pairs[kind]
    with step("geodesic figure", f"scans {a_id} -> {b_id}"):
        a, b = read_faces(smk.input.faces, [a_id, b_id])
        geo = geodesic(a, b, params=params)
        geos[kind] = geo
        d = geo.distance(w).total
        surfaces_figure([face_surface(geo.at(float(t))) for t in times], Path(out),
                        energy=geo.energy(w),
                        titles=[f"t = {t:.2f}" for t in times],
                        title=f"{label[kind]}: {a_id} to {b_id} (d = {d:.2f})")
    print(f"{label[kind]}: {a_id} -> {b_id}, distance {d:.6g}")
out = Path(smk.output.deformation_png)
if "same" not in geos:
    with step("deformation figure", "note: no same person pair"):
        note_figure(notes["deformation"], out, title="Deformation")
else:
    a_id, b_id = pairs["same"]
    with step("deformation figure", f"scans {a_id} -> {b_id}"):
        geo = geos["same"]
        verts, tris, magnitude = curve_surface(geo.a.curve_points(), geo.a.levels,
                                               values=deformation_field(geo),
                                               valid=getattr(geo.a, "valid", None))
        deformation_figure((verts, tris), magnitude, out, title=f"Deformation {a_id} to {b_id}")

# the report's geodesic view: the same-person pair (else the other), at the view's times
kind = "same" if "same" in geos else next(iter(geos), None)
view = {"kind": np.array(kind or "")}
if kind is not None:
    geo = geos[kind]
    faces = [geo.at(t) for t in GEODESIC_VIEW_TIMES]
    view.update(a=np.array(pairs[kind][0]), b=np.array(pairs[kind][1]),
                times=np.array(GEODESIC_VIEW_TIMES),
                points=np.stack([f.curve_points() for f in faces]),
                levels=faces[0].levels, valid=np.asarray(faces[0].valid, dtype=bool),
                distance=np.array(geo.distance(w).total))
save_npz(smk.output.view_path, **view)
