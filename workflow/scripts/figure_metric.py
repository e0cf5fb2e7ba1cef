"""figure_metric: the fitted metric painted on the curves of the mean face, and the distance
matrix under it (paper Fig. 13), in one job."""

from pathlib import Path

from _helpers import log_to, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.viz.figures import distance_matrix_figure, metric_weights_figure  # noqa: E402
from facegeo.eval.metric_learning import read_metric  # noqa: E402
from facegeo.io.store import read_face, read_matrices  # noqa: E402

metric, levels, doc = read_metric(smk.input.metric)
mean = read_face(smk.input.mean)
with step("figure", "fitted metric weights"):
    metric_weights_figure(mean.curve_points(), metric.coefficients(), metric.arc,
                          Path(smk.output.png), levels=levels,
                          title=f"Fitted metric ({doc.get('training', {}).get('n_scans', '?')} "
                                f"training scans, lambda {doc.get('lambda', '?')})")
for method in smk.params.methods:
    with step("figure", f"distance matrix {method}"):
        matrices, scans, _ = read_matrices(smk.input[method])
        distance_matrix_figure(matrices["total"], scans, Path(smk.output[f"{method}_png"]),
                               title=f"Distance matrix: {method}",
                               expression_order=list(smk.params.expressions))
