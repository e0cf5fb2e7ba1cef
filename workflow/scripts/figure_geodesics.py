"""figure_geodesics: geodesic paths (same person, different people) and a deformation field."""

from pathlib import Path

import numpy as np
from _helpers import log_to, read_faces, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.curve_space import GeodesicParams  # noqa: E402
from facegeo.face_space import deformation_field, face_mesh, geodesic, surfaces_along  # noqa: E402
from facegeo.figures import deformation_figure, surfaces_figure  # noqa: E402

pairs = dict(smk.params.pairs)
w = smk.params.weights
weights = (w["start"], w["velocity"], w["length"])
gp = dict(smk.params.geodesic)
gp.pop("tol", None)  # paths (not only lengths) are drawn: face_space's tighter default tolerance
params = GeodesicParams.from_mapping(gp)
times = np.linspace(0.0, 1.0, int(smk.params.steps))
outputs = {"same": smk.output.same_png, "different": smk.output.different_png}
label = {"same": "same person", "different": "different people"}
geos = {}
for kind, out in outputs.items():
    if kind not in pairs:
        raise ValueError(f"no scan pair for the {label[kind]} geodesic (data set too small)")
    a_id, b_id = pairs[kind]
    with step("geodesic figure", f"scans {a_id} -> {b_id}"):
        a, b = read_faces(smk.input.faces, [a_id, b_id])
        geo = geodesic(a, b, params=params)
        geos[kind] = geo
        d = geo.distance(weights).total
        surfaces_figure(surfaces_along(geo, times), Path(out), energy=geo.energy(weights),
                        titles=[f"t = {t:.2f}" for t in times],
                        title=f"{label[kind]}: {a_id} to {b_id} (d = {d:.2f})")
with step("deformation figure", f"scans {pairs['same'][0]} -> {pairs['same'][1]}"):
    geo = geos["same"]
    magnitude = np.concatenate([[0.0], deformation_field(geo).ravel()])
    deformation_figure(face_mesh(geo.a), magnitude, Path(smk.output.deformation_png),
                       title=f"Deformation {pairs['same'][0]} to {pairs['same'][1]}")
