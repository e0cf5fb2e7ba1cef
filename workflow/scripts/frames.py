"""frames: a batch of scans through pre-processing and the canonical frame (facegeo.workflow.jobs);
the batch's status table (scan_id, status, step, reason) is the job's tracked output."""

import pandas as pd
from _helpers import log_to, write_csv

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.workflow.jobs import STATUS_COLUMNS, frames_batch  # noqa: E402

statuses = frames_batch(list(smk.params.rows), smk.params.root,
                        preprocess=dict(smk.params.preprocess), distance=smk.params.distance,
                        safety=float(smk.params.safety), on_scan_error=smk.params.on_scan_error,
                        max_bytes=int(smk.params.max_file_mib) * 2 ** 20)
write_csv(smk.output.status, pd.DataFrame(statuses, columns=list(STATUS_COLUMNS)))
