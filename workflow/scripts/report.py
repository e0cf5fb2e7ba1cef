"""report: results/report.html (self-contained) and results/inputs_sha256.csv beside it."""

import json
from pathlib import Path

import numpy as np
from _helpers import log_to, read_faces, read_table, step, write_csv

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.viz import view3d  # noqa: E402
from facegeo.viz.surfaces import curve_surface, face_surface  # noqa: E402
from facegeo.viz.selection import pair_notes  # noqa: E402
from facegeo.io.meshes import read_mesh  # noqa: E402
from facegeo.workflow.provenance import input_hashes, inputs_digest, provenance, split_summary  # noqa: E402
from facegeo.viz.report import (expression_table, levels_table, read_benchmarks,  # noqa: E402
                            read_levels, read_rejected, write_report)
from facegeo.io.store import read_face  # noqa: E402

config = dict(smk.params.config)
summary = json.loads(Path(smk.input.summary).read_text())
methods, record = split_summary(summary)
scans = read_table(smk.input.scans, all_text=True)
ranks = read_table(smk.input.ranks)

with step("report", "input scan hashes"):
    hashes = input_hashes(scans)
    write_csv(smk.output.inputs, hashes)
note = None
if record is None:  # a summary written before provenance was recorded
    record = provenance(config, scans)
elif record.get("inputs_sha256") not in (None, inputs_digest(hashes)):
    note = ("The input scans' digest differs from the one recorded in summary.json: a scan "
            "changed after the recognition step ran.")

pairs = dict(smk.params.pairs)
# figures the data set could not give (no pair of scans of one person, or of two people):
# their notes stand under the headline and after their captions
missing = pair_notes(pairs)
captions = dict(smk.params.captions)
figures = []
for p in smk.input.figures:
    caption = captions.get(p, Path(p).stem)
    if Path(p).stem in missing:
        caption = f"{caption} Not drawn: {missing[Path(p).stem]}"
    figures.append((p, caption))
notes = list(dict.fromkeys(missing.values()))


def surface(face):
    return face_surface(face, refine=view3d.VIEW_REFINE)


views = []
with step("report", "3D views"):
    face = read_face(smk.input.view_store)
    scan_id = face.attrs.get("scan_id", Path(smk.input.view_store).stem)
    views.append((f"Scan {scan_id} and its level curves",
                  f"The pre-processed scan in its canonical frame with its {len(face.levels)} "
                  "level curves of the surface distance from the nose tip (colour: level).",
                  view3d.scan_view(read_mesh(smk.input.view_mesh), face.points, face.levels,
                                   title=f"{scan_id}: level curves")))
    with np.load(smk.input.view_path) as z:  # the path figure_faces computed
        path = {k: z[k] for k in z.files}
    if str(path["kind"]):
        a_id, b_id, d = str(path["a"]), str(path["b"]), float(path["distance"])
        surfaces = [curve_surface(p, path["levels"], refine=view3d.VIEW_REFINE,
                                  valid=path["valid"]) for p in path["points"]]
        views.append((f"Geodesic from {a_id} to {b_id}",
                      f"The geodesic path in the face space (distance {d:.3f}); the slider "
                      "moves along it, t = 0 is the first scan and t = 1 the second.",
                      view3d.geodesic_view(surfaces, path["times"], title=f"{a_id} → {b_id}")))
    members = list(smk.params.members)
    mean = read_face(smk.params.view_mean)
    subject = mean.attrs.get("subject", "")
    views.append((f"Karcher mean of subject {subject}",
                  f"The Karcher mean (blue) of the subject's {len(members)} scans, beside them.",
                  view3d.means_view([surface(f) for f in read_faces(smk.input.faces, members)],
                                    surface(mean), titles=members,
                                    title=f"subject {subject}: samples and mean")))

with step("report", "what failed and what it cost"):
    rejected = read_rejected(smk.input.rejected)
    levels = read_levels(smk.input.levels)
    if levels is None:  # a run made before levels.csv: the stores' masks
        levels = levels_table(read_faces(smk.input.faces))
    timings = read_benchmarks("benchmarks", dict(smk.params.benchmarks), root=".")
    by_expression = expression_table(methods, ranks, scans)

run = {"scans": len(scans), "subjects": scans["subject"].nunique(),
       "expressions": scans["expression"].nunique()}
with step("report", str(smk.output.html)):
    write_report(smk.output.html, methods, config, figures, notes=notes,
                 by_expression=by_expression,
                 views=views, rejected=rejected, levels=levels, timings=timings,
                 provenance=record, inputs_table=Path(smk.output.inputs).name,
                 inputs_note=note, run=run)
