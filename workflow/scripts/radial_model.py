"""radial_model: the per-angle PCA model of the training faces' radial curves, which restores
missing curves under radial.restore pca -> results/metric/radial_model.npz."""

from _helpers import log_to, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.io.store import read_radial_faces  # noqa: E402
from facegeo.workflow.radial import fit_curve_model  # noqa: E402

faces = read_radial_faces(smk.input.faces)
with step("PCA model", f"{len(faces)} training faces"):
    print(fit_curve_model(faces, smk.output.model))
