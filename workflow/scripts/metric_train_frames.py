"""metric_train_frames: a batch of the fitted metric's training scans (every n-th row of the
training table, n the number of batches) through pre-processing and the canonical frame, as
the evaluated scans' frames (facegeo.workflow.jobs.frames_batch) -> <rr>/metric/train/
preprocessed|canonical/<scan>.*; the batch's status table is the tracked output. A training
scan that fails is rejected (its reason in the table), never stops the run."""

import pandas as pd
from _helpers import log_to, read_table, write_csv

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.data.manifest import scan_options  # noqa: E402
from facegeo.workflow.jobs import STATUS_COLUMNS, frames_batch, train_root  # noqa: E402

table = read_table(smk.input.scans, all_text=True)
batch, n_batches = int(smk.wildcards.batch), int(smk.params.batches)
rows = [{"scan_id": str(row["scan_id"]), "path": str(row["path"]),
         **scan_options(row, smk.params.units)}
        for row in table.to_dict("records")[batch::n_batches]]
statuses = frames_batch(rows, train_root(smk.wildcards.rr),
                        preprocess=dict(smk.params.preprocess), distance=smk.params.distance,
                        safety=float(smk.params.safety), on_scan_error="reject",
                        max_bytes=int(smk.params.max_file_mib) * 2 ** 20)
write_csv(smk.output.status, pd.DataFrame(statuses, columns=list(STATUS_COLUMNS)))
print(f"training batch {batch} of {n_batches}: {len(rows)} scans, "
      f"{sum(s['status'] == 'ok' for s in statuses)} with a frame")
