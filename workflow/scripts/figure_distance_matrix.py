"""figure_distance_matrices: each method's distance matrix as an image, scans grouped by
subject (paper Fig. 13), in one job: params.methods, each from input.<method> (its matrix
store) to output.<method>_png (and the PDF beside it), or to output.png for a job of one
method."""

from pathlib import Path

from _helpers import log_to, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.viz.figures import distance_matrix_figure  # noqa: E402
from facegeo.io.store import read_matrices  # noqa: E402

for method in smk.params.methods:
    with step("figure", f"distance matrix {method}"):
        matrices, scans, _ = read_matrices(smk.input[method])
        png = getattr(smk.output, f"{method}_png", None) or smk.output.png
        distance_matrix_figure(matrices["total"], scans, Path(png),
                               title=f"Distance matrix: {method}",
                               expression_order=list(smk.params.expressions))
