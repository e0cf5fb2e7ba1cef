"""mean_loo: for each scan of each subject of a batch, the Karcher mean of the subject's other
scans (facegeo.workflow.jobs.leave_one_out_batch) -> <rr>/means/loo/<subject>/<scan>.zarr|
ply|json; the batch's status table (subject, n_scans, n_means) is the job's tracked output."""

import pandas as pd
from _helpers import geodesic_params, log_to, metric_or_weights, write_csv

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.core.tolerances import CURVE_LOG_TOL  # noqa: E402
from facegeo.workflow.jobs import LOO_STATUS_COLUMNS, leave_one_out_batch  # noqa: E402

statuses = leave_one_out_batch(
    smk.input.faces, [(s, list(ids)) for s, ids in smk.params.subjects], smk.wildcards.rr,
    lambda faces: metric_or_weights(smk, faces), karcher=dict(smk.params.karcher),
    params=geodesic_params(smk.params.geodesic, tol=CURVE_LOG_TOL))
write_csv(smk.output.status, pd.DataFrame(statuses, columns=list(LOO_STATUS_COLUMNS)))
