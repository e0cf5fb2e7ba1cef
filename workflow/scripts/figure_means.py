"""figure_means: a subject's Karcher mean beside its faces; all subjects' means and theirs."""

from pathlib import Path

from _helpers import log_to, read_faces, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.io.store import read_face  # noqa: E402
from facegeo.viz.figures import face_surface as surface  # noqa: E402
from facegeo.viz.figures import means_figure  # noqa: E402

members = list(smk.params.members)
subject_mean = read_face(smk.params.subject_mean)
with step("figure", "Karcher mean of one subject"):
    faces = read_faces(smk.input.faces, members)
    means_figure([surface(f) for f in faces], surface(subject_mean),
                 Path(smk.output.subject_png), titles=members,
                 title=f"Karcher mean of subject {subject_mean.attrs.get('subject', '')}")
with step("figure", "Karcher mean of all subjects"):
    means = [read_face(p) for p in smk.params.means]
    means_figure([surface(m) for m in means], surface(read_face(smk.input.all_mean)),
                 Path(smk.output.all_png), titles=[m.attrs.get("subject", "") for m in means],
                 title="Karcher mean of the subjects' means")
