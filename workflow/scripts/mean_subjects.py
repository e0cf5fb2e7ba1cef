"""mean_subject: the Karcher mean of each subject of a batch (facegeo.workflow.jobs.
subject_means_batch) -> <rr>/means/<subject>.zarr|ply|json; the batch's status table
(subject, n_scans, iterations, converged) is the job's tracked output."""

import pandas as pd
from _helpers import geodesic_params, log_to, metric_or_weights, write_csv

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.core.tolerances import CURVE_LOG_TOL  # noqa: E402
from facegeo.workflow.jobs import MEAN_STATUS_COLUMNS, subject_means_batch  # noqa: E402

statuses = subject_means_batch(
    smk.input.faces, [(s, list(ids)) for s, ids in smk.params.subjects], smk.wildcards.rr,
    lambda faces: metric_or_weights(smk, faces), karcher=dict(smk.params.karcher),
    params=geodesic_params(smk.params.geodesic, tol=CURVE_LOG_TOL))
write_csv(smk.output.status, pd.DataFrame(statuses, columns=list(MEAN_STATUS_COLUMNS)))
